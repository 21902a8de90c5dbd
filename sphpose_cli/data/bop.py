"""The BOP dataset reader/writer: sphpose's one dataset format (docs/architecture.md).

Layout (``../shared/specs/datasets.md`` §4)::

    ROOT/camera.json  models/models_info.json  models/obj_{id:06d}.ply  [models_eval/...]
    ROOT/<split>/<scene:06d>/{scene_gt,scene_camera,scene_gt_info}.json
    ROOT/<split>/<scene:06d>/{rgb,depth}/{im:06d}.png|jpg  mask[_visib]/{im:06d}_{gt:06d}.png
    [ROOT/dataset.json]  (sphpose manifest, :mod:`sphpose_cli.data.manifest`)

Units: files are in mm (models, ``cam_t_m2c``, diameters, symmetry offsets); every value this
module returns is in **metres**. Depth: ``depth_mm = raw * depth_scale``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from sphpose_cli.data.manifest import Manifest, load_manifest
from sphpose_cli.data.ply import PlyData, read_ply
from sphpose_cli.errors import InputError
from sphpose_cli.utils.atomic import write_text

# --------------------------------------------------------------------------- records


@dataclass
class GtInstance:
    """One ground-truth object instance in an image.

    obj_id: BOP object id; R_m2c: (3, 3) float64; t_m2c: (3,) float64 metres, camera frame.
    """

    obj_id: int
    R_m2c: np.ndarray
    t_m2c: np.ndarray


@dataclass
class CameraInfo:
    """Per-image camera: K (3, 3) float64 pixels; depth_scale: mm per raw depth unit."""

    K: np.ndarray
    depth_scale: float = 1.0
    extra: dict = field(default_factory=dict)


@dataclass
class ObjectInfo:
    """An object of the dataset, metres inside.

    diameter_m: float; bbox_min_m, bbox_size_m: (3,); symmetries_discrete: list of (4, 4)
    float64 with t in metres; symmetries_continuous: list of {"axis": (3,), "offset": (3,) m};
    symmetric: whether ADD(-S) uses ADD-S for it.
    """

    obj_id: int
    name: str
    diameter_m: float
    bbox_min_m: np.ndarray
    bbox_size_m: np.ndarray
    symmetries_discrete: list = field(default_factory=list)
    symmetries_continuous: list = field(default_factory=list)
    symmetric: bool = False


# --------------------------------------------------------------------------- JSON


def load_json(path: str | Path):
    """Read JSON; a missing or malformed file is an :class:`InputError` naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise InputError(path, f"invalid JSON: {exc.msg}", line=exc.lineno) from None


def dumps_bop_json(obj: dict) -> str:
    """BOP's JSON style (bop_toolkit ``inout.save_json``): one line per key, keys numeric-sorted."""
    def key(k):
        return (0, int(k)) if str(k).lstrip("-").isdigit() else (1, str(k))

    items = sorted(obj.items(), key=lambda kv: key(kv[0]))
    lines = [f'  "{k}": {json.dumps(_plain(v), separators=(", ", ": "))}' for k, v in items]
    return "{\n" + ",\n".join(lines) + "\n}\n"


def save_bop_json(path: str | Path, obj: dict) -> None:
    """Atomically write ``obj`` in BOP's JSON style."""
    write_text(path, dumps_bop_json(obj))


def _plain(v):
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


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


# --------------------------------------------------------------------------- the dataset


def _scene_dirname(scene_id: int) -> str:
    return f"{scene_id:06d}"


