"""Reading the original YCB-Video release (PoseCNN layout), with its traps handled.

Layout and traps: ``../shared/specs/datasets.md`` §1. Everything returned is in metres.

- ``image_sets/classes.txt``: class index = 1-based line number = our ``obj_id``.
- ``image_sets/*.txt``: ``VVVV/FFFFFF`` lines (no ``data/`` prefix; an optional one is accepted).
- ``-meta.mat``: ``cls_indexes`` (N×1, or a scalar), ``poses`` 3×4×N (or a plain 3×4 when N = 1),
  ``factor_depth`` (raw depth / factor = metres), ``intrinsic_matrix`` 3×3 (optional).
- ``data_syn`` colour is RGBA; it is linked as is (readers drop alpha).
"""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import numpy as np

from sphpose_cli.data.bop import GtInstance
from sphpose_cli.data.convert.common import Frame, check_K, check_pose, check_same_size, image_size
from sphpose_cli.errors import InputError

#: Camera of videos 0000-0059 and data_syn (UW), pixels.
K_UW = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])
#: Camera of videos 0060-0091 (CMU), pixels.
K_CMU = np.array([[1077.836, 0.0, 323.7872], [0.0, 1078.189, 279.6921], [0.0, 0.0, 1.0]])
#: The ADD(-S) symmetric set of PoseCNN/DenseFusion/PVN3D and the paper (not BOP's 8 objects).
SYMMETRIC_NAMES = ("024_bowl", "036_wood_block", "051_large_clamp", "052_extra_large_clamp", "061_foam_brick")
#: --splits name -> (image set file, BOP split folder).
SPLITS = {"train": ("train.txt", "train_real"), "val": ("val.txt", "val"), "keyframe": ("keyframe.txt", "test")}
SYN_SPLIT = "train_synt"
META_FIELDS = ["cls_indexes", "poses", "factor_depth", "intrinsic_matrix"]


def video_camera(video: int | None) -> np.ndarray:
    """K (3, 3) of a video: CMU for videos >= 60, UW otherwise and for data_syn (``None``)."""
    return (K_CMU if video is not None and video >= 60 else K_UW).copy()


def read_classes(src: Path) -> list[str]:
    """Class names of ``image_sets/classes.txt`` (index i+1 = obj_id)."""
    path = src / "image_sets" / "classes.txt"
    if not path.is_file():
        raise InputError(path, "classes.txt not found (expected in image_sets/)")
    names = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
    if not names:
        raise InputError(path, "no class names")
    return names


def read_image_set(path: Path) -> list[tuple[int, int]]:
    """(video, frame) pairs of an image set file, in file order (last line may lack a newline)."""
    if not path.is_file():
        raise InputError(path, "image set file not found")
    out = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        parts = s.removeprefix("data/").split("/")
        if len(parts) != 2 or not (parts[0].isdigit() and parts[1].isdigit()):
            raise InputError(path, f"expected 'VVVV/FFFFFF', got {s!r}", line=n)
        out.append((int(parts[0]), int(parts[1])))
    return out


def frame_prefix(src: Path, video: int | None, frame: int) -> Path:
    """``data/VVVV/FFFFFF`` (real) or ``data_syn/FFFFFF`` (``video`` None), without suffix."""
    if video is None:
        return src / "data_syn" / f"{frame:06d}"
    return src / "data" / f"{video:04d}" / f"{frame:06d}"


def syn_frames(src: Path) -> list[int]:
    """Frame numbers present in ``data_syn`` (by their ``-meta.mat``), sorted."""
    d = src / "data_syn"
    if not d.is_dir():
        raise InputError(d, "data_syn folder not found (needed by --syn)")
    out = []
    with __import__("os").scandir(d) as it:
        for e in it:
            if e.name.endswith("-meta.mat") and e.name[:6].isdigit():
                out.append(int(e.name[:6]))
    return sorted(out)


