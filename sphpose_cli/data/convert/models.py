"""Model conversion for the YCB-Video and LINEMOD converters (metres in, mm PLY out).

YCB-Video: ``textured_simple.obj`` -> ``models/obj_{id:06d}.ply`` (mm, with uv and a link to the
texture), ``points.xyz`` -> ``models_eval/obj_{id:06d}.ply`` (mm; the evaluation point set). The
model frame stays the original one: BOP ``ycbv`` shifts each model by a vector v, so
``p_bop = 1000 p_orig + v`` and ``t_bop = 1000 t_orig - R v`` (mm); v = -(bbox centre of
points.xyz in mm), which :func:`ycbv_offset_mm` computes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sphpose_cli.data.bop import ObjectInfo, object_info_from_points, write_models_info
from sphpose_cli.data.convert.common import link
from sphpose_cli.data.convert.ycb_source import mesh_path, read_points_xyz
from sphpose_cli.data.ply import PlyData, write_ply
from sphpose_cli.errors import InputError

YCB_MODEL_FRAME = (
    "Original YCB-Video model frame (models/<class>/points.xyz, textured_simple.obj), in mm. "
    "BOP 'ycbv' models are shifted by a per-object vector v (bbox centre at the origin): "
    "p_bop = 1000*p_orig + v and t_bop = 1000*t_orig - R*v (mm, R unchanged); "
    "v for each object is in stats.ycbv_offset_mm (v = -bbox centre of points.xyz).")


@dataclass
class YcbModel:
    """One YCB object in memory: mesh vertices (V, 3) m, faces (F, 3), uv (V, 2) or None,
    texture path or None, eval points (N, 3) m."""

    obj_id: int
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None
    texture: Path | None
    points: np.ndarray


def load_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, Path | None]:
    """A Wavefront OBJ as (vertices (V, 3) file units, faces (F, 3), uv (V, 2) or None, texture)."""
    import logging

    import trimesh

    logging.getLogger("trimesh").setLevel(logging.ERROR)
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:
        raise InputError(path, f"cannot read OBJ ({exc})") from None
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise InputError(path, "OBJ has no faces")
    uv = getattr(mesh.visual, "uv", None)
    uv = None if uv is None or len(uv) != len(mesh.vertices) else np.asarray(uv, dtype=np.float64)
    tex = path.parent / "texture_map.png"
    return (np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64), uv,
            tex if tex.is_file() else None)


def read_ycb_models(src: Path, classes: list[str]) -> list[YcbModel]:
    """Read and check every class's mesh and points.xyz (metres) before anything is written."""
    out = []
    for i, name in enumerate(classes, 1):
        pts = read_points_xyz(src / "models" / name / "points.xyz")
        mp = mesh_path(src, name)
        v, f, uv, tex = load_obj(mp)
        if np.abs(v).max() > 2.0:
            raise InputError(mp, "vertex coordinates look like mm; YCB-Video models are metres")
        out.append(YcbModel(i, name, v, f, uv, tex, pts))
    return out


def ycbv_offset_mm(points_m: np.ndarray) -> np.ndarray:
    """BOP ``ycbv``'s per-object shift v (3,) mm: minus the bbox centre of ``points.xyz``."""
    lo, hi = points_m.min(0), points_m.max(0)
    return -(lo + hi) / 2.0 * 1000.0


def write_ycb_models(out: Path, models: list[YcbModel], link_mode: str) -> list[ObjectInfo]:
    """Write models/ (mesh, mm), models_eval/ (points, mm) and both models_info.json."""
    infos, eval_infos = [], []
    for m in models:
        fname = f"obj_{m.obj_id:06d}"
        tex_name = None
        if m.texture is not None:
            tex_name = f"{fname}.png"
            link(m.texture, out / "models" / tex_name, link_mode)
        write_ply(out / "models" / f"{fname}.ply", PlyData(m.vertices * 1000.0, m.faces, uv=m.uv,
                                                           texture_file=tex_name))
        write_ply(out / "models_eval" / f"{fname}.ply", PlyData(m.points * 1000.0))
        infos.append(object_info_from_points(m.obj_id, m.name, m.vertices))
        eval_infos.append(object_info_from_points(m.obj_id, m.name, m.points))
    write_models_info(out, infos)
    write_models_info(out, eval_infos, models_dir="models_eval")
    return infos


def parse_models_info_yml(path: Path) -> dict[int, dict]:
    """LINEMOD ``models_info.yml``: {obj_id: {diameter, min_x.., size_x..}} in mm."""
    import yaml

    if not path.is_file():
        raise InputError(path, "models_info.yml not found")
    try:
        raw = yaml.load(path.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        raise InputError(path, f"invalid YAML ({exc})") from None
    if not isinstance(raw, dict):
        raise InputError(path, "expected a mapping obj_id -> info")
    out = {}
    for k, v in raw.items():
        try:
            out[int(k)] = {key: float(v[key]) for key in ("diameter", "min_x", "min_y", "min_z",
                                                           "size_x", "size_y", "size_z")}
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(path, f"bad entry for object {k} ({exc})") from None
    return out


def linemod_object_info(obj_id: int, name: str, yml: dict) -> ObjectInfo:
    """ObjectInfo (metres) from a ``models_info.yml`` entry (mm), diameter taken as given."""
    return ObjectInfo(obj_id, name, yml["diameter"] / 1000.0,
                      np.array([yml["min_x"], yml["min_y"], yml["min_z"]]) / 1000.0,
                      np.array([yml["size_x"], yml["size_y"], yml["size_z"]]) / 1000.0)
