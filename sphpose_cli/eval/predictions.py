"""Pose predictions: the record, the BOP results CSV reader/writer, highest-score selection.

BOP results CSV (bop_toolkit ``inout.load_bop_results``/``save_bop_results``, bop19)::

    scene_id,im_id,obj_id,score,R,t,time
    48,1,2,0.93,r11 r12 r13 r21 r22 r23 r31 r32 r33,tx ty tz,0.05

``R`` row-major, ``t`` in **mm**, ``time`` seconds (−1 = unknown). Every value is checked; a bad
line is an :class:`~sphpose_cli.errors.InputError` naming the file and line.

Dialects accepted (what Excel and other tools write): a UTF-8 BOM, CRLF line ends, and a header
(first non-blank line) with the columns in any order; columns are then read by name, ``time`` is
optional (−1) and other columns are ignored. Without a header the seven bop19 columns are
positional. A header that lacks a column is an error naming it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from sphpose_cli.errors import InputError
from sphpose_cli.geometry.rotations import project_to_SO3, rotation_error
from sphpose_cli.utils.atomic import write_text

BOP_HEADER = "scene_id,im_id,obj_id,score,R,t,time"
#: Largest accepted deviation of a predicted R from a rotation (max |R Rᵀ − I|, |det R − 1|).
ROT_TOL = 1e-3


@dataclass
class PosePrediction:
    """One estimated pose. R_m2c (3, 3) float64 rotation; t_m2c (3,) float64 metres, camera frame.

    score: higher is more confident (selection per (scene, image, object)); time_s: −1 unknown.
    """

    scene_id: int
    im_id: int
    obj_id: int
    score: float
    R_m2c: np.ndarray
    t_m2c: np.ndarray
    time_s: float = -1.0

    @property
    def key(self) -> tuple[int, int, int]:
        return (self.scene_id, self.im_id, self.obj_id)


def best_per_key(preds: Iterable[PosePrediction]) -> dict[tuple[int, int, int], PosePrediction]:
    """Keep the highest-score prediction per (scene_id, im_id, obj_id); ties keep the first."""
    best: dict[tuple[int, int, int], PosePrediction] = {}
    for p in preds:
        cur = best.get(p.key)
        if cur is None or p.score > cur.score:
            best[p.key] = p
    return best


def checked_rotation(R: np.ndarray, path: Path, line: int | None, tol: float = ROT_TOL) -> np.ndarray:
    """``R`` (3, 3) projected onto SO(3); InputError when it is not a rotation within ``tol``.

    The projection (≤ tol) makes ADD-S in the estimate's model frame equal the camera-frame value.
    """
    if not np.all(np.isfinite(R)):
        raise InputError(path, "R has NaN or inf", line)
    err = rotation_error(R)
    if err > tol:
        raise InputError(path, f"R is not a rotation (max |R Rᵀ − I|, |det R − 1| = {err:.3g} > {tol:g})", line)
    return project_to_SO3(R)


# --------------------------------------------------------------------------- CSV


def _floats(text: str, n: int, what: str, path: Path, line: int) -> np.ndarray:
    parts = text.split()
    if len(parts) != n:
        raise InputError(path, f"{what} must be {n} space-separated numbers, got {len(parts)}", line)
    try:
        vals = np.array([float(p) for p in parts], dtype=np.float64)
    except ValueError:
        raise InputError(path, f"{what} is not numeric: {text.strip()!r}", line) from None
    if not np.all(np.isfinite(vals)):
        raise InputError(path, f"{what} has NaN or inf", line)
    return vals


def _int(text: str, what: str, path: Path, line: int) -> int:
    try:
        return int(text.strip())
    except ValueError:
        raise InputError(path, f"{what} is not an integer: {text.strip()!r}", line) from None


def _float(text: str, what: str, path: Path, line: int) -> float:
    try:
        v = float(text.strip())
    except ValueError:
        raise InputError(path, f"{what} is not numeric: {text.strip()!r}", line) from None
    if not math.isfinite(v):
        raise InputError(path, f"{what} is NaN or inf", line)
    return v


COLUMNS = tuple(BOP_HEADER.split(","))
#: Positional columns of a file without a header.
POSITIONAL = {c: k for k, c in enumerate(COLUMNS)}


def parse_header(text: str, path: Path) -> dict[str, int] | None:
    """The column map {name: field index} of a header line, or None when ``text`` is data."""
    names = [f.strip().strip('"').lower() for f in text.split(",")]
    if not any(n in ("scene_id", "im_id", "obj_id") for n in names):
        return None
    cols = {c: names.index(c.lower()) for c in COLUMNS if c.lower() in names}
    missing = [c for c in COLUMNS if c not in cols and c != "time"]
    if missing:
        raise InputError(path, f"header lacks column {missing[0]!r} (needs {BOP_HEADER}; time is optional)", 1)
    return cols


def parse_bop_line(text: str, path: Path, line: int, cols: dict[str, int] | None = None) -> PosePrediction:
    """One CSV data line to a :class:`PosePrediction` (t converted mm → m, R projected on SO(3)).

    ``cols``: the header's column map (default: the seven bop19 columns in order).
    """
    fields = text.split(",")
    if cols is None:
        cols = POSITIONAL
        if len(fields) != 7:
            raise InputError(path, f"expected 7 comma-separated fields ({BOP_HEADER}), got {len(fields)}", line)
    elif len(fields) <= max(cols.values()):
        raise InputError(path, f"expected {max(cols.values()) + 1} comma-separated fields as in the header, "
                               f"got {len(fields)}", line)
    f = {c: fields[k] for c, k in cols.items()}
    scene = _int(f["scene_id"], "scene_id", path, line)
    im = _int(f["im_id"], "im_id", path, line)
    obj = _int(f["obj_id"], "obj_id", path, line)
    score = _float(f["score"], "score", path, line)
    R = checked_rotation(_floats(f["R"], 9, "R", path, line).reshape(3, 3), path, line)
    t = _floats(f["t"], 3, "t", path, line) / 1000.0
    time_s = _float(f["time"], "time", path, line) if "time" in f else -1.0
    return PosePrediction(scene, im, obj, score, R, t, time_s)


def read_bop_csv(path: str | Path, obj_ids: Iterable[int] | None = None,
                 frames: Iterable[tuple[int, int]] | None = None, stats: dict | None = None) -> list[PosePrediction]:
    """Read a BOP results CSV into predictions (metres).

    Args:
        path: the CSV file.
        obj_ids: the dataset's object ids; another obj_id is an error (when given).
        frames: the evaluated (scene_id, im_id) pairs; rows for other images are counted and
            ignored, as bop_toolkit's evaluation ignores them (when given).
        stats: when given, filled with ``rows`` (data lines), ``ignored_rows`` and
            ``ignored_example`` ((scene_id, im_id) of the first ignored row, or None).
    Raises:
        InputError: unreadable file, a bad header, or a bad line (with its line number).
    """
    path = Path(path)
    try:
        lines = path.read_bytes().decode("utf-8-sig").splitlines()
    except FileNotFoundError:
        raise InputError(path, "predictions file not found") from None
    except IsADirectoryError:
        raise InputError(path, "is a folder, not a predictions CSV (a result folder needs --format)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read ({exc})") from None
    known_obj = set(obj_ids) if obj_ids is not None else None
    known_frames = set(frames) if frames is not None else None
    out, cols, first, ignored, example, n_rows = [], None, True, 0, None, 0
    for no, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        if first:
            first = False
            cols = parse_header(text, path)
            if cols is not None:
                continue
        n_rows += 1
        p = parse_bop_line(text, path, no, cols)
        if known_obj is not None and p.obj_id not in known_obj:
            raise InputError(path, f"unknown obj_id {p.obj_id}: the dataset has no model for it "
                                   f"(it has {sorted(known_obj)})", no)
        if known_frames is not None and (p.scene_id, p.im_id) not in known_frames:
            ignored += 1
            example = example or (p.scene_id, p.im_id)
            continue
        out.append(p)
    if stats is not None:
        stats.update(rows=n_rows, ignored_rows=ignored, ignored_example=example)
    return out


def format_bop_line(p: PosePrediction) -> str:
    """One CSV line for ``p`` (t in mm, R row-major, shortest round-trip floats)."""
    R = " ".join(repr(float(x)) for x in np.asarray(p.R_m2c, dtype=np.float64).reshape(9))
    t = " ".join(repr(float(x) * 1000.0) for x in np.asarray(p.t_m2c, dtype=np.float64).reshape(3))
    return f"{p.scene_id},{p.im_id},{p.obj_id},{float(p.score)!r},{R},{t},{float(p.time_s)!r}"


def write_bop_csv(path: str | Path, preds: Iterable[PosePrediction]) -> None:
    """Atomically write predictions as a BOP results CSV, header first."""
    write_text(path, "\n".join([BOP_HEADER] + [format_bop_line(p) for p in preds]) + "\n")
