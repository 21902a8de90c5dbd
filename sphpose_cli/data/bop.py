"""The BOP dataset reader: sphpose's one dataset format (docs/architecture.md).

The records and JSON style live in :mod:`sphpose_cli.data.bop_files`, the writers in
:mod:`sphpose_cli.data.bop_write`; their public names are importable from here too.

Layout (``../shared/specs/datasets.md`` §4)::

    ROOT/camera.json  models/models_info.json  models/obj_{id:06d}.ply  [models_eval/...]
    ROOT/<split>/<scene:06d>/{scene_gt,scene_camera,scene_gt_info}.json
    ROOT/<split>/<scene:06d>/{rgb,depth}/{im:06d}.png|jpg  mask[_visib]/{im:06d}_{gt:06d}.png
    [ROOT/dataset.json]  (sphpose manifest, :mod:`sphpose_cli.data.manifest`)

Units: files are in mm (models, ``cam_t_m2c``, diameters, symmetry offsets); every value this
module returns is in **metres**. Depth: ``depth_mm = raw * depth_scale``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sphpose_cli.data.bop_files import (CameraInfo, GtInstance, ObjectInfo, dumps_bop_json, load_json,
                                        save_bop_json)
from sphpose_cli.data.bop_write import (encode_camera, encode_gt, gt_info_from_masks, object_info_from_points,
                                        object_info_to_json, write_camera_json, write_models_info, write_scene)
from sphpose_cli.data.manifest import Manifest, load_manifest
from sphpose_cli.data.ply import PlyData, read_ply
from sphpose_cli.errors import InputError

__all__ = ["BopDataset", "CameraInfo", "GtInstance", "ObjectInfo", "dumps_bop_json", "encode_camera", "encode_gt",
           "gt_info_from_masks", "load_json", "object_info_from_points", "object_info_to_json", "save_bop_json",
           "write_camera_json", "write_models_info", "write_scene"]

# --------------------------------------------------------------------------- the dataset


def _scene_dirname(scene_id: int) -> str:
    return f"{scene_id:06d}"


def _info_list(entry) -> list:
    """One image's ``scene_gt_info.json`` entry: a list (one dict per GT instance)."""
    if not isinstance(entry, list):
        raise TypeError(f"expected a list per image, got {type(entry).__name__}")
    return entry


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
        def parse(lst) -> list[GtInstance]:
            return [GtInstance(int(g["obj_id"]), np.array(g["cam_R_m2c"], dtype=np.float64).reshape(3, 3),
                               np.array(g["cam_t_m2c"], dtype=np.float64).reshape(3) / 1000.0) for g in lst]

        return self._scene_json("gt", split, scene_id, "scene_gt.json", parse, "malformed ground truth", sort=True)

    def scene_camera(self, split: str, scene_id: int) -> dict[int, CameraInfo]:
        """``scene_camera.json`` as {im_id: CameraInfo}."""
        def parse(c) -> CameraInfo:
            extra = {k: v for k, v in c.items() if k not in ("cam_K", "depth_scale")}
            return CameraInfo(np.array(c["cam_K"], dtype=np.float64).reshape(3, 3),
                              float(c.get("depth_scale", 1.0)), extra)

        return self._scene_json("cam", split, scene_id, "scene_camera.json", parse, "malformed camera entry")

    def _scene_json(self, kind: str, split: str, scene_id: int, filename: str, parse, what: str,
                    sort: bool = False, missing_ok: bool = False) -> dict:
        """A scene file's ``{im_id: parse(entry)}``, cached; a malformed one is an InputError naming it;
        with ``missing_ok`` an absent file reads (and is cached) as ``{}``."""
        key = (kind, split, scene_id)
        if key not in self._cache:
            path = self.scene_dir(split, scene_id) / filename
            if missing_ok and not path.is_file():
                self._cache[key] = {}
                return self._cache[key]
            raw = load_json(path)
            try:
                out = {int(im): parse(v) for im, v in raw.items()}
            except (KeyError, TypeError, ValueError, AttributeError) as exc:
                raise InputError(path, f"{what} ({exc})") from None
            self._cache[key] = dict(sorted(out.items())) if sort else out
        return self._cache[key]

    def camera(self, split: str, scene_id: int, im_id: int) -> CameraInfo:
        """The camera of one image; an image missing from ``scene_camera.json`` is an InputError."""
        cams = self.scene_camera(split, scene_id)
        if im_id not in cams:
            raise InputError(self.scene_dir(split, scene_id) / "scene_camera.json",
                             f"no camera entry for image {im_id} (it is in scene_gt.json)")
        return cams[im_id]

    def scene_gt_info(self, split: str, scene_id: int) -> dict[int, list[dict]]:
        """``scene_gt_info.json`` as {im_id: [dict]} (empty dict when the file is absent), cached: the
        loader reads it for every frame (a whole scene's file parsed each time was ~3 ms a frame)."""
        return self._scene_json("info", split, scene_id, "scene_gt_info.json", _info_list, "malformed gt info entry",
                                missing_ok=True)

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
