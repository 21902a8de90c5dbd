"""PVNet's "fuse" composition (``zju3dv/pvnet-rendering:fuse/fuse.py``) with VOC/SUN backgrounds.

For composed image i (its own seeded RNG, so the result does not depend on ``workers``):

1. a random ``JPEGImages`` background, resized to the source size (640×480);
2. the objects in random order; each takes a random real *training* frame of its class, is
   cropped to its mask's bounding box and pasted (mask pixels only) at a random position, so
   later objects overwrite earlier ones; depth is pasted the same way (0 = undefined elsewhere);
3. ``begins = paste_pos - crop_origin`` (row, col); the object's camera is its frame's K with
   ``cx += begins[1]``, ``cy += begins[0]`` (exact: a pure image shift); R, t are unchanged;
4. objects with fewer than 400 visible pixels are dropped.

BOP layout (per-object K needs one image entry per object, as clean-pvnet's per-class records):
``fuse/{i:06d}_{rgb.jpg,depth.png,label.png,info.json}`` hold the composed image, depth (mm),
label map (value = obj_id) and the record; split ``train_fuse`` has scene = obj_id, im_id = i,
rgb/depth relative links into ``fuse/``, ``mask`` (pasted crop) and ``mask_visib`` (label == obj).
"""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Callable

import numpy as np

from sphpose_cli.data.bop import CameraInfo, GtInstance, gt_info_from_masks
from sphpose_cli.data.convert.common import Frame, read_any, write_png
from sphpose_cli.data.images import read_rgb, write_rgb
from sphpose_cli.errors import InputError
from sphpose_cli.utils.atomic import write_json

MIN_VISIBLE_PX = 400
SPLIT = "train_fuse"


def find_backgrounds(root: Path) -> list[Path]:
    """Sorted JPEGs of ``root/JPEGImages`` (VOC2012, SUN2012pascalformat) or of ``root`` itself."""
    if not root.is_dir():
        raise InputError(root, "backgrounds folder not found")
    base = root / "JPEGImages" if (root / "JPEGImages").is_dir() else root
    out = sorted(p for p in base.rglob("*") if p.suffix.lower() in (".jpg", ".jpeg") and p.is_file())
    if not out:
        raise InputError(base, "no JPEG backgrounds found (expected VOCdevkit/VOC2012 or SUN2012pascalformat)")
    return out


def _crop(fr: Frame) -> tuple | None:
    """(rgb crop (h, w, 3), mask crop (h, w) bool, depth crop (h, w) float64 mm, y0, x0) or None."""
    m = read_any(fr.mask_files[0])
    m = (m[:, :, 0] if m.ndim == 3 else m) > 0
    ys, xs = np.nonzero(m)
    if len(ys) == 0:
        return None
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    rgb = read_rgb(fr.rgb)[y0:y1, x0:x1]
    depth = read_any(fr.depth)[y0:y1, x0:x1].astype(np.float64) * fr.depth_scale
    return rgb, m[y0:y1, x0:x1], depth, int(y0), int(x0)


@lru_cache(maxsize=4096)
def _cached(reader: Callable, key: str) -> tuple:
    fr = reader(key)
    if fr is None:
        raise InputError(key, "training frame listed but missing")
    return fr, _crop(fr)