def load_meta(path: Path) -> dict:
    """The fields of a ``-meta.mat`` that conversion needs; ``vertmap`` is never read."""
    from scipy.io import loadmat

    try:
        with open(path, "rb") as fh:
            raw = _select_mat5(fh, set(META_FIELDS))
    except OSError as exc:
        raise InputError(path, f"cannot read meta.mat ({exc.strerror})") from None
    try:
        return loadmat(io.BytesIO(raw))
    except Exception as exc:  # scipy raises several types on corrupt files
        raise InputError(path, f"cannot read MATLAB file ({exc})") from None


def _select_mat5(fh, names: set[str]) -> bytes:
    """A MATLAB v5 file holding only the top-level variables in ``names``.

    Reads each variable's tag and first bytes only and seeks past the others (scipy's
    ``variable_names`` still reads and inflates every compressed variable to learn its name).
    Anything unexpected returns the whole file for scipy to judge.
    """
    head = fh.read(128)
    if len(head) < 128 or head[126:128] != b"IM":
        return head + fh.read()
    out, pos = [head], 128
    try:
        while True:
            fh.seek(pos)
            first = fh.read(264)
            if len(first) < 8:
                break
            mdtype, nbytes = struct.unpack_from("<II", first, 0)
            end = pos + 8 + nbytes + ((-nbytes) % 8 if mdtype != 15 else 0)
            sub = zlib.decompressobj().decompress(first[8:], 256) if mdtype == 15 else first
            if _mat5_name(sub) in names:
                fh.seek(pos)
                out.append(fh.read(end - pos))
            pos = end
    except (struct.error, zlib.error, ValueError):
        fh.seek(0)
        return fh.read()
    return b"".join(out)


def _mat5_name(head: bytes) -> str:
    """Variable name of a miMATRIX element (its first bytes: tag, flags, dims, name)."""
    mdtype, _ = struct.unpack_from("<II", head, 0)
    if mdtype != 14:
        return ""
    pos = 8 + 16  # array flags sub-element
    _, dims_n = struct.unpack_from("<II", head, pos)
    pos += 8 + dims_n + (-dims_n) % 8
    first, second = struct.unpack_from("<II", head, pos)
    if first >> 16:  # small data element: size in the upper half, data in the next 4 bytes
        return head[pos + 4:pos + 4 + (first >> 16)].decode("ascii", "replace")
    return head[pos + 8:pos + 8 + second].decode("ascii", "replace")


def parse_meta(meta: dict, path: Path, n_classes: int) -> tuple[list[int], np.ndarray, float, np.ndarray | None]:
    """Normalise a meta dict (with or without ``squeeze_me``) and validate it.

    Returns (cls_indexes [N] 1-based, poses (N, 3, 4) float64 [R|t] metres object->camera,
    factor_depth, intrinsic_matrix (3, 3) or None). A scalar ``cls_indexes`` and a 3×4 ``poses``
    (N = 1) are accepted; anything else of the wrong shape is an :class:`InputError`.
    """
    for k in ("cls_indexes", "poses", "factor_depth"):
        if k not in meta:
            raise InputError(path, f"meta.mat has no '{k}'")
    cls_f = np.asarray(meta["cls_indexes"], dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(cls_f)) or np.any(cls_f != np.round(cls_f)):
        raise InputError(path, "cls_indexes must be integers")
    cls = [int(c) for c in cls_f]
    bad = [c for c in cls if not 1 <= c <= n_classes]
    if bad:
        raise InputError(path, f"class index {bad[0]} out of range 1..{n_classes} (classes.txt)")
    poses = np.asarray(meta["poses"], dtype=np.float64)
    if poses.shape == (3, 4):
        poses = poses[:, :, None]
    if poses.ndim != 3 or poses.shape[:2] != (3, 4) or poses.shape[2] != len(cls):
        raise InputError(path, f"poses of shape {poses.shape}, expected (3, 4, {len(cls)}) for {len(cls)} objects")
    fd = np.asarray(meta["factor_depth"], dtype=np.float64).reshape(-1)
    if fd.size != 1 or not np.isfinite(fd[0]) or fd[0] <= 0:
        raise InputError(path, f"factor_depth must be one positive number, got {fd.tolist()}")
    K = None
    if "intrinsic_matrix" in meta:
        K = np.asarray(meta["intrinsic_matrix"], dtype=np.float64)
        if K.shape != (3, 3):
            raise InputError(path, f"intrinsic_matrix of shape {K.shape}, expected (3, 3)")
    return cls, np.moveaxis(poses, 2, 0), float(fd[0]), K


