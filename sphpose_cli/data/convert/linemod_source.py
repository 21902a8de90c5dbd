"""Reading DenseFusion's ``Linemod_preprocessed`` (``../shared/specs/datasets.md`` §2).

``data/NN/{rgb,depth,mask}/FFFF.png``, ``gt.yml`` (SIXD 2017: ``cam_R_m2c`` row-major,
``cam_t_m2c`` mm, ``obj_id``), ``info.yml`` (``cam_K``, ``depth_scale`` mm per unit),
``train.txt``/``test.txt`` (4-digit ids), ``models/obj_NN.ply`` (mm), ``models_info.yml`` (mm).
Masks are 3-channel 0/255. ``data/02`` lists every Occlusion-LINEMOD object per frame: only
``obj_id == 2`` (benchvise, the sequence's own object, the one with masks) is kept.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from sphpose_cli.data.bop import GtInstance
from sphpose_cli.data.convert.common import Frame, check_K, check_pose, check_same_size, image_size
from sphpose_cli.errors import InputError

#: The 13 LINEMOD objects of the protocol (3 bowl and 7 cup left out), BOP ``lm`` ids.
OBJECTS = {1: "ape", 2: "benchvise", 4: "cam", 5: "can", 6: "cat", 8: "driller", 9: "duck", 10: "eggbox",
           11: "glue", 12: "holepuncher", 13: "iron", 14: "lamp", 15: "phone"}
SYMMETRIC = [10, 11]  # eggbox, glue (DenseFusion, PVN3D, PVNet) -- not BOP's [3, 7, 10, 11]
SPLITS = {"train": "train.txt", "test": "test.txt"}


def _yaml_load(path: Path):
    import yaml

    if not path.is_file():
        raise InputError(path, "file not found")
    try:
        return yaml.load(path.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", None)
        raise InputError(path, f"invalid YAML ({getattr(exc, 'problem', exc)})",
                         line=None if line is None else line + 1) from None


@lru_cache(maxsize=32)
def _yaml_cached(path: str, mtime_ns: int) -> dict:
    raw = _yaml_load(Path(path))
    if not isinstance(raw, dict):
        raise InputError(path, "expected a mapping frame_id -> entry")
    return {int(k): v for k, v in raw.items()}


def load_yaml_dict(path: Path) -> dict:
    """A ``gt.yml``/``info.yml`` as {int frame_id: entry}, parsed once per process (C loader)."""
    try:
        m = path.stat().st_mtime_ns
    except OSError:
        raise InputError(path, "file not found") from None
    return _yaml_cached(str(path), m)


def read_split(src: Path, obj_id: int, split: str) -> list[int]:
    """Frame ids of an object's ``train.txt``/``test.txt``, in file order."""
    path = src / "data" / f"{obj_id:02d}" / SPLITS[split]
    if not path.is_file():
        raise InputError(path, f"{SPLITS[split]} not found")
    out = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        if not s.isdigit():
            raise InputError(path, f"expected a frame id like 0004, got {s!r}", line=n)
        out.append(int(s))
    return out


def gt_entries(src: Path, obj_id: int, frame: int) -> tuple[list[dict], int]:
    """The ``gt.yml`` entries of the sequence's own object in a frame, and how many others."""
    path = src / "data" / f"{obj_id:02d}" / "gt.yml"
    gt = load_yaml_dict(path)
    if frame not in gt:
        raise InputError(path, f"no entry for frame {frame}")
    entries = gt[frame] or []
    try:
        own = [e for e in entries if int(e["obj_id"]) == obj_id]
    except (KeyError, TypeError, ValueError):
        raise InputError(path, f"frame {frame}: entries need an integer obj_id") from None
    if not own:
        raise InputError(path, f"frame {frame} has no entry with obj_id {obj_id}")
    return own[:1], len(entries) - len(own)


def frame_files(src: Path, obj_id: int, frame: int) -> tuple[Path, Path, Path]:
    d = src / "data" / f"{obj_id:02d}"
    return d / "rgb" / f"{frame:04d}.png", d / "depth" / f"{frame:04d}.png", d / "mask" / f"{frame:04d}.png"


def read_frame(src: Path, obj_id: int, frame: int) -> Frame | None:
    """Validate one frame of object ``obj_id`` and return its :class:`Frame` (None: no files).

    BOP ids: ``scene_id = obj_id``, ``im_id = frame``; t converted mm -> m.
    """
    rgb, depth, mask = frame_files(src, obj_id, frame)
    present = [os.path.exists(p) for p in (rgb, depth, mask)]
    if not any(present):
        return None
    for p, ok in zip((rgb, depth, mask), present):
        if not ok:
            raise InputError(p, "file missing (the frame's other files exist)")
    info_path = src / "data" / f"{obj_id:02d}" / "info.yml"
    info = load_yaml_dict(info_path).get(frame)
    if info is None:
        raise InputError(info_path, f"no entry for frame {frame}")
    gt_path = src / "data" / f"{obj_id:02d}" / "gt.yml"
    (entry,), _ = gt_entries(src, obj_id, frame)
    try:
        K = np.array(info["cam_K"], dtype=np.float64).reshape(3, 3)
        scale = float(info.get("depth_scale", 1.0))
        R = np.array(entry["cam_R_m2c"], dtype=np.float64).reshape(3, 3)
        t = np.array(entry["cam_t_m2c"], dtype=np.float64).reshape(3) / 1000.0
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(gt_path, f"frame {frame}: malformed entry ({exc})") from None
    if not scale > 0:
        raise InputError(info_path, f"frame {frame}: depth_scale must be positive")
    w, h, _ = image_size(rgb)
    check_same_size([depth, mask], w, h)
    check_K(K, w, h, info_path)
    check_pose(R, t, gt_path, what=f"frame {frame} pose")
    return Frame(im_id=frame, rgb=rgb, depth=depth, K=K, depth_scale=scale, gts=[GtInstance(obj_id, R, t)],
                 size=(w, h), mask_files=[mask], source=f"{obj_id:02d}/{frame:04d}")


def read_key(key: str, src: str) -> Frame | None:
    """Pipeline reader: key ``NN/FFFF``."""
    o, f = key.split("/")
    return read_frame(Path(src), int(o), int(f))
