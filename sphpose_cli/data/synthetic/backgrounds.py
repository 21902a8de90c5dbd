"""Backgrounds behind the objects and textures for the support plane.

Procedural (no input): smooth multi-octave noise, colour gradients, stripes and checkers,
random shapes. From a folder (``--backgrounds DIR``): any JPEG/PNG images found recursively
(PASCAL VOC's ``JPEGImages``, SUN2012's nested class folders), randomly cropped and resized.
All images (H, W, 3) uint8 RGB.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sphpose_cli.errors import InputError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


def list_backgrounds(folder: str | Path) -> list[Path]:
    """Every JPEG/PNG under ``folder`` (prefers ``folder/JPEGImages`` when present), sorted.

    Files that are not complete JPEG/PNG images (checked from their first and last bytes) are
    left out. Raises InputError when the folder is missing or holds no readable image.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "backgrounds folder not found")
    root = folder / "JPEGImages" if (folder / "JPEGImages").is_dir() else folder
    files = sorted(p for p in root.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()
                   and not p.name.startswith("."))
    if not files:
        raise InputError(folder, "no JPEG/PNG images found in the backgrounds folder")
    good, first_bad = [], None
    for p in files:
        try:
            _check_image_file(p)
            good.append(p)
        except InputError as exc:
            first_bad = first_bad or exc
    if not good:
        raise InputError(folder, f"none of the {len(files)} images in the backgrounds folder is readable "
                                 f"(e.g. {first_bad})")
    return good


def _check_image_file(path: Path) -> None:
    """Raise InputError unless ``path`` starts like a PNG/JPEG and is complete."""
    from sphpose_cli.data.images import JPEG_MAGIC, PNG_MAGIC, check_complete

    with open(path, "rb") as fh:
        head = fh.read(8)
    if not (head.startswith(PNG_MAGIC) or head.startswith(JPEG_MAGIC)):
        raise InputError(path, "not a JPEG or PNG image")
    check_complete(path, "background image")


def smooth_noise(rng: np.random.Generator, h: int, w: int, octaves: int = 4) -> np.ndarray:
    """(h, w) float32 in [0, 1]: sum of bilinearly upsampled random grids (value noise)."""
    import cv2

    acc = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        gh, gw = 2 + 2 ** o, 2 + int(2 ** o * w / max(h, 1))
        grid = rng.random((gh, gw)).astype(np.float32)
        acc += amp * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.5
    acc /= total
    return np.clip((acc - acc.min()) / max(float(np.ptp(acc)), 1e-6), 0, 1)


def procedural_image(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """A random procedural image (H, W, 3) uint8: noise, gradient, stripes/checker, shapes."""
    import cv2

    c0, c1 = rng.integers(0, 256, 3), rng.integers(0, 256, 3)
    kind = rng.integers(0, 4)
    if kind == 0:
        t = smooth_noise(rng, h, w)
    elif kind == 1:
        ang = rng.uniform(0, np.pi)
        yy, xx = np.mgrid[0:h, 0:w]
        t = (np.cos(ang) * xx / w + np.sin(ang) * yy / h)
        t = ((t - t.min()) / max(float(np.ptp(t)), 1e-6)).astype(np.float32)
    elif kind == 2:
        period = rng.uniform(6, 40)
        yy, xx = np.mgrid[0:h, 0:w]
        ang = rng.uniform(0, np.pi)
        s = np.cos(ang) * xx + np.sin(ang) * yy
        t = ((np.floor(s / period) % 2) * 0.8 + 0.2 * smooth_noise(rng, h, w, 2)).astype(np.float32)
    else:
        period = int(rng.integers(8, 48))
        yy, xx = np.mgrid[0:h, 0:w]
        t = (((yy // period + xx // period) % 2) * 0.7 + 0.3 * smooth_noise(rng, h, w, 3)).astype(np.float32)
    img = (c0[None, None] * (1 - t[..., None]) + c1[None, None] * t[..., None]).astype(np.uint8)
    for _ in range(int(rng.integers(0, 6))):
        col = tuple(int(x) for x in rng.integers(0, 256, 3))
        centre = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        size = int(rng.integers(3, max(4, min(h, w) // 4)))
        if rng.random() < 0.5:
            cv2.circle(img, centre, size, col, -1)
        else:
            cv2.rectangle(img, centre, (centre[0] + size, centre[1] + size // 2), col, -1)
    return img


def random_crop(rng: np.random.Generator, img: np.ndarray, h: int, w: int) -> np.ndarray:
    """A random crop of ``img`` with aspect w/h (at least half its size), resized to (h, w)."""
    import cv2

    H, W = img.shape[:2]
    s = rng.uniform(0.5, 1.0)
    ch = int(min(H, W * h / w) * s)
    cw = max(1, int(ch * w / h))
    ch = max(1, ch)
    y0, x0 = int(rng.integers(0, H - ch + 1)), int(rng.integers(0, W - cw + 1))
    return cv2.resize(img[y0:y0 + ch, x0:x0 + cw], (w, h), interpolation=cv2.INTER_AREA)


class BackgroundSource:
    """Draws backgrounds: from image files when given, else procedural.

    Args:
        files: image paths (from :func:`list_backgrounds`) or None/empty for procedural.
    """

    def __init__(self, files: list[Path] | None = None):
        self.files = list(files or [])

    def sample(self, rng: np.random.Generator, h: int, w: int) -> np.ndarray:
        """(h, w, 3) uint8 RGB. An unreadable file falls back to a procedural image."""
        if self.files:
            from sphpose_cli.data.images import read_rgb

            path = self.files[int(rng.integers(0, len(self.files)))]
            try:
                return random_crop(rng, read_rgb(path), h, w)
            except InputError:
                pass
        return procedural_image(rng, h, w)
