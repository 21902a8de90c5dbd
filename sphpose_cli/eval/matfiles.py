"""PoseCNN RSS2018 and DenseFusion result folders (``.mat``), as in docs/evaluation.md §4.

- PoseCNN ``results_PoseCNN_RSS2018/%06d.mat``: ``rois`` K×≥6 (MATLAB column 2 = class, 1-based
  into the dataset's object order; column 7, when present, is read as the score), ``poses`` and
  ``poses_icp`` K×7 ``[qw qx qy qz tx ty tz]`` (quaternion w first, t metres, object→camera).
- DenseFusion ``Densefusion_{iterative,wo_refine}_result/%04d.mat``: ``poses`` K×7, row k
  belongs to row k of PoseCNN's ``rois`` of the same frame (``--rois`` names that folder).
- The YCB_Video_toolbox's own ``results_PoseCNN/%04d.mat`` (2017, read by its
  ``evaluate_poses_keyframe.m``; also ``poses_multiview[_icp]``) has the same variables with
  4-digit names: a folder holding ``0000.mat`` and no ``000000.mat`` is read that way.
- File ``i`` is frame ``i`` of the keyframe list (0-based). Each file must exist.
- A zero quaternion (DenseFusion's marker for a lost detection) or a non-finite row is a failed
  detection: no prediction, counted in ``stats["failed_rows"]``.
- Also accepted for ``poses``: ``[R|t]`` stacks 3×4×K, and a single 3×4 (``loadmat`` drops
  MATLAB's trailing singleton when K = 1); an all-zero ``[R|t]`` is a failed detection.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from sphpose_cli.errors import InputError
from sphpose_cli.eval.predictions import PosePrediction, checked_rotation
from sphpose_cli.geometry.rotations import quat_wxyz_to_R


def load_mat(path: Path, names: Sequence[str]) -> dict[str, np.ndarray]:
    """Read variables ``names`` from a ``.mat`` file; missing/unreadable file or variable → InputError."""
    from scipy.io import loadmat

    if not path.is_file():
        raise InputError(path, "result file not found")
    try:
        m = loadmat(str(path))
    except Exception as exc:  # scipy raises several types (MatReadError, ValueError, OSError...)
        raise InputError(path, f"unreadable .mat file ({type(exc).__name__}: {exc})") from None
    out = {}
    for n in names:
        if n not in m:
            have = ", ".join(k for k in m if not k.startswith("__")) or "none"
            raise InputError(path, f"no variable {n!r} (has: {have})")
        try:
            out[n] = np.asarray(m[n], dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(path, f"variable {n!r} is not numeric") from None
    return out


def parse_rois(rois: np.ndarray, path: Path, n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """PoseCNN ``rois`` to (classes (K,) int 1-based, scores (K,) float). Empty → K = 0."""
    if rois.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    rois = np.atleast_2d(rois)
    if rois.ndim != 2 or rois.shape[1] < 2:
        raise InputError(path, f"'rois' must be K×≥2 (class in column 2), got shape {rois.shape}")
    cls = rois[:, 1]
    if not np.all(np.isfinite(cls)) or np.any(cls != np.round(cls)):
        raise InputError(path, "'rois' column 2 (class) must be integers")
    cls = cls.astype(int)
    bad = (cls < 1) | (cls > n_classes)
    if np.any(bad):
        raise InputError(path, f"'rois' row {int(np.argmax(bad)) + 1}: class {cls[bad][0]} not in 1..{n_classes}")
    scores = rois[:, 6] if rois.shape[1] >= 7 else np.ones(len(cls))
    scores = np.where(np.isfinite(scores), scores, -np.inf)
    return cls, scores


def parse_poses(arr: np.ndarray, path: Path, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A ``poses`` variable to (R (K, 3, 3), t (K, 3) metres, ok (K,) bool).

    Accepts K×7 quaternion rows (w first), a (7,) row, 3×4×K ``[R|t]`` stacks and a single 3×4.
    Rows with ``ok = False`` (zero quaternion / zero ``[R|t]`` / non-finite) are failed detections.
    """
    if arr.size == 0:
        return np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0, dtype=bool)
    if arr.ndim == 2 and arr.shape == (3, 4):
        arr = arr[:, :, None]
    if arr.ndim == 3 and arr.shape[:2] == (3, 4):
        K = arr.shape[2]
        R = np.transpose(arr[:, :3, :], (2, 0, 1)).copy()
        t = arr[:, 3, :].T.copy()
        ok = np.all(np.isfinite(arr.reshape(12, K)), axis=0) & np.any(arr[:, :3, :].reshape(9, K) != 0, axis=0)
        for k in np.nonzero(ok)[0]:
            R[k] = checked_rotation(R[k], path, None)
        return R, t, ok
    rows = np.atleast_2d(arr)
    if rows.ndim != 2 or rows.shape[1] != 7:
        raise InputError(path, f"{name!r} must be K×7 [qw qx qy qz tx ty tz] or 3×4×K [R|t], got shape {arr.shape}")
    q, t = rows[:, :4], rows[:, 4:7]
    ok = np.all(np.isfinite(rows), axis=1) & (np.linalg.norm(np.nan_to_num(q), axis=1) > 1e-8)
    R = np.tile(np.eye(3), (len(rows), 1, 1))
    if np.any(ok):
        R[ok] = quat_wxyz_to_R(q[ok])
    return R, t.copy(), ok


