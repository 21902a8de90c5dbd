"""Shared machinery of the dataset converters (``sphpose prepare ycb | linemod | bop``).

- Validation helpers that raise :class:`InputError` naming the file: pose shape/units, K, sizes.
- :class:`Frame` -- one source image as the converters see it (paths, K, GT in metres).
- :func:`write_frames` -- links rgb/depth (never copies), computes masks, returns gt_info.
- :class:`Report` -- bad / missing frames and warnings, written to ``prepare_report.json``.
- Resumable per-scene output: a scene is built in ``<split>/.<scene>.partial/`` and renamed into
  place with a ``.sphpose_scene`` stamp (a fingerprint of its inputs); a stamped scene whose
  fingerprint matches is skipped on the next run.
- :func:`run_tasks` -- a process pool (``workers`` > 1) or a plain loop, results in the parent.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

from sphpose_cli.data.bop import CameraInfo, GtInstance, write_scene
from sphpose_cli.data.images import png_ihdr
from sphpose_cli.errors import InputError, SphposeError
from sphpose_cli.utils.atomic import write_json

STAMP = ".sphpose_scene"
REPORT = "prepare_report.json"
MAX_TRANSLATION_M = 20.0  # a YCB/LINEMOD object farther than this is a unit error (mm read as m)
MIN_TRANSLATION_M = 0.01  # nearer than 1 cm: metres read as mm


# --------------------------------------------------------------------------- validation


def check_pose(R: np.ndarray, t_m: np.ndarray, path: Path, what: str = "pose") -> None:
    """Raise :class:`InputError` unless R (3, 3) is a rotation and t (3,) metres looks like metres.

    Rejects non-finite values, ``|R Rᵀ − I| > 1e-2`` or ``det R < 0``, ``|t| > 20 m`` (millimetres
    read as metres), ``|t| < 1 cm`` (metres read as mm) and ``t_z <= 0`` (behind the camera).
    """
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t_m, dtype=np.float64)
    if R.shape != (3, 3) or t.shape != (3,):
        raise InputError(path, f"{what}: expected R (3, 3) and t (3,), got {R.shape} and {t.shape}")
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        raise InputError(path, f"{what}: non-finite values")
    err = max(float(np.abs(R @ R.T - np.eye(3)).max()), abs(float(np.linalg.det(R)) - 1.0))
    if err > 1e-2:
        raise InputError(path, f"{what}: rotation is not orthonormal (error {err:.3g})")
    norm = float(np.linalg.norm(t))
    if norm > MAX_TRANSLATION_M:
        raise InputError(path, f"{what}: translation of {norm:.1f} m looks wrong (millimetres given as metres?)")
    if norm < MIN_TRANSLATION_M:
        raise InputError(path, f"{what}: translation of {norm * 1000:.3g} mm is implausibly small "
                               "(metres given as millimetres?)")
    if t[2] <= 0:
        raise InputError(path, f"{what}: object behind the camera (t_z = {t[2]:.4g} m)")


def check_K(K: np.ndarray, width: int, height: int, path: Path) -> None:
    """Raise unless K (3, 3) has positive focal lengths and its principal point inside the image."""
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise InputError(path, f"camera matrix must be a finite 3x3, got shape {K.shape}")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1.0) > 1e-6:
        raise InputError(path, f"camera matrix looks wrong (fx={K[0, 0]:.4g}, fy={K[1, 1]:.4g}, K[2,2]={K[2, 2]:.4g})")
    if not (0 < K[0, 2] < width and 0 < K[1, 2] < height):
        raise InputError(path, f"principal point ({K[0, 2]:.1f}, {K[1, 2]:.1f}) outside the {width}x{height} image")


def image_size(path: Path) -> tuple[int, int, int]:
    """(width, height, channels) of an image from its header only (PNG IHDR; else PIL).

    A missing or unreadable file raises :class:`InputError`.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(33)
    except OSError as exc:
        raise InputError(path, f"cannot read image ({exc.strerror})") from None
    ihdr = png_ihdr(head)
    if ihdr is not None:
        w, h, _, ctype = ihdr
        return w, h, {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(ctype, 0)
    try:
        from PIL import Image

        with Image.open(path) as im:
            return im.size[0], im.size[1], len(im.getbands())
    except Exception:
        raise InputError(path, "not a readable image") from None


def check_same_size(paths: Iterable[Path], width: int, height: int) -> None:
    """Raise naming the first image whose size is not ``width`` x ``height``."""
    for p in paths:
        w, h, _ = image_size(p)
        if (w, h) != (width, height):
            raise InputError(p, f"image is {w}x{h}, expected {width}x{height} like the colour image")


# --------------------------------------------------------------------------- frames


@dataclass
class Frame:
    """One source image for the writer.

    rgb, depth: source files (linked, never copied); K: (3, 3) pixels; depth_scale: mm per raw
    unit; gts: GT instances (metres, camera frame). Masks come from ``label`` (a class-index
    PNG, instance g = ``label == label_values[g]``) or ``mask_files`` (one 0/255 PNG per GT, any
    channel count); ``size`` = (width, height).
    """

    im_id: int
    rgb: Path
    depth: Path | None
    K: np.ndarray
    depth_scale: float
    gts: list[GtInstance]
    size: tuple[int, int]
    label: Path | None = None
    label_values: list[int] = field(default_factory=list)
    mask_files: list[Path] = field(default_factory=list)
    source: str = ""


LINK_MODES = ("symlink", "hardlink")


def check_link_mode(mode: str) -> None:
    """Raise :class:`SphposeError` unless ``mode`` is a known link mode (checked before any work)."""
    if mode not in LINK_MODES:
        raise SphposeError(f"unknown --link {mode!r} (one of {', '.join(LINK_MODES)}); images are never copied")


def link(src: Path, dst: Path, mode: str = "symlink") -> None:
    """Make ``dst`` refer to ``src`` without copying: an absolute symlink or a hard link.

    An existing ``dst`` is replaced (idempotent). ``mode`` is ``symlink`` or ``hardlink``.
    """
    dst.parent.mkdir(parents=True, exist_ok=True)
    if dst.is_symlink() or dst.exists():
        dst.unlink()
    if mode == "symlink":
        os.symlink(os.path.abspath(src), dst)
    elif mode == "hardlink":
        try:
            os.link(src, dst)
        except OSError as exc:
            raise InputError(src, f"cannot hard-link into {dst.parent} ({exc.strerror}); use --link symlink") from None
    else:
        raise SphposeError(f"unknown link mode {mode!r} (symlink or hardlink)")


def write_png(path: Path, img: np.ndarray) -> None:
    """Plain fast PNG write (compression 1) for files inside a partial scene folder."""
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, 1]):
        raise InputError(path, "cannot write image")


