"""``sphpose prepare bop``: check an existing BOP dataset and write its ``dataset.json``.

The symmetric (ADD(-S)) set defaults to the protocol's, not BOP's wider ``symmetric_obj_ids``:
the five YCB objects for ``ycbv``, eggbox and glue for ``lm``/``lmo``; other datasets take the
objects with symmetries in ``models_info.json``. ``--out`` other than ``--src`` gets symlinks to
the source's entries plus the manifest (nothing copied).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sphpose_cli.data.bop import BopDataset, load_json
from sphpose_cli.data.convert.common import Report, check_K, check_pose, image_size, read_any
from sphpose_cli.data.images import check_complete, png_ihdr
from sphpose_cli.data.ply import read_ply
from sphpose_cli.data.convert.linemod_source import OBJECTS as LM_OBJECTS
from sphpose_cli.data.convert.ycb_source import SYMMETRIC_NAMES, read_image_set
from sphpose_cli.data.manifest import MANIFEST_NAME, Manifest, ManifestObject
from sphpose_cli.errors import InputError

YCB_CLASSES = ["002_master_chef_can", "003_cracker_box", "004_sugar_box", "005_tomato_soup_can",
               "006_mustard_bottle", "007_tuna_fish_can", "008_pudding_box", "009_gelatin_box",
               "010_potted_meat_can", "011_banana", "019_pitcher_base", "021_bleach_cleanser", "024_bowl",
               "025_mug", "035_power_drill", "036_wood_block", "037_scissors", "040_large_marker",
               "051_large_clamp", "052_extra_large_clamp", "061_foam_brick"]
LM_NAMES = {**LM_OBJECTS, 3: "bowl", 7: "cup"}
PROTOCOL_SYMMETRIC = {"ycbv": [YCB_CLASSES.index(n) + 1 for n in SYMMETRIC_NAMES], "lm": [10, 11], "lmo": [10, 11]}
MODEL_FRAMES = {
    "ycbv": "BOP 'ycbv' frame: the original YCB-Video models in mm shifted by a per-object v (bbox centred): "
            "p_bop = 1000*p_orig + v, t_bop = 1000*t_orig - R*v (mm).",
    "lm": "LINEMOD's original model frame (mm), the same as DenseFusion's Linemod_preprocessed.",
    "lmo": "LINEMOD's original model frame (mm), the same as DenseFusion's Linemod_preprocessed.",
}


def guess_dataset(src: Path) -> str:
    """``ycbv``, ``lm``, ``lmo`` from the folder name, else ``other``."""
    name = src.resolve().name.lower()
    return name if name in PROTOCOL_SYMMETRIC else "other"


class Problems:
    """The checker's findings: every :class:`InputError` met (``errors``) and ``warnings``."""

    def __init__(self):
        self.errors: list[InputError] = []
        self.warnings: list[str] = []

    def run(self, fn, *args, **kw):
        """``fn(*args, **kw)``, recording an :class:`InputError` instead of raising it (None)."""
        try:
            return fn(*args, **kw)
        except InputError as exc:
            self.errors.append(exc)
            return None

    def add(self, path: Path, what: str) -> None:
        self.errors.append(InputError(path, what))

    def raise_first(self) -> None:
        """Raise the first error, saying how many there are in all."""
        if self.errors:
            first, n = self.errors[0], len(self.errors)
            more = f" (and {n - 1} more problem{'s' if n > 2 else ''}; fix this one first)" if n > 1 else ""
            raise InputError(first.path, first.what + more, first.line)


def png_header(path: Path, what: str) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) of a complete PNG, from its first and last bytes."""
    check_complete(path, what)
    with open(path, "rb") as fh:
        ihdr = png_ihdr(fh.read(26))
    if ihdr is None:
        raise InputError(path, f"{what} is not a PNG image")
    return ihdr


def check_depth_header(path: Path, w: int, h: int) -> None:
    """A BOP depth image: a complete single-channel 16-bit PNG of the colour image's size."""
    dw, dh, bits, ctype = png_header(path, "depth image")
    if bits != 16 or ctype != 0:
        kind = {0: "grey", 2: "RGB", 3: "palette", 4: "grey+alpha", 6: "RGBA"}.get(ctype, f"colour type {ctype}")
        raise InputError(path, f"depth must be a single-channel 16-bit PNG, got {bits}-bit {kind}")
    if (dw, dh) != (w, h):
        raise InputError(path, f"depth is {dw}x{dh}, expected {w}x{h}")


