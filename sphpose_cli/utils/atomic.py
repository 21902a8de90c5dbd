"""Atomic file output: write to a temporary file beside the target, then rename.

A reader (or a killed run) never sees a half-written file: either the old file or the new one.
Temporary names carry the writer's process id (``.<name>.<pid>.<random>...``); one left by a
process that no longer runs (killed) is removed the next time the same target is written.
Folders are created with the usual umask-based mode (0755 under umask 022), files 0644.

A failure while writing on a (nearly) full disk is re-raised as ``OSError(ENOSPC)`` naming the
target, whatever the writing library raised (torch.save raises ``RuntimeError``, cv2.imwrite
returns False); the CLI prints it as one line.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

from sphpose_cli.errors import InputError, SphposeError

_UMASK = os.umask(0)
os.umask(_UMASK)
#: below this many free bytes a failed write is reported as "No space left on device"
DISK_FULL_BYTES = 1 << 20


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def _remove_stale(folder: Path, pattern: re.Pattern, legacy: re.Pattern | None = None) -> None:
    """Remove entries of ``folder`` whose name matches ``pattern`` (group 1: the pid) and whose
    process is gone, and those matching ``legacy`` (temporary names without a pid)."""
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for e in entries:
        m = pattern.match(e.name)
        stale = (m is not None and not _alive(int(m.group(1)))) or (legacy is not None and legacy.match(e.name))
        if stale:
            if e.is_dir(follow_symlinks=False):
                shutil.rmtree(e.path, ignore_errors=True)
            else:
                try:
                    os.unlink(e.path)
                except OSError:
                    pass


# Temporary files of atomic_path: ``.<stem>.<pid>.<mkstemp's 8 characters><suffix>.tmp<suffix>``.
_TMP_FILE = re.compile(r"^\..*?\.(\d+)\.[a-z0-9_]{8}(\.[^.]*)?\.tmp(\.[^.]*)?$")
_SWEPT: set[str] = set()


def _sweep_temp_files(folder: Path) -> None:
    """Remove temporary files that dead writers left in ``folder``, once per folder and process:
    a dataset writer puts thousands of files into one folder, and a scan per file would make
    writing it quadratic (a writer's own live files are never stale)."""
    key = os.path.abspath(folder)
    if key not in _SWEPT:
        _remove_stale(folder, _TMP_FILE)
        _SWEPT.add(key)


@contextmanager
def _disk_full_named(path: Path) -> Iterator[None]:
    """Re-raise a failure of the block as ``OSError(ENOSPC)`` naming ``path`` when its file system
    is (nearly) full: the writing library's own error (torch.save's ``RuntimeError``, a False
    from cv2.imwrite) would not say so."""
    try:
        yield
    except (SphposeError, KeyboardInterrupt):
        raise
    except BaseException as exc:
        if getattr(exc, "errno", None) == errno.ENOSPC:
            if getattr(exc, "filename", None):
                raise
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path)) from exc  # a write() names no file
        folder = path
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent
        try:
            free = shutil.disk_usage(folder).free
        except OSError:
            raise exc from None
        if free >= DISK_FULL_BYTES:
            raise
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path)) from exc


def _mkdirs(path: Path) -> None:
    """``mkdir -p`` that names the offending path when a file is in the way."""
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                raise InputError(p, "is a file, not a folder (choose another output path)")
            break
    path.mkdir(parents=True, exist_ok=True)


def _mkdtemp(prefix: str, suffix: str, folder: Path) -> Path:
    """A new temporary folder (mode 0777 & ~umask, not mkdtemp's 0700) in ``folder``."""
    tmp = Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}.", suffix=suffix, dir=folder))
    os.chmod(tmp, 0o777 & ~_UMASK)
    return tmp


def first_missing(path: str | Path) -> Path | None:
    """The top-most folder that creating ``path`` would make (``path`` itself or an ancestor);
    None when ``path`` exists."""
    path = Path(path).absolute()
    if path.exists():
        return None
    top = path
    for p in path.parents:
        if p.exists():
            break
        top = p
    return top


@contextmanager
def removed_on_error(path: str | Path, keep: Callable[[], bool] | None = None,
                     enabled: bool = True) -> Iterator[Path]:
    """On an exception in the block, remove what the block created for ``path``: the top-most
    folder of ``path`` that did not exist before (nothing when ``path`` existed).

    Args:
        keep: called on error; True keeps the output anyway (``train``: a resumable checkpoint).
        enabled: False does nothing (DDP ranks > 0, which write nothing).
    """
    top = first_missing(path) if enabled else None
    try:
        yield Path(path)
    except BaseException:
        if top is not None and top.exists() and not (keep is not None and keep()):
            shutil.rmtree(top, ignore_errors=True)
        raise


