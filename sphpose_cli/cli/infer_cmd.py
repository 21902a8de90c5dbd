"""`sphpose infer` (issue #7)."""

from __future__ import annotations

from sphpose_cli.cli.common import command, not_yet
from sphpose_cli.cli.main import app


@command(app, "infer", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def infer_cmd() -> None:
    """Not built yet (issue #7)."""
    not_yet(7, "sphpose infer")