class BopDataset:
    """Read access to a BOP dataset folder (plus ``dataset.json`` when present).

    Args:
        root: the dataset folder. Raises :class:`InputError` when it is not a BOP folder.
        models_dir: name of the models folder (default ``models``).
    """

    def __init__(self, root: str | Path, models_dir: str = "models"):
        self.root = Path(root)
        if not self.root.is_dir():
            raise InputError(self.root, "dataset folder not found")
        self.models_dir = self.root / models_dir
        info_path = self.models_dir / "models_info.json"
        if not info_path.is_file():
            raise InputError(self.root, f"not a BOP dataset: {models_dir}/models_info.json is missing")
        raw = load_json(info_path)
        if not isinstance(raw, dict) or not raw:
            raise InputError(info_path, "expected a non-empty object keyed by obj_id")
        self.manifest: Manifest | None = load_manifest(self.root)
        self.objects: dict[int, ObjectInfo] = self._parse_models_info(info_path, raw)
        self._cache: dict = {}

    # ---- objects
    def _parse_models_info(self, path: Path, raw: dict) -> dict[int, ObjectInfo]:
        names = {o.obj_id: o.name for o in self.manifest.objects} if self.manifest else {}
        out = {}
        for k, v in raw.items():
            try:
                obj_id = int(k)
                diam = float(v["diameter"]) / 1000.0
                lo = np.array([v.get(f"min_{a}", 0.0) for a in "xyz"], dtype=np.float64) / 1000.0
                size = np.array([v.get(f"size_{a}", 0.0) for a in "xyz"], dtype=np.float64) / 1000.0
                disc = []
                for m in v.get("symmetries_discrete", []):
                    S = np.array(m, dtype=np.float64).reshape(4, 4)
                    S[:3, 3] /= 1000.0
                    disc.append(S)
                cont = [{"axis": np.array(s["axis"], dtype=np.float64),
                         "offset": np.array(s.get("offset", [0, 0, 0]), dtype=np.float64) / 1000.0}
                        for s in v.get("symmetries_continuous", [])]
            except (KeyError, TypeError, ValueError) as exc:
                raise InputError(path, f"bad entry for object {k!r} ({exc})") from None
            out[obj_id] = ObjectInfo(obj_id, names.get(obj_id, f"obj_{obj_id:06d}"), diam, lo, size,
                                     disc, cont, symmetric=bool(disc or cont))
        if self.manifest is not None:
            sym = set(self.manifest.symmetric_ids())
            for o in out.values():
                o.symmetric = o.obj_id in sym
            order = [o.obj_id for o in self.manifest.objects if o.obj_id in out]
            order += [i for i in sorted(out) if i not in order]
            out = {i: out[i] for i in order}
        else:
            out = {i: out[i] for i in sorted(out)}
        return out

    @property
    def obj_ids(self) -> list[int]:
        """Object ids in dataset order (manifest order, else ascending)."""
        return list(self.objects)

    @property
    def symmetric_obj_ids(self) -> list[int]:
        """The ADD(-S) symmetric set."""
        return [i for i, o in self.objects.items() if o.symmetric]

    def name(self, obj_id: int) -> str:
        return self.objects[obj_id].name

    def model_path(self, obj_id: int, eval_points: bool = False) -> Path:
        """``models_eval/obj_*.ply`` when ``eval_points`` and present, else ``models/obj_*.ply``."""
        fname = f"obj_{obj_id:06d}.ply"
        if eval_points:
            p = self.root / "models_eval" / fname
            if p.is_file():
                return p
        p = self.models_dir / fname
        if not p.is_file():
            raise InputError(p, f"model of object {obj_id} not found")
        return p

    def model_points(self, obj_id: int) -> np.ndarray:
        """Evaluation point set: (N, 3) float64 metres, model frame (vertices of models_eval/ or models/)."""
        key = ("pts", obj_id)
        if key not in self._cache:
            self._cache[key] = read_ply(self.model_path(obj_id, eval_points=True)).vertices / 1000.0
        return self._cache[key]

    def model(self, obj_id: int) -> PlyData:
        """The mesh of ``models/``, converted to metres (vertices); faces/colours/uv unchanged."""
        key = ("mesh", obj_id)
        if key not in self._cache:
            ply = read_ply(self.model_path(obj_id))
            ply.vertices = ply.vertices / 1000.0
            self._cache[key] = ply
        return self._cache[key]

    # ---- splits and scenes
    def splits(self) -> list[str]:
        """BOP split folders present (those holding scene folders)."""
        return sorted(p.name for p in self.root.iterdir()
                      if p.is_dir() and any((q / "scene_gt.json").is_file() for q in p.iterdir() if q.is_dir()))

    def split_role(self, role: str) -> list[str]:
        """Folders for a role ("train", "val", "test"): from the manifest, else by name."""
        if self.manifest and role in self.manifest.splits:
            return list(self.manifest.splits[role])
        present = self.splits()
        if role == "train":
            return [s for s in present if s.startswith("train")]
        return [s for s in present if s == role or s.startswith(role + "_")]

    def split_dir(self, split: str) -> Path:
        d = self.root / split
        if not d.is_dir():
            raise InputError(d, f"split {split!r} not found (have: {', '.join(self.splits()) or 'none'})")
        return d

    def scene_ids(self, split: str) -> list[int]:
        """Scene ids of a split (numbered folders with ``scene_gt.json``).

        A numbered folder without ``scene_gt.json`` beside ones with it is an :class:`InputError`
        (its frames would silently drop out of training and of the evaluation's denominator);
        a split where no scene has ground truth (hidden test GT) gives [].
        """
        d = self.split_dir(split)
        scenes = sorted((p for p in d.iterdir() if p.is_dir() and p.name.isdigit()), key=lambda p: int(p.name))
        have = [p for p in scenes if (p / "scene_gt.json").is_file()]
        if have and len(have) != len(scenes):
            miss = next(p for p in scenes if not (p / "scene_gt.json").is_file())
            raise InputError(miss / "scene_gt.json", f"not found: scene {miss.name} of split {split!r} has no "
                                                     "ground truth (other scenes have it)")
        return [int(p.name) for p in have]

    def scene_dir(self, split: str, scene_id: int) -> Path:
        return self.split_dir(split) / _scene_dirname(scene_id)

    def scene_gt(self, split: str, scene_id: int) -> dict[int, list[GtInstance]]:
        """``scene_gt.json`` as {im_id: [GtInstance (metres)]}, in file order (gt_id = index)."""
        key = ("gt", split, scene_id)
        if key not in self._cache:
            path = self.scene_dir(split, scene_id) / "scene_gt.json"
            raw = load_json(path)
            out = {}
            try:
                for im, lst in raw.items():
                    out[int(im)] = [GtInstance(int(g["obj_id"]),
                                               np.array(g["cam_R_m2c"], dtype=np.float64).reshape(3, 3),
                                               np.array(g["cam_t_m2c"], dtype=np.float64).reshape(3) / 1000.0)
                                    for g in lst]
            except (KeyError, TypeError, ValueError, AttributeError) as exc:
                raise InputError(path, f"malformed ground truth ({exc})") from None
            self._cache[key] = dict(sorted(out.items()))
        return self._cache[key]

    def scene_camera(self, split: str, scene_id: int) -> dict[int, CameraInfo]:
        """``scene_camera.json`` as {im_id: CameraInfo}."""
        key = ("cam", split, scene_id)
        if key not in self._cache:
            path = self.scene_dir(split, scene_id) / "scene_camera.json"
            raw = load_json(path)
            out = {}
            try:
                for im, c in raw.items():
                    extra = {k: v for k, v in c.items() if k not in ("cam_K", "depth_scale")}
                    out[int(im)] = CameraInfo(np.array(c["cam_K"], dtype=np.float64).reshape(3, 3),
                                              float(c.get("depth_scale", 1.0)), extra)
            except (KeyError, TypeError, ValueError) as exc:
                raise InputError(path, f"malformed camera entry ({exc})") from None
            self._cache[key] = out
        return self._cache[key]

    def camera(self, split: str, scene_id: int, im_id: int) -> CameraInfo:
        """The camera of one image; an image missing from ``scene_camera.json`` is an InputError."""
        cams = self.scene_camera(split, scene_id)
        if im_id not in cams:
            raise InputError(self.scene_dir(split, scene_id) / "scene_camera.json",
                             f"no camera entry for image {im_id} (it is in scene_gt.json)")
        return cams[im_id]

    def scene_gt_info(self, split: str, scene_id: int) -> dict[int, list[dict]]:
        """``scene_gt_info.json`` as {im_id: [dict]} (empty dict when the file is absent)."""
        path = self.scene_dir(split, scene_id) / "scene_gt_info.json"
        if not path.is_file():
            return {}
        return {int(k): v for k, v in load_json(path).items()}

    def image_ids(self, split: str, scene_id: int) -> list[int]:
        return list(self.scene_gt(split, scene_id))

    def frames(self, split: str) -> list[tuple[int, int]]:
        """Every (scene_id, im_id) of a split, sorted."""
        return [(s, i) for s in self.scene_ids(split) for i in self.image_ids(split, s)]

    # ---- image files
    def rgb_path(self, split: str, scene_id: int, im_id: int) -> Path:
        d = self.scene_dir(split, scene_id)
        for sub, ext in (("rgb", ".png"), ("rgb", ".jpg"), ("gray", ".tif")):
            p = d / sub / f"{im_id:06d}{ext}"
            if p.exists():
                return p
        return d / "rgb" / f"{im_id:06d}.png"

    def depth_path(self, split: str, scene_id: int, im_id: int) -> Path:
        return self.scene_dir(split, scene_id) / "depth" / f"{im_id:06d}.png"

    def mask_path(self, split: str, scene_id: int, im_id: int, gt_id: int, visib: bool = True) -> Path:
        sub = "mask_visib" if visib else "mask"
        return self.scene_dir(split, scene_id) / sub / f"{im_id:06d}_{gt_id:06d}.png"

    def read_depth_m(self, split: str, scene_id: int, im_id: int) -> np.ndarray:
        """Depth in metres (H, W) float32, 0 where invalid."""
        from sphpose_cli.data.images import depth_to_metres, read_u16

        cam = self.camera(split, scene_id, im_id)
        return depth_to_metres(read_u16(self.depth_path(split, scene_id, im_id)), cam.depth_scale)

    def camera_json(self) -> dict:
        """``camera.json`` (fx, fy, cx, cy, width, height, depth_scale) or {} if absent."""
        p = self.root / "camera.json"
        return load_json(p) if p.is_file() else {}

    def mean_object_depth_m(self, split: str | None = None) -> float:
        """Mean z of GT translations over a split (the plane depth for RGB-only graphs)."""
        if self.manifest and "mean_object_depth_m" in self.manifest.stats:
            return float(self.manifest.stats["mean_object_depth_m"])
        splits = [split] if split else self.split_role("train")
        zs = [g.t_m2c[2] for s in splits for sc in self.scene_ids(s)
              for gts in self.scene_gt(s, sc).values() for g in gts]
        if not zs:
            raise InputError(self.root, "no ground truth to compute the mean object depth from")
        return float(np.mean(zs))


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
