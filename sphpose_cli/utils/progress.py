"""The one progress protocol of the library: long loops report through a :class:`Progress`.

Library functions take ``progress: Progress | None`` and never draw anything themselves; the CLI
passes a rich bar (:class:`sphpose_cli.cli.common.RichProgress`), tests pass a recorder, and
``None`` means :data:`NO_PROGRESS`. A loop calls::

    progress.start(total, "render")      # a new stage: total units (None: unknown)
    progress.advance(n, status="...")    # n more units done; status: a short text beside the bar
    progress.message("epoch 1: ...")     # a line printed above the bars
    progress.close()                     # the caller that created the bar closes it

A function may start several stages one after the other (``prepare``: validate, then write).
"""

from __future__ import annotations

from typing import Protocol


class Progress(Protocol):
    """Receiver of a loop's progress (see the module docstring)."""

    def start(self, total: int | None, desc: str, done: int = 0) -> None:
        """Begin stage ``desc`` of ``total`` units, ``done`` of them already done (a resumed run)."""

    def advance(self, n: int = 1, status: str = "") -> None:
        """``n`` more units of the current stage are done; ``status`` replaces the status text."""

    def message(self, text: str) -> None:
        """Show one line of text (a per-epoch summary, a warning)."""

    def close(self) -> None:
        """Stop drawing; later calls are ignored."""


class NullProgress:
    """A :class:`Progress` that ignores everything."""

    def start(self, total: int | None, desc: str, done: int = 0) -> None:
        pass

    def advance(self, n: int = 1, status: str = "") -> None:
        pass

    def message(self, text: str) -> None:
        pass

    def close(self) -> None:
        pass


NO_PROGRESS = NullProgress()


def or_null(progress: Progress | None) -> Progress:
    """``progress``, or :data:`NO_PROGRESS` for None."""
    return NO_PROGRESS if progress is None else progress
