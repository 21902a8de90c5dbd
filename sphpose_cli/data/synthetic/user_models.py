"""``--models DIR``: the user's own meshes (.obj+.mtl+textures, .ply, .glb/.gltf, .stl) via trimesh.

One object per file, in sorted file order. Optional ``DIR/models.yaml`` maps a file name to::

    duck.obj: {name: duck, scale: 0.05, symmetric: false}
    can.ply:  {unit: mm, symmetries_continuous: [{axis: [0, 0, 1], offset: [0, 0, 0]}]}

``scale`` is metres per mesh unit (one number, or three for x, y, z); ``unit: m|cm|mm`` is the
same thing by name. Without either, a mesh whose largest extent is > 30 units is taken as mm
and one of 3-30 units as cm, with a printed warning. ``symmetries_discrete`` (lists of 16
numbers, row-major 4x4, t in mm) and ``symmetries_continuous`` ({axis, offset mm}) are BOP's
form and are copied into ``models_info.json``; ``symmetric`` (ADD(-S)) defaults to whether any
symmetry is given. The model frame is the file's frame, scaled to metres.
"""

from __future__ import annotations

import logging
import re
import sys
from pathlib import Path
from typing import Callable

import numpy as np

from sphpose_cli.data.synthetic.mesh import Mesh
from sphpose_cli.errors import InputError

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_KEYS = {"name", "scale", "unit", "symmetric", "symmetries_discrete", "symmetries_continuous"}


def _warn_stderr(msg: str) -> None:
    print(f"warning: {msg}", file=sys.stderr)


def read_models_yaml(folder: Path) -> dict[str, dict]:
    """``folder/models.yaml`` as {file name: settings} ({} when absent); bad content → InputError."""
    path = folder / "models.yaml"
    if not path.exists():
        return {}
    import yaml

    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", None)
        raise InputError(path, f"invalid YAML ({getattr(exc, 'problem', exc)})",
                         line=None if line is None else line + 1) from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise InputError(path, "expected a mapping of mesh file name -> {name, scale, unit, symmetric, ...}")
    for fname, s in data.items():
        bad = set(s) - _KEYS
        if bad:
            raise InputError(path, f"{fname}: unknown key(s) {sorted(bad)} (allowed: {sorted(_KEYS)})")
        if not (folder / str(fname)).is_file():
            raise InputError(path, f"{fname}: no such mesh file in {folder}")
    return {str(k): v for k, v in data.items()}


def missing_texture_refs(path: Path) -> list[str]:
    """Warnings for each missing .mtl or texture that ``path`` (.obj/.ply) refers to.

    Such a mesh still loads (as trimesh and Blender load it): its faces get the material's
    diffuse colour, or a default grey without a material.
    """
    out = []
    if path.suffix.lower() == ".obj":
        text = path.read_text(errors="replace")
        for m in re.finditer(r"^\s*mtllib\s+(.+?)\s*$", text, re.M):
            mtl = path.parent / m.group(1)
            if not mtl.is_file():
                out.append(f"{mtl}: material file missing (referenced by {path.name}); using a default colour")
                continue
            for t in re.finditer(r"^\s*map_Kd\s+(?:-\S+\s+\S+\s+)*(.+?)\s*$", mtl.read_text(errors="replace"), re.M):
                tex = mtl.parent / t.group(1)
                if not tex.is_file():
                    out.append(f"{tex}: texture file missing (referenced by {mtl.name}); "
                               "using the material's colour")
    elif path.suffix.lower() == ".ply":
        head = path.read_bytes()[:4096].split(b"end_header")[0].decode("ascii", errors="replace")
        for m in re.finditer(r"^comment\s+TextureFile\s+(.+?)\s*$", head, re.M):
            tex = path.parent / m.group(1)
            if not tex.is_file():
                out.append(f"{tex}: texture file missing (referenced by {path.name}); using a default colour")
    return out


def check_obj_text(path: Path) -> None:
    """Raise unless ``path`` looks like a Wavefront OBJ: text with at least one ``v x y z`` line."""
    data = path.read_bytes()
    if b"\x00" in data or not re.search(rb"^\s*v\s+\S+\s+\S+\s+\S+", data, re.M):
        raise InputError(path, "not a valid OBJ file (no 'v x y z' vertex lines; binary or corrupt?)")


def _visual_arrays(tm) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """(colors (N, 3) uint8 | None, uv (N, 2) | None, texture (H, W, 3) uint8 | None) of a trimesh."""
    vis = tm.visual
    if getattr(vis, "kind", None) == "texture":
        mat = vis.material
        img = getattr(mat, "image", None)
        if img is None:
            img = getattr(mat, "baseColorTexture", None)
        if vis.uv is not None and img is not None:
            tex = np.asarray(img.convert("RGB"), dtype=np.uint8)
            return None, np.asarray(vis.uv, np.float64), tex
        main = getattr(mat, "main_color", None)
        if main is not None:
            return np.tile(np.asarray(main[:3], np.uint8), (len(tm.vertices), 1)), None, None
        return None, None, None
    if getattr(vis, "kind", None) in ("vertex", "face"):
        return np.asarray(vis.vertex_colors)[:, :3].astype(np.uint8), None, None
    return None, None, None


