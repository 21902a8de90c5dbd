"""``sphpose prepare bop``: check an existing BOP dataset and write its ``dataset.json``.

The symmetric (ADD(-S)) set defaults to the protocol's, not BOP's wider ``symmetric_obj_ids``:
the five YCB objects for ``ycbv``, eggbox and glue for ``lm``/``lmo``; other datasets take the
objects with symmetries in ``models_info.json``. ``--out`` other than ``--src`` gets symlinks to
the source's entries plus the manifest (nothing copied).
"""

from __future__ import annotations

import os
from pathlib import Path

from sphpose_cli.data.bop import BopDataset, load_json
from sphpose_cli.data.convert.common import Report, check_K, check_pose, image_size, read_any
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


def check_scene(ds: BopDataset, split: str, scene: int, size: tuple[int, int] | None) -> int:
    """Validate one scene (GT, cameras, files, first depth/mask); returns its image count."""
    d = ds.scene_dir(split, scene)
    gt, cams = ds.scene_gt(split, scene), ds.scene_camera(split, scene)
    first = True
    for im, gts in gt.items():
        if im not in cams:
            raise InputError(d / "scene_camera.json", f"no camera for image {im}")
        rgb = ds.rgb_path(split, scene, im)
        if not rgb.exists():
            raise InputError(rgb, "image listed in scene_gt.json not found")
        for k, g in enumerate(gts):
            if g.obj_id not in ds.objects:
                raise InputError(d / "scene_gt.json", f"image {im}: obj_id {g.obj_id} not in models_info.json")
            check_pose(g.R_m2c, g.t_m2c, d / "scene_gt.json", what=f"image {im} gt {k}")
        if first:
            w, h = size or image_size(rgb)[:2]
            check_K(cams[im].K, w, h, d / "scene_camera.json")
            dp = ds.depth_path(split, scene, im)
            if dp.exists():
                dimg = read_any(dp)
                if dimg.shape[:2] != (h, w):
                    raise InputError(dp, f"depth is {dimg.shape[1]}x{dimg.shape[0]}, expected {w}x{h}")
                if not dimg.any():
                    raise InputError(dp, "depth is zero everywhere")
            mp = ds.mask_path(split, scene, im, 0)
            if gts and mp.exists() and image_size(mp)[:2] != (w, h):
                raise InputError(mp, f"mask is {image_size(mp)[0]}x{image_size(mp)[1]}, expected {w}x{h}")
            first = False
    return len(gt)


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
    counts = {}
    for split in ds.splits():
        counts[split] = sum(check_scene(ds, split, s, size) for s in ds.scene_ids(split))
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
    report.counts = {"images": counts, "frames_written": 0}
    report.save(out)
    return report
