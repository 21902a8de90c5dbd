"""Shared CLI plumbing: the error wrapper, the consoles, the shared options.

Every command is registered with :func:`command`, which turns a :class:`SphposeError` into one
line on stderr and exit code 2 (no traceback). Commands import heavy modules (torch, cv2) inside
their body so that ``sphpose --help`` stays fast.
"""

from __future__ import annotations

import functools
from typing import Callable

import typer
from rich.console import Console

console = Console()
err_console = Console(stderr=True, highlight=False, soft_wrap=True)


def fail(message: str) -> None:
    """Print ``sphpose: error: <message>`` as one line on stderr and exit with code 2."""
    err_console.print(f"sphpose: error: {message}", markup=False)
    raise typer.Exit(code=2)


def command(app: typer.Typer, name: str | None = None, **kwargs) -> Callable:
    """Register ``fn`` on ``app`` with sphpose's error handling.

    A :class:`SphposeError` becomes one line and exit 2; Ctrl-C exits 130 without a traceback.
    """

    def decorator(fn: Callable) -> Callable:
        @functools.wraps(fn)
        def wrapper(*args, **kw):
            from sphpose_cli.errors import SphposeError

            try:
                return fn(*args, **kw)
            except SphposeError as exc:
                fail(str(exc))
            except KeyboardInterrupt:
                err_console.print("sphpose: interrupted", markup=False)
                raise typer.Exit(code=130)

        app.command(name=name, **kwargs)(wrapper)
        return fn

    return decorator


def parse_ints(text: str | None) -> list[int] | None:
    """Parse ``"1,2,5"`` into ``[1, 2, 5]``; None stays None."""
    if text is None or text == "":
        return None
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        fail(f"expected a comma-separated list of integers, got {text!r}")
    return None

