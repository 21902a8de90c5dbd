"""Shared CLI plumbing: the error handling, the consoles, the shared options, the progress bar.

Every fault a user can cause ends in ONE line on stderr (``sphpose: error: ...``) and exit code 2,
with no traceback and no third-party output before it:

- :func:`command` registers a command and turns a :class:`SphposeError` or an ``OSError`` (disk
  full, permission denied) into that line; Ctrl-C exits 130.
- :class:`OneLineGroup` (the app's group class) does the same for typer's usage errors (a bad
  option value, a missing option), which would otherwise print a multi-line box.

The options several commands share are declared once here (``DataOpt``, ``OutOpt``, ``SetOpt``,
``DeviceOpt``, ``SeedOpt``, ``ProfileOpt``), in the one style every command uses:
``name: Annotated[type, typer.Option(...)] = default``. Commands import heavy modules (torch,
cv2) inside their body so that ``sphpose --help`` stays fast.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Annotated, Callable, Optional

import typer
from rich.console import Console
from typer.core import TyperGroup

console = Console()
err_console = Console(stderr=True, highlight=False, soft_wrap=True)

DataOpt = Annotated[Optional[Path], typer.Option("--data", help="BOP dataset folder (made by `sphpose prepare`).")]
OutOpt = Annotated[Path, typer.Option("--out", help="Output location (the command's description says what it holds).")]
SetOpt = Annotated[Optional[list[str]], typer.Option("--set", help="Config override key=value, e.g. "
                                                     "train.lr=3e-4 or model.icp=true (repeatable).")]
DeviceOpt = Annotated[str, typer.Option("--device", help="cpu | cuda | cuda:N.")]
SeedOpt = Annotated[Optional[int], typer.Option("--seed", help="Random seed.")]
ProfileOpt = Annotated[Optional[str], typer.Option("--profile", help="mini | small | paper.")]


def error_line(message: str) -> None:
    """Print ``sphpose: error: <message>`` as one line on stderr."""
    err_console.print(f"sphpose: error: {' '.join(str(message).split())}", markup=False)


def fail(message: str) -> None:
    """Print the one error line and exit with code 2."""
    error_line(message)
    raise typer.Exit(code=2)


def os_error_message(exc: OSError) -> str:
    """``<file>: <what>`` of an OSError (ENOSPC, EACCES, ...)."""
    what = exc.strerror or str(exc)
    return f"{exc.filename}: {what}" if exc.filename else what


def command(app: typer.Typer, name: str | None = None, **kwargs) -> Callable:
    """Register ``fn`` on ``app`` with sphpose's error handling (see the module docstring)."""

    def decorator(fn: Callable) -> Callable:
        @functools.wraps(fn)
        def wrapper(*args, **kw):
            from sphpose_cli.errors import SphposeError

            try:
                return fn(*args, **kw)
            except SphposeError as exc:
                fail(str(exc))
            except OSError as exc:
                fail(os_error_message(exc))
            except KeyboardInterrupt:
                err_console.print("sphpose: interrupted", markup=False)
                raise typer.Exit(code=130)

        app.command(name=name, **kwargs)(wrapper)
        return fn

    return decorator


class OneLineGroup(TyperGroup):
    """The top-level group: usage errors become one ``sphpose: error:`` line and exit 2, and
    third-party libraries are silenced before any command runs."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        import sys

        from typer._click import exceptions as cx

        from sphpose_cli.utils.logging import quiet_third_party

        quiet_third_party()
        try:
            rv = super().main(args=args, prog_name=prog_name, complete_var=complete_var,
                              standalone_mode=False, **extra)
        except cx.NoArgsIsHelpError as exc:  # `sphpose prepare`: the help, as typer prints it
            exc.show()
            rv = exc.exit_code
        except cx.UsageError as exc:
            hint = f" (see {exc.ctx.command_path} --help)" if exc.ctx is not None else ""
            error_line(exc.format_message() + hint)
            rv = 2
        except cx.ClickException as exc:
            error_line(exc.format_message())
            rv = exc.exit_code
        except typer.Abort:
            err_console.print("sphpose: interrupted", markup=False)
            rv = 130
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else 0)


class RichProgress:
    """The CLI's :class:`~sphpose_cli.utils.progress.Progress`: one rich bar per stage, with the
    count, the rate (``unit``/s), elapsed and remaining time and the status text."""

    def __init__(self, unit: str = "items", transient: bool = False):
        self.unit, self.transient = unit, transient
        self.bar = None
        self.task = None

    def start(self, total: int | None, desc: str, done: int = 0) -> None:
        if self.bar is None:
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)
            from rich.text import Text

            unit = self.unit

            class Rate(ProgressColumn):
                def render(self, task):
                    speed = task.finished_speed or task.speed
                    return Text(f"{speed:,.1f} {unit}/s" if speed else f"- {unit}/s")

            self.bar = Progress(TextColumn("{task.description:>9}"), BarColumn(), MofNCompleteColumn(), Rate(),
                                TimeElapsedColumn(), TimeRemainingColumn(), TextColumn("{task.fields[status]}"),
                                console=console, transient=self.transient)
            self.bar.start()
        self.task = self.bar.add_task(desc, total=total, completed=done, status="")

    def advance(self, n: int = 1, status: str = "") -> None:
        if self.bar is not None and self.task is not None:
            self.bar.update(self.task, advance=n, **({"status": status} if status else {}))

    def message(self, text: str) -> None:
        (self.bar.console if self.bar is not None else console).print(text, markup=False, highlight=False,
                                                                       soft_wrap=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None

    def __enter__(self) -> "RichProgress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def parse_ints(text: str | None) -> list[int] | None:
    """Parse ``"1,2,5"`` into ``[1, 2, 5]``; None stays None."""
    if text is None or text == "":
        return None
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        fail(f"expected a comma-separated list of integers, got {text!r}")
    return None
