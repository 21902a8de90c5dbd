"""A tiny DenseFusion ``Linemod_preprocessed`` and PASCAL VOC / SUN2012 backgrounds in their real
layouts (``../shared/specs/datasets.md`` §2, §3)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ycb_fixtures import rotation

H, W = 480, 640
LM_K = [572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0]
ALL_IDS = list(range(1, 16))
USED = [1, 2, 4, 5, 6, 8, 9, 10, 11, 12, 13, 14, 15]
DIAMETERS = {1: 102.09865663, 2: 247.50624233, 4: 172.49224865, 5: 201.40358597, 6: 154.54551808,
             8: 261.47178102, 9: 108.99920102, 10: 164.62758848, 11: 175.88933422, 12: 145.54287471,
             13: 278.07811733, 14: 282.60129399, 15: 212.35825148, 3: 167.35486092, 7: 172.57625088}
TINY = 15  # phone gets a 15x15 = 225 px mask: always dropped by fuse (< 400 visible px)


def vcglib_ply(path: Path, verts_mm: np.ndarray, faces: np.ndarray) -> None:
    """ASCII PLY exactly as LINEMOD ships it: one comment line, trailing spaces, rgba uchar."""
    head = ["ply", "format ascii 1.0", "comment VCGLIB generated", f"element vertex {len(verts_mm)}",
            "property float x", "property float y", "property float z", "property float nx",
            "property float ny", "property float nz", "property uchar red", "property uchar green",
            "property uchar blue", "property uchar alpha", f"element face {len(faces)}",
            "property list uchar int vertex_indices", "end_header"]
    body = [f"{x:g} {y:g} {z:g} 0 0 1 120 130 140 255 " for x, y, z in verts_mm]
    body += [f"3 {a} {b} {c} " for a, b, c in faces]
    path.write_text("\n".join(head + body) + "\n")


def _f8(xs) -> str:
    return "[" + ", ".join(f"{x:.8f}" for x in xs) + "]"


def mask_box(obj: int) -> tuple[int, int, int, int]:
    """(y0, y1, x0, x1) of an object's mask rectangle."""
    if obj == TINY:
        return 200, 215, 300, 315
    y0, x0 = 60 + 20 * (obj % 5), 80 + 30 * obj
    return y0, y0 + 60 + 2 * obj, x0, x0 + 50 + obj


def make_linemod(root: Path, rng, frames: dict[int, int] | None = None) -> dict:
    """Write ``root`` as Linemod_preprocessed (objects 1..15 incl. 3 and 7, which must be ignored).

    ``frames``: {obj: n} (default 2 each, 3 for obj 2); train.txt = even ids, test.txt = odd.
    ``data/02/gt.yml`` lists obj 1 and 5 before obj 2 (Occlusion-LINEMOD style). Returns truth
    {"NN/FFFF": {"R", "t_mm", "K", "depth", "mask"}}.
    """
    truth = {}
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    (root / "models").mkdir(parents=True, exist_ok=True)
    info_lines = []
    for obj in ALL_IDS:
        half = 20.0 + obj
        vcglib_ply(root / "models" / f"obj_{obj:02d}.ply", cube * half, faces)
        info_lines.append(f"{obj}: {{diameter: {DIAMETERS[obj]}, min_x: {-half}, min_y: {-half}, min_z: {-half}, "
                          f"size_x: {2 * half}, size_y: {2 * half}, size_z: {2 * half}}}")
    (root / "models" / "models_info.yml").write_text("\n".join(info_lines) + "\n")
    for obj in ALL_IDS:
        n = (frames or {}).get(obj, 3 if obj == 2 else 2)
        d = root / "data" / f"{obj:02d}"
        for sub in ("rgb", "depth", "mask"):
            (d / sub).mkdir(parents=True, exist_ok=True)
        gt_lines, info = [], []
        for f in range(n):
            R = np.round(rotation(rng), 8)
            t = np.round([rng.uniform(-80, 80), rng.uniform(-80, 80), rng.uniform(700, 1100)], 8)
            y0, y1, x0, x1 = mask_box(obj)
            others = [(1, 0), (5, 1)] if obj == 2 else []
            gt_lines.append(f"{f}:")
            for oid, _ in others + [(obj, 0)]:
                Ro = R if oid == obj else np.round(rotation(rng), 8)
                to = t if oid == obj else t + 50
                gt_lines += [f"- cam_R_m2c: {_f8(Ro.reshape(9))}", f"  cam_t_m2c: {_f8(to)}",
                             f"  obj_bb: [{x0}, {y0}, {x1 - x0}, {y1 - y0}]", f"  obj_id: {oid}"]
            info += [f"{f}:", f"  cam_K: {_f8(LM_K)}", "  depth_scale: 1.0"]
            mask = np.zeros((H, W, 3), np.uint8)
            mask[y0:y1, x0:x1] = 255
            depth = np.full((H, W), 1500, np.uint16)
            depth[y0:y1, x0:x1] = int(t[2]) + (np.arange(x1 - x0, dtype=np.uint16) % 7)[None, :]
            depth[y0, x0] = 0  # a hole inside the object
            rgb = np.zeros((H, W, 3), np.uint8)
            rgb[..., 1] = 60
            rgb[y0:y1, x0:x1] = (obj * 15, 200 - obj * 9, 40 + f * 30)
            cv2.imwrite(str(d / "rgb" / f"{f:04d}.png"), rgb[:, :, ::-1])
            cv2.imwrite(str(d / "depth" / f"{f:04d}.png"), depth)
            cv2.imwrite(str(d / "mask" / f"{f:04d}.png"), mask)
            truth[f"{obj:02d}/{f:04d}"] = {"R": R, "t_mm": t, "K": np.array(LM_K).reshape(3, 3), "depth": depth,
                                           "mask": mask[:, :, 0] > 0, "rgb": rgb}
        (d / "gt.yml").write_text("\n".join(gt_lines) + "\n")
        (d / "info.yml").write_text("\n".join(info) + "\n")
        (d / "train.txt").write_text("".join(f"{f:04d}\n" for f in range(0, n, 2)))
        (d / "test.txt").write_text("".join(f"{f:04d}\n" for f in range(1, n, 2)))
    return truth


def make_backgrounds(root: Path, layout: str = "voc", n: int = 3) -> Path:
    """VOCdevkit/VOC2012 (with ImageSets/Main/train.txt) or SUN2012pascalformat; returns the folder
    to pass as --backgrounds. JPEGs of different sizes (they are resized to 640x480)."""
    base = root / ("VOCdevkit/VOC2012" if layout == "voc" else "SUN2012pascalformat")
    (base / "JPEGImages").mkdir(parents=True, exist_ok=True)
    stems = []
    for i in range(n):
        stem = f"2008_{i:06d}" if layout == "voc" else f"sun_a{i:04d}"
        img = np.zeros((90 + 10 * i, 120 + 20 * i, 3), np.uint8)
        img[..., 2] = 30 * (i + 1)
        cv2.imwrite(str(base / "JPEGImages" / f"{stem}.jpg"), img)
        stems.append(stem)
    if layout == "voc":
        (base / "ImageSets" / "Main").mkdir(parents=True, exist_ok=True)
        (base / "ImageSets" / "Main" / "train.txt").write_text("\n".join(stems) + "\n")
        (base / "Annotations").mkdir(exist_ok=True)
    return base
