"""Pose predictions: the record, the BOP results CSV reader/writer, highest-score selection.

BOP results CSV (bop_toolkit ``inout.load_bop_results``/``save_bop_results``, bop19)::

    scene_id,im_id,obj_id,score,R,t,time
    48,1,2,0.93,r11 r12 r13 r21 r22 r23 r31 r32 r33,tx ty tz,0.05

``R`` row-major, ``t`` in **mm**, ``time`` seconds (−1 = unknown). The header is optional and
only recognised as the first line. Every value is checked; a bad line is an
:class:`~sphpose_cli.errors.InputError` naming the file and line.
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


def parse_bop_line(text: str, path: Path, line: int) -> PosePrediction:
    """One CSV data line to a :class:`PosePrediction` (t converted mm → m, R projected on SO(3))."""
    fields = text.split(",")
    if len(fields) != 7:
        raise InputError(path, f"expected 7 comma-separated fields ({BOP_HEADER}), got {len(fields)}", line)
    scene = _int(fields[0], "scene_id", path, line)
    im = _int(fields[1], "im_id", path, line)
    obj = _int(fields[2], "obj_id", path, line)
    score = _float(fields[3], "score", path, line)
    R = checked_rotation(_floats(fields[4], 9, "R", path, line).reshape(3, 3), path, line)
    t = _floats(fields[5], 3, "t", path, line) / 1000.0
    time_s = _float(fields[6], "time", path, line)
    return PosePrediction(scene, im, obj, score, R, t, time_s)


def read_bop_csv(path: str | Path, obj_ids: Iterable[int] | None = None,
                 frames: Iterable[tuple[int, int]] | None = None) -> list[PosePrediction]:
    """Read a BOP results CSV into predictions (metres).

    Args:
        path: the CSV file.
        obj_ids: the dataset's object ids; another obj_id is an error (when given).
        frames: the split's (scene_id, im_id) pairs; a line naming another is an error (when given).
    Raises:
        InputError: unreadable file, or a bad line (with its line number).
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise InputError(path, "predictions file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read ({exc})") from None
    known_obj = set(obj_ids) if obj_ids is not None else None
    known_frames = set(frames) if frames is not None else None
    scenes = {s for s, _ in known_frames} if known_frames is not None else None
    out = []
    for no, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        if no == 1 and text.strip().replace(" ", "").startswith("scene_id"):
            continue
        p = parse_bop_line(text, path, no)
        if known_obj is not None and p.obj_id not in known_obj:
            raise InputError(path, f"unknown obj_id {p.obj_id} (dataset has {sorted(known_obj)})", no)
        if known_frames is not None and (p.scene_id, p.im_id) not in known_frames:
            what = (f"scene {p.scene_id} is not in the dataset split" if p.scene_id not in scenes
                    else f"image {p.im_id} of scene {p.scene_id} is not in the dataset split")
            raise InputError(path, what, no)
        out.append(p)
    return out


def format_bop_line(p: PosePrediction) -> str:
    """One CSV line for ``p`` (t in mm, R row-major, shortest round-trip floats)."""
    R = " ".join(repr(float(x)) for x in np.asarray(p.R_m2c, dtype=np.float64).reshape(9))
    t = " ".join(repr(float(x) * 1000.0) for x in np.asarray(p.t_m2c, dtype=np.float64).reshape(3))
    return f"{p.scene_id},{p.im_id},{p.obj_id},{float(p.score)!r},{R},{t},{float(p.time_s)!r}"


def write_bop_csv(path: str | Path, preds: Iterable[PosePrediction]) -> None:
    """Atomically write predictions as a BOP results CSV, header first."""
    write_text(path, "\n".join([BOP_HEADER] + [format_bop_line(p) for p in preds]) + "\n")
