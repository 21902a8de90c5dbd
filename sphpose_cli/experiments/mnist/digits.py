"""Digits on the sphere for the rotated-MNIST experiment (paper Table "MNIST", Cohen et al. 2018).

- :func:`read_idx` / :func:`load_mnist_dir`: the MNIST IDX files (optionally ``.gz``).
- :func:`load_embedded_digits`: scikit-learn's bundled 8x8 digits (no download), upsampled.
- :func:`project_to_sphere`: the image is put on the plane tangent to the sphere at its
  south pole (``-y``, sphere frame) and each sphere point ``x`` takes the value of the plane
  point hit by the ray from ``(0, 2, 0)`` (just beyond the north pole) through ``x`` (s2cnn's
  generator). A rotated digit is ``f_R(x) = f(R^T x)``, sampled exactly (no spectral rotation).
"""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as Fn

from sphpose_cli.errors import InputError
from sphpose_cli.model.sphere.layers import dh_s2_grid, s2_sh

IDX_MAGIC = {2049: 1, 2051: 3}  # labels: (N,), images: (N, rows, cols)
MNIST_FILES = {
    "train_images": "train-images-idx3-ubyte",
    "train_labels": "train-labels-idx1-ubyte",
    "test_images": "t10k-images-idx3-ubyte",
    "test_labels": "t10k-labels-idx1-ubyte",
}


def read_idx(path: str | Path) -> np.ndarray:
    """Read an IDX file of unsigned bytes (MNIST): labels (N,) or images (N, rows, cols) uint8.

    Raises InputError on a missing file, an unknown magic number or a truncated body.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "IDX file not found")
    opener = gzip.open if path.suffix == ".gz" else open
    try:
        with opener(path, "rb") as fh:
            data = fh.read()
    except (OSError, EOFError) as exc:
        raise InputError(path, f"cannot read IDX file ({exc})") from exc
    if len(data) < 8:
        raise InputError(path, "IDX file too short for its header")
    magic = int.from_bytes(data[:4], "big")
    if magic not in IDX_MAGIC:
        raise InputError(path, f"wrong IDX magic number 0x{magic:08x} (expected 0x00000801 or 0x00000803)")
    ndim = IDX_MAGIC[magic]
    if len(data) < 4 + 4 * ndim:
        raise InputError(path, "IDX file too short for its header")
    dims = [int.from_bytes(data[4 + 4 * i: 8 + 4 * i], "big") for i in range(ndim)]
    body = np.frombuffer(data, dtype=np.uint8, offset=4 + 4 * ndim)
    if body.size != int(np.prod(dims)):
        raise InputError(path, f"IDX body has {body.size} bytes, header says {int(np.prod(dims))}")
    return body.reshape(dims)


def _find(folder: Path, stem: str) -> Path:
    for name in (stem, stem + ".gz", stem.replace("-idx", ".idx"), stem.replace("-idx", ".idx") + ".gz"):
        if (folder / name).is_file():
            return folder / name
    raise InputError(folder / stem, "MNIST IDX file not found (also tried .gz)")


def load_mnist_dir(folder: str | Path) -> dict[str, np.ndarray]:
    """The four MNIST IDX files of ``folder``: images (N, 28, 28) float32 in [0, 1], labels int64."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "MNIST folder not found")
    out = {k: read_idx(_find(folder, v)) for k, v in MNIST_FILES.items()}
    for split in ("train", "test"):
        img, lab = out[f"{split}_images"], out[f"{split}_labels"]
        if img.ndim != 3 or lab.ndim != 1 or len(img) != len(lab):
            raise InputError(folder, f"{split} images {img.shape} and labels {lab.shape} do not match")
        out[f"{split}_images"] = img.astype(np.float32) / 255.0
        out[f"{split}_labels"] = lab.astype(np.int64)
    return out


def load_embedded_digits(seed: int = 0, size: int = 32, test_fraction: float = 397 / 1797) -> dict[str, np.ndarray]:
    """scikit-learn's 1,797 8x8 digits, bilinearly upsampled to ``size`` x ``size``, [0, 1].

    Stratified split (1,400 train / 397 test by default), seeded.
    """
    from sklearn.datasets import load_digits
    from sklearn.model_selection import train_test_split

    d = load_digits()
    img = torch.from_numpy(d.images.astype(np.float32) / 16.0)[:, None]
    img = Fn.interpolate(img, size=(size, size), mode="bilinear", align_corners=False)[:, 0].numpy()
    tr, te = train_test_split(np.arange(len(img)), test_size=test_fraction, random_state=seed,
                              stratify=d.target)
    return {"train_images": img[tr], "train_labels": d.target[tr].astype(np.int64),
            "test_images": img[te], "test_labels": d.target[te].astype(np.int64)}


def plane_coords(xyz: torch.Tensor, half_width: float = 1.0) -> torch.Tensor:
    """Sphere-frame unit vectors (..., 3) -> image coords (..., 2) (``grid_sample``, [-1, 1] inside).

    Ray from ``o = (0, 2, 0)`` through ``x`` meets the plane ``y = -1`` at ``o + t (x - o)``,
    ``t = 3 / (2 - x_y)``; the image spans ``[-half_width, half_width]^2`` of that plane. Each
    ray meets the sphere twice; only the far point (``x_y < 1/2``, beyond the tangent circle
    seen from ``o``) carries the image, the near one gets coordinates outside it (value 0).
    """
    t = 3.0 / (2.0 - xyz[..., 1])
    uv = torch.stack([t * xyz[..., 0], t * xyz[..., 2]], dim=-1) / half_width
    return torch.where((xyz[..., 1] < 0.5)[..., None], uv, torch.full_like(uv, 4.0))


def project_to_sphere(images: torch.Tensor, b: int, R: torch.Tensor | None = None) -> torch.Tensor:
    """Sample (rotated) projected images on the DH grid of bandwidth ``b``.

    Args:
        images: (N, H, W) float32.
        b: DH bandwidth; the grid is (2b beta) x (2b alpha).
        R: (N, 3, 3) rotations (sphere frame) or None; the signal is ``f(R^T x)``.
    Returns:
        (N, 2b, 2b) float32 values, [beta, alpha] order.
    """
    xyz = dh_s2_grid(b)[0].float().reshape(-1, 3)  # (P, 3)
    pts = xyz.expand(images.shape[0], -1, -1)
    if R is not None:
        pts = pts @ R.float()  # row x^T R = (R^T x)^T
    grid = plane_coords(pts)[:, :, None, :]
    vals = Fn.grid_sample(images[:, None].float(), grid, mode="bilinear", padding_mode="zeros",
                          align_corners=False)
    return vals[:, 0, :, 0].reshape(-1, 2 * b, 2 * b)


def sphere_coefficients(values: torch.Tensor, L: int) -> torch.Tensor:
    """DH quadrature: grid values (N, 2b, 2b) -> real SH coefficients (N, (L+1)^2) float32."""
    b = values.shape[-1] // 2
    xyz, w, _ = dh_s2_grid(b)
    WY = (w.reshape(-1, 1) * s2_sh(L, xyz.reshape(-1, 3))).float()
    return values.reshape(values.shape[0], -1) @ WY


def random_rotations(n: int, seed: int) -> torch.Tensor:
    """(n, 3, 3) float32 Haar-uniform rotations, reproducible from ``seed``."""
    from scipy.spatial.transform import Rotation

    return torch.from_numpy(Rotation.random(n, random_state=seed).as_matrix()).float()


__all__ = ["read_idx", "load_mnist_dir", "load_embedded_digits", "project_to_sphere",
           "sphere_coefficients", "random_rotations", "plane_coords"]