def colour_path(prefix: Path) -> Path:
    """``-color.png``, or ``-color.jpg`` when only that exists (PoseCNN loaders try both)."""
    png = prefix.with_name(prefix.name + "-color.png")
    if png.exists():
        return png
    jpg = prefix.with_name(prefix.name + "-color.jpg")
    return jpg if jpg.exists() else png


def read_frame(src: Path, video: int | None, frame: int, n_classes: int) -> Frame | None:
    """Validate one frame and return its :class:`Frame`; ``None`` when none of its files exist.

    BOP ids: real frames ``scene = video``, ``im_id = frame``; data_syn ``scene = frame // 1000``,
    ``im_id = frame % 1000`` (BOP ``ycbv`` train_synt). Raises :class:`InputError` naming the file.
    """
    pre = frame_prefix(src, video, frame)
    rgb = colour_path(pre)
    depth, label, meta_p = (pre.with_name(pre.name + s) for s in ("-depth.png", "-label.png", "-meta.mat"))
    present = [p.exists() for p in (rgb, depth, label, meta_p)]
    if not any(present):
        return None
    for p, ok in zip((rgb, depth, label, meta_p), present):
        if not ok:
            raise InputError(p, "file missing (the frame's other files exist)")
    cls, poses, factor, K_meta = parse_meta(load_meta(meta_p), meta_p, n_classes)
    w, h, _ = image_size(rgb)
    check_same_size([depth, label], w, h)
    K = K_meta if K_meta is not None else video_camera(video)
    check_K(K, w, h, meta_p)
    gts = []
    for i, (c, P) in enumerate(zip(cls, poses)):
        check_pose(P[:, :3], P[:, 3], meta_p, what=f"poses[:, :, {i}] (class {c})")
        gts.append(GtInstance(c, P[:, :3].copy(), P[:, 3].copy()))
    im_id = frame if video is not None else frame % 1000
    return Frame(im_id=im_id, rgb=rgb, depth=depth, K=K, depth_scale=1000.0 / factor, gts=gts, size=(w, h),
                 label=label, label_values=list(cls), source=str(pre.relative_to(src)))


def bop_scene(video: int | None, frame: int) -> int:
    """BOP scene id of a frame (the video; data_syn: ``frame // 1000``)."""
    return video if video is not None else frame // 1000


def read_points_xyz(path: Path) -> np.ndarray:
    """``points.xyz`` as (N, 3) float64 metres; a missing final newline keeps the last point intact."""
    if not path.is_file():
        raise InputError(path, "points.xyz not found")
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            raise InputError(path, f"expected 'x y z' numbers, got {line.strip()!r}", line=n) from None
        if len(vals) != 3:
            raise InputError(path, f"expected 3 numbers, got {len(vals)}", line=n)
        rows.append(vals)
    pts = np.array(rows, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 4:
        raise InputError(path, f"only {len(pts)} points")
    if np.abs(pts).max() > 2.0:
        raise InputError(path, f"coordinates up to {np.abs(pts).max():.1f}: points.xyz must be metres (looks like mm)")
    return pts


def mesh_path(src: Path, name: str) -> Path:
    """``textured_simple.obj`` of a class (``textured.obj`` when only that exists)."""
    d = src / "models" / name
    for f in ("textured_simple.obj", "textured.obj"):
        if (d / f).is_file():
            return d / f
    raise InputError(d / "textured_simple.obj", f"model mesh of {name} not found")