def read_any(path: Path, flags: int | None = None) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED if flags is None else flags)
    if img is None:
        raise InputError(path, "cannot read image")
    return img


def frame_masks(fr: Frame) -> list[np.ndarray]:
    """Visible masks (H, W) bool, one per GT of ``fr``; size-checked against ``fr.size``."""
    w, h = fr.size
    if fr.label is not None:
        lab = read_any(fr.label)
        if lab.ndim == 3:
            lab = lab[:, :, 0]
        if lab.shape != (h, w):
            raise InputError(fr.label, f"label image is {lab.shape[1]}x{lab.shape[0]}, expected {w}x{h}")
        return [lab == v for v in fr.label_values]
    out = []
    for p in fr.mask_files:
        m = read_any(p)
        if m.shape[:2] != (h, w):
            raise InputError(p, f"mask is {m.shape[1]}x{m.shape[0]}, expected {w}x{h}")
        out.append((m[:, :, 0] if m.ndim == 3 else m) > 0)
    return out


def write_frames(scene_dir: Path, frames: list[Frame], masks: bool, link_mode: str,
                 check_depth: bool = False, full_is_visible: bool = False) -> dict[int, list[dict]]:
    """Link rgb/depth of ``frames`` into ``scene_dir`` and (if ``masks``) write mask_visib PNGs.

    Returns the ``scene_gt_info`` entries {im_id: [dict]} (only when ``masks``; else {}).
    ``full_is_visible`` (LINEMOD: its masks are renderings at the GT pose) also writes ``mask/``
    and fills the full-mask fields from the same mask; otherwise they are -1 (unknown).
    The depth is decoded (size-checked; all zero is an error) for every frame when ``masks``,
    else for the first frame only when ``check_depth``.
    """
    info: dict[int, list[dict]] = {}
    for k, fr in enumerate(frames):
        link(fr.rgb, scene_dir / "rgb" / f"{fr.im_id:06d}{fr.rgb.suffix.lower()}", link_mode)
        valid = None
        if fr.depth is not None:
            link(fr.depth, scene_dir / "depth" / f"{fr.im_id:06d}.png", link_mode)
            if masks or (check_depth and k == 0):
                d = read_any(fr.depth)
                if d.shape[:2] != (fr.size[1], fr.size[0]):
                    raise InputError(fr.depth, f"depth is {d.shape[1]}x{d.shape[0]}, expected {fr.size[0]}x{fr.size[1]}")
                valid = d > 0
                if not valid.any():
                    raise InputError(fr.depth, "depth is zero everywhere")
        if not masks:
            continue
        ms = frame_masks(fr)
        info[fr.im_id] = []
        for g, m in enumerate(ms):
            write_png(scene_dir / "mask_visib" / f"{fr.im_id:06d}_{g:06d}.png", m.astype(np.uint8) * 255)
            if full_is_visible:
                write_png(scene_dir / "mask" / f"{fr.im_id:06d}_{g:06d}.png", m.astype(np.uint8) * 255)
                info[fr.im_id].append(gt_info_fast(m, m, valid))
            else:
                info[fr.im_id].append(gt_info_fast(m, m, valid, full_known=False))
    return info


