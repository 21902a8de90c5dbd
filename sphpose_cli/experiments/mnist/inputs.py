"""The experiment's inputs: the digit sets (subsampled per profile) projected onto the sphere."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from sphpose_cli.experiments.mnist import digits
from sphpose_cli.experiments.mnist.config import MnistConfig


def load_digits(data: str | Path | None, cfg: MnistConfig) -> dict[str, np.ndarray]:
    d = digits.load_mnist_dir(data) if data else digits.load_embedded_digits(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    for split, n in (("train", cfg.n_train), ("test", cfg.n_test)):
        if n and n < len(d[f"{split}_labels"]):
            keep = np.sort(rng.choice(len(d[f"{split}_labels"]), n, replace=False))
            d[f"{split}_images"], d[f"{split}_labels"] = d[f"{split}_images"][keep], d[f"{split}_labels"][keep]
    return d


def make_inputs(images: np.ndarray, cfg: MnistConfig, rotate_seed: int | None) -> dict[str, torch.Tensor]:
    """Flat (N, 2b, 2b) and spherical (N, (L+1)^2) inputs, rotated by one random R per image."""
    img = torch.from_numpy(np.ascontiguousarray(images)).float()
    R = digits.random_rotations(len(img), rotate_seed) if rotate_seed is not None else None
    out = {"flat": [], "spherical": []}
    for i in range(0, len(img), 256):  # bounded memory
        Ri = None if R is None else R[i:i + 256]
        out["flat"].append(digits.project_to_sphere(img[i:i + 256], cfg.flat_bandwidth, Ri))
        fine = digits.project_to_sphere(img[i:i + 256], cfg.coeff_bandwidth, Ri)
        out["spherical"].append(digits.sphere_coefficients(fine, cfg.lmax))
    return {k: torch.cat(v) for k, v in out.items()}