def check_rgb(path: Path, w: int | None, h: int | None, K, cam_file: Path) -> tuple[int, int]:
    """A complete colour image whose size is the camera's; returns its (width, height)."""
    check_complete(path, "image")
    iw, ih, _ = image_size(path)
    if w is not None and (iw, ih) != (w, h):
        raise InputError(path, f"image is {iw}x{ih}, but the camera (camera.json, K) is for {w}x{h} images")
    check_K(K, iw, ih, cam_file)
    return iw, ih


def check_scene(ds: BopDataset, split: str, scene: int, size: tuple[int, int] | None,
                problems: Problems | None = None, need_depth: bool = False, need_masks: bool = False) -> int:
    """Validate one scene: GT, cameras, every image's files (headers), the first frame decoded.

    Problems go to ``problems`` (raised at once when None). ``need_depth``/``need_masks``: other
    scenes of the split have ``depth/``/``mask_visib/``, so every image here needs its files
    too (a scene without the folder is an error). Returns the scene's image count.
    """
    own = problems is None
    problems = problems or Problems()
    d = ds.scene_dir(split, scene)
    gt = problems.run(ds.scene_gt, split, scene)
    cams = problems.run(ds.scene_camera, split, scene)
    if gt is None or cams is None:
        if own:
            problems.raise_first()
        return 0
    cam_file = d / "scene_camera.json"
    first = True
    has = {"depth": (d / "depth").is_dir(), "mask_visib": (d / "mask_visib").is_dir()}
    for im, gts in gt.items():
        if im not in cams:
            problems.add(cam_file, f"no camera entry for image {im} (it is in scene_gt.json)")
            continue
        rgb = ds.rgb_path(split, scene, im)
        if not rgb.exists():
            problems.add(rgb, "image listed in scene_gt.json not found")
            continue
        wh = problems.run(check_rgb, rgb, *(size or (None, None)), cams[im].K, cam_file)
        for k, g in enumerate(gts):
            if g.obj_id not in ds.objects:
                problems.add(d / "scene_gt.json", f"image {im}: obj_id {g.obj_id} not in models_info.json")
            problems.run(check_pose, g.R_m2c, g.t_m2c, d / "scene_gt.json", what=f"image {im} gt {k}")
        if wh is None:
            continue
        w, h = wh
        dp = ds.depth_path(split, scene, im)
        if dp.exists():
            if problems.run(check_depth_header, dp, w, h) is None and first and not problems.errors:
                dimg = problems.run(read_any, dp)
                if dimg is not None and not dimg.any():
                    problems.add(dp, "depth is zero everywhere")
        elif has["depth"] or need_depth:
            problems.add(dp, "depth image not found" + ("" if has["depth"] else
                                                       " (the scene has no depth/ folder; other scenes have one)"))
        for k in range(len(gts)):
            mp = ds.mask_path(split, scene, im, k)
            if mp.exists():
                if first:
                    mw, mh, _ = image_size(mp)
                    if (mw, mh) != (w, h):
                        problems.add(mp, f"mask is {mw}x{mh}, expected {w}x{h}")
            elif has["mask_visib"] or need_masks:
                problems.add(mp, "visible mask not found" + ("" if has["mask_visib"] else
                                                              " (the scene has no mask_visib/ folder; other scenes have one)"))
        first = False
    if own:
        problems.raise_first()
    return len(gt)


def check_models(ds: BopDataset, problems: Problems) -> None:
    """Every model (``models/`` and, when present, ``models_eval/``) reads as a finite PLY."""
    for folder in (ds.models_dir, ds.root / "models_eval"):
        if folder != ds.models_dir and not folder.is_dir():
            continue
        for obj_id in ds.obj_ids:
            p = folder / f"obj_{obj_id:06d}.ply"
            if not p.is_file():
                problems.add(p, f"model of object {obj_id} not found (it is in models_info.json)")
                continue
            ply = problems.run(read_ply, p)
            if ply is not None and (len(ply.vertices) == 0 or not np.all(np.isfinite(ply.vertices))):
                problems.add(p, "model has no vertices or non-finite coordinates")


def split_folders(root: Path) -> dict[str, list[Path]]:
    """{split: scene folders} for every folder of ``root`` holding numbered scene folders."""
    out = {}
    for p in sorted(root.iterdir()):
        if not p.is_dir() or p.name.startswith((".", "models")):
            continue
        scenes = sorted(q for q in p.iterdir() if q.is_dir() and q.name.isdigit())
        if scenes:
            out[p.name] = scenes
    return out


