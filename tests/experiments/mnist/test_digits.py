"""Rotated-MNIST data: IDX reader (plain and .gz, bad magic, truncation), sphere projection."""

from __future__ import annotations

import gzip
import struct

import numpy as np
import pytest
import torch
from e3nn import o3

from sphpose_cli.errors import InputError
from sphpose_cli.experiments.mnist import digits
from sphpose_cli.model.sphere.layers import rotate_s2


def write_idx(path, arr: np.ndarray, magic: int | None = None, gz: bool = False) -> None:
    """Tiny IDX writer: big-endian magic (0x0801 labels / 0x0803 images), dims, uint8 body."""
    magic = magic if magic is not None else (0x0801 if arr.ndim == 1 else 0x0803)
    data = struct.pack(">I", magic) + b"".join(struct.pack(">I", d) for d in arr.shape) + arr.astype(np.uint8).tobytes()
    (gzip.open if gz else open)(path, "wb").write(data)


def write_mnist(folder, n=6, gz=False):
    rng = np.random.default_rng(0)
    sfx = ".gz" if gz else ""
    for split, m in (("train", n), ("t10k", n // 2)):
        write_idx(folder / f"{split}-images-idx3-ubyte{sfx}", rng.integers(0, 256, (m, 28, 28)), gz=gz)
        write_idx(folder / f"{split}-labels-idx1-ubyte{sfx}", rng.integers(0, 10, m), gz=gz)


@pytest.mark.parametrize("gz", [False, True])
def test_read_idx_round_trip(tmp_path, gz):
    arr = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
    p = tmp_path / ("x.gz" if gz else "x")
    write_idx(p, arr, gz=gz)
    assert np.array_equal(digits.read_idx(p), arr)


def test_read_idx_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        digits.read_idx(tmp_path / "missing")
    write_idx(tmp_path / "bad", np.zeros((2, 2, 2)), magic=0x0802)
    with pytest.raises(InputError, match="magic"):
        digits.read_idx(tmp_path / "bad")
    (tmp_path / "short").write_bytes(struct.pack(">III", 0x0803, 5, 28))
    with pytest.raises(InputError, match="short"):
        digits.read_idx(tmp_path / "short")
    (tmp_path / "trunc").write_bytes(struct.pack(">II", 0x0801, 5) + b"\x01\x02")
    with pytest.raises(InputError, match="body"):
        digits.read_idx(tmp_path / "trunc")


def test_load_mnist_dir(tmp_path):
    write_mnist(tmp_path, gz=True)
    d = digits.load_mnist_dir(tmp_path)
    assert d["train_images"].shape == (6, 28, 28) and d["test_labels"].shape == (3,)
    assert d["train_images"].max() <= 1.0
    (tmp_path / "t10k-labels-idx1-ubyte.gz").unlink()
    with pytest.raises(InputError, match="t10k-labels"):
        digits.load_mnist_dir(tmp_path)


def test_embedded_digits_split_is_stratified_and_upsampled():
    d = digits.load_embedded_digits(seed=0)
    assert d["train_images"].shape == (1400, 32, 32) and len(d["test_labels"]) == 397
    assert set(np.unique(d["test_labels"])) == set(range(10))


def test_projection_puts_image_centre_at_south_pole():
    img = torch.zeros(1, 32, 32)
    img[0, 14:18, 14:18] = 1.0
    vals = digits.project_to_sphere(img, b=16)  # [beta, alpha]
    assert vals[0, -1].mean() > 0.9 and vals[0, :8].abs().max() == 0  # south lit, north dark


def test_rotated_projection_matches_wigner_rotation_of_coefficients():
    L = 4
    img = torch.from_numpy(digits.load_embedded_digits()["train_images"][:2])
    Q = o3.rand_matrix()
    f = digits.sphere_coefficients(digits.project_to_sphere(img, 32), L)
    f_rot = digits.sphere_coefficients(digits.project_to_sphere(img, 32, Q.expand(2, 3, 3)), L)
    # band-limiting after rotating vs rotating the band-limited coefficients: equal up to
    # the quadrature's aliasing of the (not band-limited) projected image
    rel = (f_rot - rotate_s2(f, Q, L)).norm() / f.norm()
    assert rel < 0.05