def _bbox(m: np.ndarray) -> list[int]:
    """[x, y, w, h] of a (H, W) bool mask, [-1]*4 when empty (row/column ``any``: no nonzero())."""
    rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
    if len(rows) == 0:
        return [-1, -1, -1, -1]
    return [int(cols[0]), int(rows[0]), int(cols[-1] - cols[0] + 1), int(rows[-1] - rows[0] + 1)]


def gt_info_fast(mask_full: np.ndarray, mask_visib: np.ndarray, depth_valid: np.ndarray | None,
                 full_known: bool = True) -> dict:
    """``scene_gt_info`` entry as :func:`sphpose_cli.data.bop.gt_info_from_masks` computes it
    (same keys and values), faster. ``full_known=False`` (no amodal mask, YCB-Video): the
    full-mask keys ``bbox_obj``, ``px_count_all``, ``visib_fract`` are left out, not guessed, so
    readers fall back to the visible mask (the loader: visib_fract 1 when visible)."""
    n_vis = int(np.count_nonzero(mask_visib))
    n_valid = int(np.count_nonzero(mask_visib & depth_valid)) if depth_valid is not None else n_vis
    d = {"bbox_visib": _bbox(mask_visib), "px_count_valid": n_valid, "px_count_visib": n_vis}
    if full_known:
        n_all = int(np.count_nonzero(mask_full))
        d = {"bbox_obj": _bbox(mask_full), "bbox_visib": d["bbox_visib"], "px_count_all": n_all,
             "px_count_valid": n_valid, "px_count_visib": n_vis,
             "visib_fract": float(n_vis / n_all) if n_all > 0 else 0.0}
    return d


# --------------------------------------------------------------------------- report


@dataclass
class Report:
    """What a conversion skipped or doubted. ``bad``: frames with a problem (``--skip-bad``),
    ``missing``: listed frames with no files at all (tolerated), ``warnings``, ``counts``."""

    bad: list[dict] = field(default_factory=list)
    missing: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    counts: dict = field(default_factory=dict)

    def save(self, out: Path) -> None:
        write_json(Path(out) / REPORT, {"counts": self.counts, "bad_frames": self.bad,
                                        "missing_frames": self.missing, "warnings": self.warnings})


# --------------------------------------------------------------------------- resumable scenes


def fingerprint(obj) -> str:
    """A short stable hash of a JSON-able object (converter options, input file stats)."""
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def file_stats(paths: Iterable[Path]) -> list:
    """(name, size, mtime_ns) of each existing path (cheap: one stat each)."""
    out = []
    for p in paths:
        try:
            st = p.stat()
            out.append((p.name, st.st_size, st.st_mtime_ns))
        except OSError:
            out.append((p.name, -1, -1))
    return out


def scene_done(scene_dir: Path, fp: str) -> bool:
    """Whether ``scene_dir`` is a complete scene written from inputs with fingerprint ``fp``."""
    stamp = scene_dir / STAMP
    return stamp.is_file() and stamp.read_text().strip() == fp


def partial_dir(scene_dir: Path) -> Path:
    return scene_dir.parent / f".{scene_dir.name}.partial"


def begin_scene(scene_dir: Path) -> Path:
    """A fresh empty partial folder for ``scene_dir`` (a killed run's leftovers are removed)."""
    part = partial_dir(scene_dir)
    if part.exists():
        shutil.rmtree(part)
    part.mkdir(parents=True)
    return part


def commit_scene(scene_dir: Path, gt: dict[int, list[GtInstance]], cams: dict[int, CameraInfo],
                 gt_info: dict[int, list[dict]] | None, fp: str) -> None:
    """Write the scene JSONs and the stamp into the partial folder, then rename it into place."""
    part = partial_dir(scene_dir)
    write_scene(part, dict(sorted(gt.items())), dict(sorted(cams.items())),
                dict(sorted(gt_info.items())) if gt_info else None)
    (part / STAMP).write_text(fp + "\n")
    if scene_dir.exists():
        shutil.rmtree(scene_dir)
    os.replace(part, scene_dir)


# --------------------------------------------------------------------------- workers


def run_tasks(fn: Callable, tasks: list, workers: int = 1) -> Iterator[tuple[int, object]]:
    """Yield ``(index, fn(task))`` for every task, in completion order.

    ``workers`` <= 1 runs in this process; otherwise a process pool (``fn`` and the tasks must
    pickle). The first exception in a task is re-raised here after cancelling the rest.
    """
    if workers <= 1 or len(tasks) <= 1:
        for i, t in enumerate(tasks):
            yield i, fn(t)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed
    import multiprocessing as mp

    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futs = {pool.submit(fn, t): i for i, t in enumerate(tasks)}
        try:
            for f in as_completed(futs):
                yield futs[f], f.result()
        except BaseException:
            for f in futs:
                f.cancel()
            raise


def chunks(seq: list, size: int) -> list[list]:
    return [seq[i:i + size] for i in range(0, len(seq), size)]

