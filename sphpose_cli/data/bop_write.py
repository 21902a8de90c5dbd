"""Writing BOP datasets: records (metres) to BOP files (mm).

``scene_gt.json`` / ``scene_camera.json`` / ``scene_gt_info.json`` of a scene, ``models_info.json``,
``camera.json``, plus the derived values a writer needs (an object's bbox and diameter from its
points, an instance's ``scene_gt_info`` from its masks). Public names are re-exported by
:mod:`sphpose_cli.data.bop`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

from sphpose_cli.data.bop_files import CameraInfo, GtInstance, ObjectInfo, save_bop_json

# --------------------------------------------------------------------------- encoders (m -> files)


def encode_gt(gts: Iterable[GtInstance]) -> list[dict]:
    """GT instances (metres) to ``scene_gt.json`` entries (mm)."""
    return [{"cam_R_m2c": [float(x) for x in np.asarray(g.R_m2c).reshape(9)],
             "cam_t_m2c": [float(x) * 1000.0 for x in np.asarray(g.t_m2c).reshape(3)],
             "obj_id": int(g.obj_id)} for g in gts]


def encode_camera(cam: CameraInfo) -> dict:
    d = {"cam_K": [float(x) for x in np.asarray(cam.K).reshape(9)], "depth_scale": float(cam.depth_scale)}
    d.update(cam.extra)
    return d


def object_info_to_json(info: ObjectInfo) -> dict:
    """An :class:`ObjectInfo` (metres) to a ``models_info.json`` entry (mm)."""
    d = {"diameter": info.diameter_m * 1000.0}
    for i, a in enumerate("xyz"):
        d[f"min_{a}"] = float(info.bbox_min_m[i]) * 1000.0
    for i, a in enumerate("xyz"):
        d[f"size_{a}"] = float(info.bbox_size_m[i]) * 1000.0
    if info.symmetries_discrete:
        mats = []
        for S in info.symmetries_discrete:
            S = np.array(S, dtype=np.float64).copy()
            S[:3, 3] *= 1000.0
            mats.append([float(x) for x in S.reshape(16)])
        d["symmetries_discrete"] = mats
    if info.symmetries_continuous:
        d["symmetries_continuous"] = [
            {"axis": [float(x) for x in s["axis"]], "offset": [float(x) * 1000.0 for x in s["offset"]]}
            for s in info.symmetries_continuous]
    return d


def object_info_from_points(obj_id: int, name: str, pts_m: np.ndarray, **kw) -> ObjectInfo:
    """Build :class:`ObjectInfo` from model points (N, 3) metres: bbox and exact diameter.

    The diameter is the largest pairwise distance, computed on the convex hull's vertices.
    """
    from scipy.spatial import ConvexHull, distance

    pts = np.asarray(pts_m, dtype=np.float64)
    try:
        hull = pts[ConvexHull(pts).vertices]
    except Exception:  # degenerate (planar) sets
        hull = pts
    if len(hull) > 4000:
        hull = hull[:: int(np.ceil(len(hull) / 4000))]
    diam = float(distance.pdist(hull).max()) if len(hull) > 1 else 0.0
    lo, hi = pts.min(0), pts.max(0)
    return ObjectInfo(obj_id, name, diam, lo, hi - lo, **kw)


# --------------------------------------------------------------------------- writers


def write_models_info(root: str | Path, infos: Iterable[ObjectInfo], models_dir: str = "models") -> None:
    """Write ``models/models_info.json`` (mm) for the given objects."""
    save_bop_json(Path(root) / models_dir / "models_info.json",
                  {str(i.obj_id): object_info_to_json(i) for i in infos})


def write_scene(scene_dir: str | Path, gt: dict[int, list[GtInstance]], cameras: dict[int, CameraInfo],
                gt_info: dict[int, list[dict]] | None = None) -> None:
    """Write a scene's ``scene_gt.json``, ``scene_camera.json`` and (if given) ``scene_gt_info.json``."""
    d = Path(scene_dir)
    save_bop_json(d / "scene_gt.json", {str(k): encode_gt(v) for k, v in gt.items()})
    save_bop_json(d / "scene_camera.json", {str(k): encode_camera(v) for k, v in cameras.items()})
    if gt_info is not None:
        save_bop_json(d / "scene_gt_info.json", {str(k): v for k, v in gt_info.items()})


def write_camera_json(root: str | Path, K: np.ndarray, width: int, height: int, depth_scale: float,
                      name: str = "camera.json") -> None:
    """Write BOP's ``camera.json`` (fx, fy, cx, cy, width, height, depth_scale)."""
    save_bop_json(Path(root) / name, {"cx": float(K[0, 2]), "cy": float(K[1, 2]), "depth_scale": float(depth_scale),
                                      "fx": float(K[0, 0]), "fy": float(K[1, 1]), "height": int(height),
                                      "width": int(width)})


def gt_info_from_masks(mask_full: np.ndarray, mask_visib: np.ndarray, depth_valid: np.ndarray | None = None) -> dict:
    """``scene_gt_info`` entry for one instance from its masks (H, W) bool.

    ``bbox_*`` are [x, y, w, h] pixels, [-1]*4 when empty; ``px_count_valid`` counts visible
    pixels with valid depth; ``visib_fract = px_count_visib / px_count_all`` (0 if all = 0).
    """
    def bbox(m):
        ys, xs = np.nonzero(m)
        if len(xs) == 0:
            return [-1, -1, -1, -1]
        return [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)]

    n_all = int(mask_full.sum())
    n_vis = int(mask_visib.sum())
    n_valid = int((mask_visib & depth_valid).sum()) if depth_valid is not None else n_vis
    return {"bbox_obj": bbox(mask_full), "bbox_visib": bbox(mask_visib), "px_count_all": n_all,
            "px_count_valid": n_valid, "px_count_visib": n_vis,
            "visib_fract": float(n_vis / n_all) if n_all > 0 else 0.0}
