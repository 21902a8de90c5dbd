"""`sphpose eval` (issue #2)."""

from __future__ import annotations

from sphpose_cli.cli.common import command, not_yet
from sphpose_cli.cli.main import app


@command(app, "eval", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def eval_cmd() -> None:
    """Not built yet (issue #2)."""
    not_yet(2, "sphpose eval")