def compose(i: int, seed: int, backgrounds: list[Path], sources: dict[int, list[str]], reader: Callable,
            size: tuple[int, int] = (640, 480)) -> dict:
    """Compose fuse image ``i``. Returns rgb (H, W, 3) uint8, depth (H, W) uint16 mm, label (H, W)
    uint8 obj ids, and the kept instances [{obj_id, R (3,3), t (3,) m, K (3,3), begins, full, src}]."""
    import cv2

    W, H = size
    rng = np.random.default_rng([seed, i])
    bg = backgrounds[int(rng.integers(len(backgrounds)))]
    rgb = cv2.resize(read_rgb(bg), (W, H), interpolation=cv2.INTER_LINEAR)
    depth = np.zeros((H, W), np.float64)
    label = np.zeros((H, W), np.uint8)
    placed = []
    for obj in rng.permutation(sorted(sources)):
        obj = int(obj)
        key = sources[obj][int(rng.integers(len(sources[obj])))]
        fr, crop = _cached(reader, key)
        if crop is None:
            continue
        c_rgb, c_m, c_d, y0, x0 = crop
        h, w = c_m.shape
        if h > H or w > W:
            continue
        bh, bw = int(rng.integers(0, H - h + 1)), int(rng.integers(0, W - w + 1))
        win = (slice(bh, bh + h), slice(bw, bw + w))
        rgb[win][c_m] = c_rgb[c_m]
        depth[win][c_m] = c_d[c_m]
        label[win][c_m] = obj
        full = np.zeros((H, W), bool)
        full[win] = c_m
        begins = (bh - y0, bw - x0)
        K = fr.K.copy()
        K[0, 2] += begins[1]
        K[1, 2] += begins[0]
        placed.append({"obj_id": obj, "R": fr.gts[0].R_m2c, "t": fr.gts[0].t_m2c, "K": K, "begins": begins,
                       "full": full, "src": key})
    kept = [p for p in placed if int((label == p["obj_id"]).sum()) >= MIN_VISIBLE_PX]
    return {"rgb": rgb, "depth": np.clip(np.round(depth), 0, 65535).astype(np.uint16), "label": label,
            "instances": kept, "background": bg.name}


def _rel_link(target: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    if dst.is_symlink() or dst.exists():
        dst.unlink()
    os.symlink(os.path.relpath(target, dst.parent), dst)


def write_image(out: Path, i: int, comp: dict) -> dict:
    """Write composed image ``i`` and its per-object BOP files; the info record last (resume)."""
    fdir, sdir = out / "fuse", out / SPLIT
    rgb_p, depth_p, label_p = (fdir / f"{i:06d}_{s}" for s in ("rgb.jpg", "depth.png", "label.png"))
    write_rgb(rgb_p, comp["rgb"])
    write_png(depth_p, comp["depth"])
    write_png(label_p, comp["label"])
    valid = comp["depth"] > 0
    recs = []
    for p in comp["instances"]:
        scene = sdir / f"{p['obj_id']:06d}"
        _rel_link(rgb_p, scene / "rgb" / f"{i:06d}.jpg")
        _rel_link(depth_p, scene / "depth" / f"{i:06d}.png")
        vis = comp["label"] == p["obj_id"]
        write_png(scene / "mask" / f"{i:06d}_000000.png", p["full"].astype(np.uint8) * 255)
        write_png(scene / "mask_visib" / f"{i:06d}_000000.png", vis.astype(np.uint8) * 255)
        recs.append({"obj_id": p["obj_id"], "cam_R_m2c": np.asarray(p["R"]).reshape(9).tolist(),
                     "t_m2c": np.asarray(p["t"]).tolist(), "cam_K": p["K"].reshape(9).tolist(),
                     "begins": list(p["begins"]), "src": p["src"],
                     "gt_info": gt_info_from_masks(p["full"], vis, valid)})
    rec = {"im_id": i, "background": comp["background"], "instances": recs}
    write_json(fdir / f"{i:06d}_info.json", rec)
    return rec


def fuse_chunk(args: tuple) -> list[dict]:
    """Worker task: compose and write the images ``ids``; returns their records."""
    out, ids, seed, backgrounds, sources, reader = args
    return [write_image(out, i, compose(i, seed, backgrounds, sources, reader)) for i in ids]


def scenes_from_records(records: list[dict]) -> dict[int, tuple[dict, dict, dict]]:
    """{obj_id: (gt {im: [GtInstance]}, cameras {im: CameraInfo}, gt_info {im: [dict]})}."""
    out: dict[int, tuple[dict, dict, dict]] = {}
    for rec in sorted(records, key=lambda r: r["im_id"]):
        for p in rec["instances"]:
            gt, cams, info = out.setdefault(p["obj_id"], ({}, {}, {}))
            i = rec["im_id"]
            gt[i] = [GtInstance(p["obj_id"], np.array(p["cam_R_m2c"]).reshape(3, 3), np.array(p["t_m2c"]))]
            cams[i] = CameraInfo(np.array(p["cam_K"]).reshape(3, 3), 1.0)
            info[i] = [p["gt_info"]]
    return out


def load_record(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
