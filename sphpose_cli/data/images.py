"""Image I/O at the dataset boundary (OpenCV: 16-bit PNG bit-exact, fast).

Colour images are returned as RGB uint8 (H, W, 3) — OpenCV's BGR stays inside this module.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from sphpose_cli.errors import InputError
from sphpose_cli.utils.atomic import write_image


def _cv2():
    import cv2

    return cv2


PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
JPEG_MAGIC = b"\xff\xd8"


def png_ihdr(head: bytes) -> tuple[int, int, int, int] | None:
    """(width, height, bit depth, colour type) from a file's first 26 bytes when it is a PNG
    (signature + IHDR chunk), else None."""
    if len(head) < 26 or not head.startswith(PNG_MAGIC) or head[12:16] != b"IHDR":
        return None
    w, h = struct.unpack(">II", head[16:24])
    return int(w), int(h), head[24], head[25]


def _read(path: Path, what: str, ends_only: bool = False) -> tuple[bytes, bytes]:
    """(head, tail) of ``path``: the whole file as both (``ends_only=False``), or its first 8 and
    last 32 bytes; an unreadable file is an InputError naming ``what``."""
    try:
        if not ends_only:
            buf = path.read_bytes()
            return buf, buf
        with open(path, "rb") as fh:
            head = fh.read(8)
            fh.seek(0, 2)
            fh.seek(max(fh.tell() - 32, 0))
            return head, fh.read()
    except FileNotFoundError:
        raise InputError(path, f"{what} not found") from None
    except IsADirectoryError:
        raise InputError(path, f"{what} is a folder, not a file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read {what} ({exc.strerror})") from None


def _check_ends(path: Path, head: bytes, tail: bytes, what: str) -> None:
    """A PNG must end with its ``IEND`` chunk, a JPEG with ``FF D9`` (zero padding allowed)."""
    if head.startswith(PNG_MAGIC):
        if b"IEND" not in tail:
            raise InputError(path, f"truncated PNG {what} (no IEND chunk at the end)")
    elif head.startswith(JPEG_MAGIC):
        if not tail.rstrip(b"\x00").endswith(b"\xff\xd9"):
            raise InputError(path, f"truncated JPEG {what} (no end-of-image marker)")


def check_complete(path: str | Path, what: str = "image") -> None:
    """Raise :class:`InputError` unless ``path`` is a file whose PNG/JPEG ends where it should.

    Reads the first 8 and last 32 bytes only (for checkers that do not decode): truncated files
    fail here, before a decoder prints warnings and returns a partly grey image. Other formats pass.
    """
    path = Path(path)
    head, tail = _read(path, what, ends_only=True)
    _check_ends(path, head, tail[-32:], what)


def _imread(path: str | Path, what: str) -> np.ndarray:
    """Decode ``path`` (``IMREAD_UNCHANGED``) from one read of its bytes, checked complete first
    (:func:`check_complete`'s rule); a missing, truncated or undecodable file is an InputError
    (checked here, so OpenCV prints no warning of its own)."""
    cv2 = _cv2()
    path = Path(path)
    buf, _ = _read(path, what)
    _check_ends(path, buf[:8], buf[-32:], what)
    img = cv2.imdecode(np.frombuffer(buf, np.uint8), cv2.IMREAD_UNCHANGED) if buf else None
    if img is None:
        raise InputError(path, f"cannot read {what} (not an image OpenCV can decode)")
    return img


def read_rgb(path: str | Path) -> np.ndarray:
    """Read a colour image (PNG/JPEG; RGBA drops alpha, grey is repeated) as (H, W, 3) uint8 RGB.

    Missing, truncated (:func:`check_complete`) or undecodable files raise :class:`InputError`.
    """
    img = _imread(path, "colour image")
    if img.dtype != np.uint8:
        raise InputError(path, f"colour image must be 8-bit, got {img.dtype}")
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2)
    if img.shape[2] == 4:
        img = img[:, :, :3]
    return img[:, :, ::-1].copy()


def write_rgb(path: str | Path, rgb: np.ndarray, jpeg_quality: int = 95) -> None:
    """Atomically write (H, W, 3) uint8 RGB as PNG or JPEG (by suffix)."""
    cv2 = _cv2()
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if Path(path).suffix.lower() in (".jpg", ".jpeg") else []
    write_image(path, np.ascontiguousarray(rgb[:, :, ::-1]), params)


def read_u16(path: str | Path) -> np.ndarray:
    """Read a single-channel 16-bit PNG (depth) as (H, W) uint16; anything else is an InputError."""
    img = _imread(path, "depth image")
    if img.ndim != 2 or img.dtype != np.uint16:
        raise InputError(path, f"depth must be a single-channel 16-bit PNG, got {img.dtype} with shape {img.shape}")
    return img


def write_u16(path: str | Path, img: np.ndarray) -> None:
    """Atomically write (H, W) uint16 as a 16-bit PNG."""
    if img.dtype != np.uint16 or img.ndim != 2:
        raise ValueError(f"expected (H, W) uint16, got {img.dtype} {img.shape}")
    write_image(path, img)


def read_mask(path: str | Path) -> np.ndarray:
    """Read a mask PNG (1- or 3-channel, 0/255 or 0/1) as (H, W) bool (any channel-0 value > 0)."""
    img = _imread(path, "mask image")
    if img.ndim == 3:
        img = img[:, :, 0]
    return img > 0


def write_mask(path: str | Path, mask: np.ndarray) -> None:
    """Atomically write (H, W) bool as a uint8 0/255 PNG (BOP's mask convention)."""
    write_image(path, np.asarray(mask, dtype=bool).astype(np.uint8) * 255)


def depth_to_metres(raw: np.ndarray, depth_scale_mm: float) -> np.ndarray:
    """BOP depth units to metres: ``depth_m = raw * depth_scale / 1000`` (float32, 0 = invalid)."""
    return raw.astype(np.float32) * np.float32(depth_scale_mm / 1000.0)


def metres_to_depth(depth_m: np.ndarray, depth_scale_mm: float) -> np.ndarray:
    """Metres to BOP raw uint16 with ``depth_scale`` mm per unit (rounded; clipped to 65535)."""
    raw = np.round(np.asarray(depth_m, dtype=np.float64) * 1000.0 / depth_scale_mm)
    return np.clip(raw, 0, 65535).astype(np.uint16)
