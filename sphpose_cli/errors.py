"""User-facing errors.

Library code raises :class:`SphposeError` (or a subclass) with a message that names the file
(and line) and what is wrong. The CLI turns it into one line on stderr and exit code 2, with no
traceback (see :func:`sphpose_cli.cli.common.command`).
"""

from __future__ import annotations

from pathlib import Path


class SphposeError(Exception):
    """An error caused by the user's input: printed as one line, exit code 2."""


class InputError(SphposeError):
    """Bad input file or folder.

    Args:
        path: the offending file or folder.
        what: what is wrong, as a short phrase.
        line: 1-based line number inside ``path``, where it applies.
    """

    def __init__(self, path: str | Path, what: str, line: int | None = None):
        self.path = Path(path)
        self.what = what
        self.line = line
        where = f"{self.path}:{line}" if line is not None else f"{self.path}"
        super().__init__(f"{where}: {what}")