def _link_tree(src: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for e in sorted(src.iterdir()):
        if e.name == MANIFEST_NAME or e.name.startswith("."):
            continue
        dst = out / e.name
        if dst.is_symlink():
            dst.unlink()
        elif dst.exists():
            raise InputError(dst, "exists and is not a link; choose an empty --out or --out = --src")
        os.symlink(e.resolve(), dst)


def prepare_bop(src: str | Path, out: str | Path, dataset: str | None = None, symmetric: list[int] | None = None,
                keyframes: str | Path | None = None) -> Report:
    """Check BOP dataset ``src``; write ``out/dataset.json`` (``out`` may be ``src``)."""
    src, out = Path(src), Path(out)
    ds = BopDataset(src)
    name = (dataset or guess_dataset(src)).lower()
    cam = ds.camera_json()
    if not cam:
        cands = sorted(src.glob("camera*.json"))
        cam = load_json(cands[0]) if cands else {}
    size = (int(cam["width"]), int(cam["height"])) if "width" in cam and "height" in cam else None
    counts, problems = {}, Problems()
    check_models(ds, problems)
    for split, scene_dirs in split_folders(src).items():
        n = 0
        depth = any((sd / "depth").is_dir() for sd in scene_dirs)
        masks = any((sd / "mask_visib").is_dir() for sd in scene_dirs)
        for sd in scene_dirs:
            missing = [f for f in ("scene_gt.json", "scene_camera.json") if not (sd / f).is_file()]
            if missing:
                problems.add(sd / missing[0], "not found (every scene folder needs scene_gt.json and scene_camera.json)")
                continue
            n += check_scene(ds, split, int(sd.name), size, problems, need_depth=depth, need_masks=masks)
        counts[split] = n
        if not depth:
            problems.warnings.append(f"{split}/: no depth/ folders (train and infer on it need model.use_depth=false)")
        if not masks:
            problems.warnings.append(f"{split}/: no mask_visib/ folders (fine for scoring; training on it fails)")
    problems.raise_first()
    if not counts:
        raise InputError(src, "no split folder with scene_gt.json found")
    if symmetric is not None:
        sym = sorted(symmetric)
    elif name in PROTOCOL_SYMMETRIC:
        sym = PROTOCOL_SYMMETRIC[name]
    else:
        sym = sorted(i for i, o in ds.objects.items() if o.symmetries_discrete or o.symmetries_continuous)
    unknown = [i for i in sym if i not in ds.objects]
    if unknown:
        raise InputError(src / "models" / "models_info.json", f"symmetric obj_id {unknown[0]} is not a model")
    names = {"ycbv": dict(enumerate(YCB_CLASSES, 1)), "lm": LM_NAMES, "lmo": LM_NAMES}.get(name, {})
    lists, report = {}, Report()
    if keyframes is not None:
        pairs = read_image_set(Path(keyframes))
        lists["keyframe"] = [[v, f] for v, f in pairs]
        have = set(ds.frames("test")) if "test" in counts else set()
        miss = [p for p in pairs if tuple(p) not in have]
        if miss:
            report.warnings.append(f"{len(miss)} keyframes not in test/ (e.g. {miss[0][0]:04d}/{miss[0][1]:06d})")
    targets = src / "test_targets_bop19.json"
    if targets.is_file():
        seen = dict.fromkeys((int(t["scene_id"]), int(t["im_id"])) for t in load_json(targets))
        lists["bop19_targets"] = [list(p) for p in seen]
    splits = ds.splits()
    roles = {"train": [s for s in splits if s.startswith("train")], "val": [s for s in splits if s.startswith("val")],
             "test": [s for s in splits if s == "test" or s.startswith("test_")]}
    if out.resolve() != src.resolve():
        _link_tree(src, out)
    Manifest(objects=[ManifestObject(i, names.get(i, f"obj_{i:06d}"), i in sym) for i in ds.obj_ids], name=name,
             symmetric_obj_ids=sym, splits=roles, frame_lists=lists,
             model_frame=MODEL_FRAMES.get(name, "the dataset's own model frame (BOP: mm)"),
             provenance={"generator": "sphpose prepare bop", "source": str(src.resolve()),
                         "symmetric": "given" if symmetric is not None else
                         ("protocol" if name in PROTOCOL_SYMMETRIC else "models_info symmetries")}).save(out)
    report.warnings += problems.warnings
    report.counts = {"images": counts, "frames_written": 0}
    report.save(out)
    return report
