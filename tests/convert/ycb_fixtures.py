"""A tiny YCB-Video release in the real PoseCNN layout (``../shared/specs/datasets.md`` §1).

Used by the tests and by ``benchmarks/bench_convert.py``. Images are full 640×480 (the format and
the K checks need it) but simple, so they compress to little. Every frame's truth is returned so
tests compare the conversion with the source exactly.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.io import savemat

CLASSES = ["002_master_chef_can", "003_cracker_box", "004_sugar_box", "005_tomato_soup_can",
           "006_mustard_bottle", "007_tuna_fish_can", "008_pudding_box", "009_gelatin_box",
           "010_potted_meat_can", "011_banana", "019_pitcher_base", "021_bleach_cleanser", "024_bowl",
           "025_mug", "035_power_drill", "036_wood_block", "037_scissors", "040_large_marker",
           "051_large_clamp", "052_extra_large_clamp", "061_foam_brick"]
K1 = np.array([[1066.778, 0, 312.9869], [0, 1067.487, 241.3109], [0, 0, 1]])
K2 = np.array([[1077.836, 0, 323.7872], [0, 1078.189, 279.6921], [0, 0, 1]])
H, W = 480, 640


@dataclass
class YcbTruth:
    """Per frame key ("VVVV/FFFFFF" or "syn/FFFFFF"): cls list, poses (N, 3, 4), K, label, depth raw."""

    frames: dict = field(default_factory=dict)
    points: dict = field(default_factory=dict)  # class name -> (N, 3) metres


def rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def write_models(root: Path, rng, n_points: int = 40) -> dict:
    """points.xyz (metres, 6 decimals, last line WITHOUT newline), textured_simple.obj, texture."""
    pts_by = {}
    for i, name in enumerate(CLASSES):
        d = root / "models" / name
        d.mkdir(parents=True, exist_ok=True)
        half = np.array([0.03, 0.04, 0.05]) + 0.002 * i
        pts = np.round(rng.uniform(-half, half, size=(n_points, 3)) + np.array([0.001, -0.002, 0.003]), 6)
        text = "\n".join(f"{x:.6f} {y:.6f} {z:.6f}" for x, y, z in pts)  # trap: no final newline
        (d / "points.xyz").write_text(text)
        pts_by[name] = pts
        v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
        faces = [[1, 2, 4], [1, 4, 3], [5, 7, 8], [5, 8, 6], [1, 5, 6], [1, 6, 2],
                 [3, 4, 8], [3, 8, 7], [1, 3, 7], [1, 7, 5], [2, 6, 8], [2, 8, 4]]
        lines = ["mtllib textured_simple.obj.mtl"] + [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in v]
        lines += [f"vt {k / 8:.4f} {1 - k / 8:.4f}" for k in range(8)] + ["usemtl material_0"]
        lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in faces]
        (d / "textured_simple.obj").write_text("\n".join(lines) + "\n")
        (d / "textured_simple.obj.mtl").write_text("newmtl material_0\nmap_Kd texture_map.png\n")
        cv2.imwrite(str(d / "texture_map.png"), np.full((4, 4, 3), 40 * (i % 6), np.uint8))
    return pts_by


def _meta(cls, poses, K, single_as_2d=False, with_K=True) -> dict:
    n = len(cls)
    P = np.stack(poses, axis=2)  # (3, 4, N)
    m = {"cls_indexes": np.array(cls, dtype=np.float64).reshape(n, 1), "poses": P,
         "factor_depth": np.array([[10000.0]]), "rotation_translation_matrix": np.eye(4)[:3],
         "center": np.zeros((n, 2)), "vertmap": np.zeros((H, W, 3), np.float32)}
    if with_K:
        m["intrinsic_matrix"] = K
    if single_as_2d and n == 1:
        m["poses"] = P[:, :, 0]          # MATLAB's dropped singleton: a plain (3, 4)
        m["cls_indexes"] = int(cls[0])   # and a scalar class index
    return m


def write_frame(prefix: Path, cls: list[int], rng, K, rgba=False, single_as_2d=False, with_K=True,
                images_from: Path | None = None, box=True) -> dict:
    """One frame's five files; returns its truth. ``images_from`` hard-links another frame's PNGs."""
    prefix.parent.mkdir(parents=True, exist_ok=True)
    poses = []
    for _ in cls:
        R = rotation(rng)
        t = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.6, 1.2)])
        poses.append(np.concatenate([R, t[:, None]], 1))
    label = np.zeros((H, W), np.uint8)
    for i, c in enumerate(cls):
        label[40 + 60 * i: 90 + 60 * i, 100 + 20 * i: 220 + 20 * i] = c
    depth = np.zeros((H, W), np.uint16)
    depth[20:460, 30:610] = (8000 + np.arange(580) * 3).astype(np.uint16)[None, :]
    names = ["color.png", "depth.png", "label.png"]
    if images_from is not None:
        for s in names:
            os.link(images_from.with_name(images_from.name + "-" + s), prefix.with_name(prefix.name + "-" + s))
    else:
        rgb = np.zeros((H, W, 4 if rgba else 3), np.uint8)
        rgb[..., 0] = label * 10
        rgb[..., 1] = 90
        if rgba:
            rgb[..., 3] = np.where(label > 0, 255, 0)
        cv2.imwrite(str(prefix.with_name(prefix.name + "-color.png")), rgb)
        cv2.imwrite(str(prefix.with_name(prefix.name + "-depth.png")), depth)
        cv2.imwrite(str(prefix.with_name(prefix.name + "-label.png")), label)
    savemat(str(prefix.with_name(prefix.name + "-meta.mat")), _meta(cls, poses, K, single_as_2d, with_K),
            do_compression=True)
    if box:
        (prefix.with_name(prefix.name + "-box.txt")).write_text(
            "".join(f"{CLASSES[c - 1]} 100.0 40.0 220.0 90.0\n" for c in cls))
    return {"cls": list(cls), "poses": np.stack(poses), "K": K, "label": label, "depth": depth}


def make_ycb(root: Path, rng, videos: dict[int, int] | None = None, keyframe_video: int = 48,
             syn: int = 0, share_images: bool = False, n_obj: int = 3) -> YcbTruth:
    """Write ``root`` as a YCB_Video_Dataset. ``videos``: {video: n_frames} (frames from 1).

    train.txt lists videos < 48 and >= 60 plus one missing frame (0000/000099); keyframe.txt
    lists ``keyframe_video``'s frames in reverse order; the last frame of every video has one
    object stored MATLAB-style ((3, 4) poses, scalar class); video >= 60 frames have no
    intrinsic_matrix on their first frame (falls back to K2); ``syn`` data_syn frames are RGBA.
    """
    videos = videos or {0: 3, 48: 3, 60: 2}
    truth = YcbTruth(points=write_models(root, rng))
    sets = root / "image_sets"
    sets.mkdir(parents=True, exist_ok=True)
    (sets / "classes.txt").write_text("\n".join(CLASSES) + "\n")
    train, key = [], []
    for v, n in videos.items():
        K = K2 if v >= 60 else K1
        first = None
        for f in range(1, n + 1):
            cls = [1 + (v + 7 * i) % 21 for i in range(n_obj)] if f < n else [13]
            pre = root / "data" / f"{v:04d}" / f"{f:06d}"
            tr = write_frame(pre, cls, rng, K, single_as_2d=(f == n), with_K=not (v >= 60 and f == 1),
                             images_from=first if share_images and first is not None and f < n else None)
            if share_images and first is None and f < n:
                first = pre
            truth.frames[f"{v:04d}/{f:06d}"] = tr
            (key if v == keyframe_video else train).append(f"{v:04d}/{f:06d}")
    train.append("0000/000099")  # listed, no files: tolerated and reported
    (sets / "train.txt").write_text("\n".join(train) + "\n")
    (sets / "keyframe.txt").write_text("\n".join(reversed(key)))  # no final newline, like the real file
    (sets / "val.txt").write_text("\n".join(key) + "\n")
    for s in range(syn):
        pre = root / "data_syn" / f"{s:06d}"
        truth.frames[f"syn/{s:06d}"] = write_frame(pre, [2, 5], rng, K1, rgba=True, box=False)
    return truth
