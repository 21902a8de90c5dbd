"""`sphpose mnist` (issue #5)."""

from __future__ import annotations

from sphpose_cli.cli.common import command, not_yet
from sphpose_cli.cli.main import app


@command(app, "mnist", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def mnist_cmd() -> None:
    """Not built yet (issue #5)."""
    not_yet(5, "sphpose mnist")
