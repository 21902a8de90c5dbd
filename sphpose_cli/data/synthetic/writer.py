"""Writing the models folder and one rendered scene in BOP layout (mm at the file boundary)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sphpose_cli.data.bop import (CameraInfo, GtInstance, ObjectInfo, gt_info_from_masks, object_info_from_points,
                                  write_models_info, write_scene)
from sphpose_cli.data.images import metres_to_depth, write_mask, write_rgb, write_u16
from sphpose_cli.data.ply import PlyData, write_ply
from sphpose_cli.data.synthetic.mesh import Mesh


def object_infos(meshes: list[Mesh]) -> list[ObjectInfo]:
    """BOP object infos (ids 1..n in list order): exact diameter, bbox, symmetries from ``meta``."""
    return [object_info_from_points(i + 1, m.name, m.vertices,
                                    symmetries_discrete=list(m.meta.get("symmetries_discrete", [])),
                                    symmetries_continuous=list(m.meta.get("symmetries_continuous", [])),
                                    symmetric=bool(m.meta.get("symmetric", False)))
            for i, m in enumerate(meshes)]


def write_models(models_dir: Path, meshes: list[Mesh]) -> None:
    """``obj_{id:06d}.ply`` in mm (vertex colours and/or uv + ``obj_{id:06d}.png``) and models_info.json."""
    models_dir.mkdir(parents=True, exist_ok=True)
    for i, m in enumerate(meshes):
        stem = f"obj_{i + 1:06d}"
        tex_name = None
        if m.texture is not None and m.uv is not None:
            tex_name = f"{stem}.png"
            write_rgb(models_dir / tex_name, m.texture)
        write_ply(models_dir / f"{stem}.ply",
                  PlyData(m.vertices * 1000.0, m.faces, None, m.colors, m.uv if tex_name else None, tex_name))
    write_models_info(models_dir.parent, object_infos(meshes), models_dir=models_dir.name)


def write_frame(scene_dir: Path, im_id: int, rgb: np.ndarray, depth_m: np.ndarray, depth_scale: float,
                visib: list[np.ndarray], full: list[np.ndarray], rgb_ext: str) -> list[dict]:
    """Write one frame's rgb, depth (uint16, ``depth_scale`` mm/unit) and masks; return its gt_info.

    rgb (H, W, 3) uint8; depth_m (H, W) float32 metres (0 = no return); visib/full: per
    instance (H, W) bool, in ``scene_gt`` order.
    """
    raw = metres_to_depth(depth_m, depth_scale)
    write_rgb(scene_dir / "rgb" / f"{im_id:06d}{rgb_ext}", rgb)
    write_u16(scene_dir / "depth" / f"{im_id:06d}.png", raw)
    infos = []
    for gt_id, (mv, mf) in enumerate(zip(visib, full)):
        write_mask(scene_dir / "mask" / f"{im_id:06d}_{gt_id:06d}.png", mf)
        write_mask(scene_dir / "mask_visib" / f"{im_id:06d}_{gt_id:06d}.png", mv)
        infos.append(gt_info_from_masks(mf, mv, raw > 0))
    return infos


def write_scene_files(scene_dir: Path, gts: dict[int, list[GtInstance]], cams: dict[int, CameraInfo],
                      infos: dict[int, list[dict]]) -> None:
    """The scene's three JSON files (BOP style)."""
    write_scene(scene_dir, gts, cams, infos)