def _frame_predictions(frame: tuple[int, int], cls: np.ndarray, scores: np.ndarray, R, t, ok,
                       obj_ids: Sequence[int], path: Path) -> tuple[list[PosePrediction], int]:
    if len(cls) != len(ok):
        raise InputError(path, f"{len(ok)} pose rows but {len(cls)} rois rows (they must align)")
    out = [PosePrediction(frame[0], frame[1], int(obj_ids[c - 1]), float(s), R[k], t[k])
           for k, (c, s) in enumerate(zip(cls, scores)) if ok[k]]
    return out, int(np.sum(~ok))


def posecnn_name(folder: Path) -> str:
    """The file-name pattern of a PoseCNN results folder: ``%06d.mat`` (RSS2018) or ``%04d.mat``
    (the toolbox's ``results_PoseCNN``); neither first file present is an InputError."""
    if (folder / "000000.mat").is_file():
        return "{:06d}.mat"
    if (folder / "0000.mat").is_file():
        return "{:04d}.mat"
    raise InputError(folder, "no 000000.mat (results_PoseCNN_RSS2018) or 0000.mat (results_PoseCNN) in the folder")


def read_posecnn_folder(folder: str | Path, obj_ids: Sequence[int], frames: Sequence[tuple[int, int]],
                        icp: bool = False) -> tuple[list[PosePrediction], dict]:
    """Read PoseCNN ``%06d.mat`` (RSS2018) or ``%04d.mat`` (toolbox) files, one per frame of ``frames``.

    Args:
        folder: the result folder.
        obj_ids: the dataset's object ids in dataset order (class c → ``obj_ids[c − 1]``).
        frames: ordered (scene_id, im_id) list (the keyframe list); file i ↔ frames[i].
        icp: read ``poses_icp`` instead of ``poses``.
    Returns:
        predictions (metres) and stats {"files", "rows", "failed_rows"}.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "PoseCNN result folder not found")
    var = "poses_icp" if icp else "poses"
    name = posecnn_name(folder)
    preds, rows, failed = [], 0, 0
    for i, frame in enumerate(frames):
        path = folder / name.format(i)
        m = load_mat(path, ["rois", var])
        cls, scores = parse_rois(m["rois"], path, len(obj_ids))
        R, t, ok = parse_poses(m[var], path, var)
        p, f = _frame_predictions(frame, cls, scores, R, t, ok, obj_ids, path)
        preds += p
        rows += len(ok)
        failed += f
    return preds, {"files": len(frames), "rows": rows, "failed_rows": failed}


def read_densefusion_folder(folder: str | Path, rois_dir: str | Path, obj_ids: Sequence[int],
                            frames: Sequence[tuple[int, int]]) -> tuple[list[PosePrediction], dict]:
    """Read DenseFusion ``%04d.mat`` files (``poses`` K×7), classes from PoseCNN ``rois``.

    Args:
        folder: e.g. ``Densefusion_iterative_result``.
        rois_dir: the PoseCNN ``results_PoseCNN_RSS2018`` folder (``%06d.mat`` with ``rois``).
        obj_ids, frames: as :func:`read_posecnn_folder`.
    """
    folder, rois_dir = Path(folder), Path(rois_dir)
    if not folder.is_dir():
        raise InputError(folder, "DenseFusion result folder not found")
    if not rois_dir.is_dir():
        raise InputError(rois_dir, "PoseCNN rois folder (--rois) not found")
    name = posecnn_name(rois_dir)
    preds, rows, failed = [], 0, 0
    for i, frame in enumerate(frames):
        rpath = rois_dir / name.format(i)
        cls, scores = parse_rois(load_mat(rpath, ["rois"])["rois"], rpath, len(obj_ids))
        path = folder / f"{i:04d}.mat"
        R, t, ok = parse_poses(load_mat(path, ["poses"])["poses"], path, "poses")
        p, f = _frame_predictions(frame, cls, scores, R, t, ok, obj_ids, path)
        preds += p
        rows += len(ok)
        failed += f
    return preds, {"files": len(frames), "rows": rows, "failed_rows": failed}
