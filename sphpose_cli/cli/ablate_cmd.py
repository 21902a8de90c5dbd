"""`sphpose ablate` (issue #8)."""

from __future__ import annotations

from sphpose_cli.cli.common import command, not_yet
from sphpose_cli.cli.main import app


@command(app, "ablate", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def ablate_cmd() -> None:
    """Not built yet (issue #8)."""
    not_yet(8, "sphpose ablate")