def check_output_dir(path: str | Path, flag: str = "--out") -> Path:
    """Refuse an output folder that is a file or lies below one (before any work is done)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(path, f"{flag} must be a folder, but this is an existing file")
    for p in path.parents:
        if p.exists():
            if not p.is_dir():
                raise InputError(p, f"is a file, so {flag} {path} cannot be created below it")
            break
    return path


def check_output_file(path: str | Path, flag: str = "--out") -> Path:
    """Refuse an output file path that is a folder or lies below a file."""
    path = Path(path)
    if path.is_dir():
        raise InputError(path, f"{flag} must be a file path, but this is an existing folder")
    check_output_dir(path.parent, flag)
    return path


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path in ``path``'s folder; rename it onto ``path`` on success.

    The temporary file keeps ``path``'s suffix so that libraries choosing a format by
    extension (cv2.imwrite, matplotlib, torch.save) behave the same.
    """
    path = Path(path)
    _mkdirs(path.parent)
    suffix = f"{path.suffix}.tmp{path.suffix}"
    _sweep_temp_files(path.parent)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.{os.getpid()}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        with _disk_full_named(path):
            yield tmp_path
            if tmp_path.exists():  # mkstemp makes 0600 files; give the usual umask-based mode
                os.chmod(tmp_path, 0o666 & ~_UMASK)
            os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text(path: str | Path, text: str) -> None:
    """Atomically write ``text`` (UTF-8) to ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes(path: str | Path, data: bytes) -> None:
    """Atomically write ``data`` to ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_json(path: str | Path, obj: Any, indent: int | None = 2) -> None:
    """Atomically write ``obj`` as JSON (keys in insertion order, final newline)."""
    write_text(path, json.dumps(obj, indent=indent) + "\n")


def write_image(path: str | Path, img, params: list[int] | tuple[int, ...] = ()) -> None:
    """Atomically write an image with ``cv2.imwrite`` (format by suffix), checking its result.

    Args:
        img: (H, W) or (H, W, 3) BGR array, as OpenCV takes it. params: ``cv2.IMWRITE_*`` pairs.
    Raises:
        OSError naming ``path`` when OpenCV writes nothing (ENOSPC on a full disk).
    """
    import cv2

    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), img, list(params)):
            raise OSError(errno.EIO, "OpenCV could not write the image", str(path))


@contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path`` whole.

    Use for outputs that are several files (an evaluation folder, a run's table set): on error
    nothing is left, and an earlier complete ``path`` is only replaced once the new one is done.
    """
    path = Path(path)
    _mkdirs(path.parent)
    # legacy: names of writers from before the pid was in them (``.<name>.<random>.tmp``)
    _remove_stale(path.parent, re.compile(rf"^\.{re.escape(path.name)}\.(\d+)\.[^.]+\.tmp$"),
                  legacy=re.compile(rf"^\.{re.escape(path.name)}\.[^.]+\.tmp$"))
    tmp = _mkdtemp(f".{path.name}.", ".tmp", path.parent)
    try:
        with _disk_full_named(path):
            yield tmp
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old)
        else:
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


@contextmanager
def staged_into(out_dir: str | Path) -> Iterator[Path]:
    """Yield a staging folder; on success move each entry of it into ``out_dir``.

    Unlike :func:`atomic_dir`, files already in ``out_dir`` that the stage does not write are
    kept. On an error nothing new appears in ``out_dir``, and an ``out_dir`` this call created is
    removed again. Stale stages of killed runs (``.stage.*`` of a process that is gone, or of the
    older pid-less naming) are removed first.
    """
    out_dir = check_output_dir(out_dir)
    with removed_on_error(out_dir):
        _mkdirs(out_dir)
        _remove_stale(out_dir, re.compile(r"^\.stage\.(\d+)\.[^.]+$"), legacy=re.compile(r"^\.stage\.[^.]+$"))
        stage = _mkdtemp(".stage.", "", out_dir)
        try:
            with _disk_full_named(out_dir):
                yield stage
                for entry in sorted(stage.iterdir()):
                    dest = out_dir / entry.name
                    if dest.is_dir() and not dest.is_symlink():
                        shutil.rmtree(dest)
                    os.replace(entry, dest)
        finally:
            if stage.exists():
                shutil.rmtree(stage)