def resolve_scale(settings: dict, extent: float, path: Path, warn: Callable[[str], None]) -> np.ndarray:
    """Metres per mesh unit (3,) from ``scale``/``unit`` or, failing both, from the extent."""
    if "scale" in settings:
        s = np.asarray(settings["scale"], dtype=np.float64).reshape(-1)
        if s.size not in (1, 3) or np.any(s <= 0):
            raise InputError(path, "scale must be one positive number or three")
        return np.broadcast_to(s, (3,)).copy()
    if "unit" in settings:
        if settings["unit"] not in UNITS:
            raise InputError(path, f"unit must be one of {sorted(UNITS)}, got {settings['unit']!r}")
        return np.full(3, UNITS[settings["unit"]])
    if extent > 30:
        warn(f"{path.name}: largest extent {extent:.4g} units — taking the mesh as millimetres "
             "(set scale or unit in models.yaml to override)")
        return np.full(3, 0.001)
    if extent > 3:
        warn(f"{path.name}: largest extent {extent:.4g} units — taking the mesh as centimetres "
             "(set scale or unit in models.yaml to override)")
        return np.full(3, 0.01)
    return np.ones(3)


def _symmetries(settings: dict, path: Path) -> tuple[list, list]:
    disc, cont = [], []
    try:
        for m in settings.get("symmetries_discrete", []) or []:
            S = np.array(m, dtype=np.float64).reshape(4, 4)
            S[:3, 3] /= 1000.0
            disc.append(S)
        for c in settings.get("symmetries_continuous", []) or []:
            cont.append({"axis": np.array(c["axis"], dtype=np.float64).reshape(3),
                         "offset": np.array(c.get("offset", [0, 0, 0]), dtype=np.float64).reshape(3) / 1000.0})
    except (ValueError, TypeError, KeyError) as exc:
        raise InputError(path, f"bad symmetry entry ({exc}); expected BOP form (16 numbers / {{axis, offset}})") from None
    return disc, cont


def load_user_mesh(path: Path, settings: dict | None = None, warn: Callable[[str], None] = _warn_stderr) -> Mesh:
    """Load one mesh file as a :class:`Mesh` in metres (see module docstring). Bad file → InputError."""
    import trimesh

    settings = settings or {}
    path = Path(path)
    if not path.is_file() or path.stat().st_size == 0:
        raise InputError(path, "mesh file is empty or unreadable")
    if path.suffix.lower() == ".obj":
        check_obj_text(path)
    for w in missing_texture_refs(path):
        warn(w)
    quiet = logging.getLogger("trimesh")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # its own warnings about the missing files: we printed ours
    try:
        tm = trimesh.load(str(path), process=False)
        if isinstance(tm, trimesh.Scene):
            parts = list(tm.geometry.values())
            if parts and not any(isinstance(g, trimesh.Trimesh) and len(g.faces) for g in parts):
                raise InputError(path, "mesh has no faces (a point cloud cannot be rendered)")
            tm = trimesh.load(str(path), force="mesh", process=False)
    except InputError:
        raise
    except Exception as exc:
        raise InputError(path, f"not a valid {path.suffix.lstrip('.').upper()} mesh "
                               f"({type(exc).__name__}: {str(exc)[:100]})") from None
    finally:
        quiet.setLevel(level)
    if isinstance(tm, trimesh.PointCloud) and len(tm.vertices):
        raise InputError(path, "mesh has no faces (a point cloud cannot be rendered)")
    if not isinstance(tm, trimesh.Trimesh) or len(tm.vertices) == 0:
        raise InputError(path, "mesh is empty (no vertices)")
    if tm.faces is None or len(tm.faces) == 0:
        raise InputError(path, "mesh has no faces (a point cloud cannot be rendered)")
    colors, uv, tex = _visual_arrays(tm)
    v = np.asarray(tm.vertices, dtype=np.float64)
    extent = float((v.max(0) - v.min(0)).max())
    scale = resolve_scale(settings, extent, path, warn)
    disc, cont = _symmetries(settings, path)
    name = str(settings.get("name", path.stem))
    sym = bool(settings.get("symmetric", bool(disc or cont)))
    return Mesh(v * scale, np.asarray(tm.faces, dtype=np.int64), colors, uv, tex, name,
                {"symmetries_discrete": disc, "symmetries_continuous": cont, "symmetric": sym,
                 "source": str(path)})


def load_user_models(folder: str | Path, warn: Callable[[str], None] = _warn_stderr) -> list[Mesh]:
    """Every mesh file directly in ``folder`` (sorted), with ``models.yaml`` settings applied."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "models folder not found")
    settings = read_models_yaml(folder)
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES and p.is_file())
    if not files:
        raise InputError(folder, f"no mesh files ({', '.join(MESH_SUFFIXES)}) in the models folder")
    meshes = [load_user_mesh(p, settings.get(p.name), warn) for p in files]
    seen: dict[str, Path] = {}
    for p, m in zip(files, meshes):
        if m.name in seen:
            raise InputError(p, f"object name {m.name!r} is already used by {seen[m.name].name}")
        seen[m.name] = p
    return meshes
