"""`sphpose prepare ycb | linemod | bop` (issue #4)."""

from __future__ import annotations

from sphpose_cli.cli.common import command, not_yet
from sphpose_cli.cli.main import prepare_app

_CTX = {"allow_extra_args": True, "ignore_unknown_options": True}


@command(prepare_app, "ycb", context_settings=_CTX)
def ycb_cmd() -> None:
    """Not built yet (issue #4)."""
    not_yet(4, "sphpose prepare ycb")


@command(prepare_app, "linemod", context_settings=_CTX)
def linemod_cmd() -> None:
    """Not built yet (issue #4)."""
    not_yet(4, "sphpose prepare linemod")


@command(prepare_app, "bop", context_settings=_CTX)
def bop_cmd() -> None:
    """Not built yet (issue #4)."""
    not_yet(4, "sphpose prepare bop")
