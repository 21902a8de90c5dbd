"""`sphpose prepare synthetic` (issue #3)."""

from __future__ import annotations

from sphpose_cli.cli.common import command, not_yet
from sphpose_cli.cli.main import prepare_app


@command(prepare_app, "synthetic", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def synthetic_cmd() -> None:
    """Not built yet (issue #3)."""
    not_yet(3, "sphpose prepare synthetic")
