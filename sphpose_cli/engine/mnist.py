"""The rotated-MNIST experiment (paper Table "MNIST"): flat CNN vs spherical learning.

Train/test on non-rotated (NR) and rotated (R) digits projected onto the sphere; columns
NR/NR, R/R, NR/R. The spherical model is one S2 and one SO(3) correlation, max-pooled over the
SO(3) grid (the paper's choice, not s2cnn's integration), BatchNorm and a linear classifier.
:func:`run_mnist` writes ``table_mnist.csv`` and ``table_mnist.md`` into the output folder.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from sphpose_cli.config import MnistConfig
from sphpose_cli.model.sphere import digits
from sphpose_cli.model.sphere.fourier import SO3Fourier
from sphpose_cli.model.sphere.layers import S2Conv, SO3Act, SO3Conv

PAPER = {"flat": (0.98, 0.17, 0.10), "spherical": (0.97, 0.93, 0.90)}
Progress = Callable[[str, int, int], None]


class FlatCNN(nn.Module):
    """Planar baseline on the (2b x 2b) equirectangular image: two 5x5 convs, two FCs."""

    def __init__(self, size: int):
        super().__init__()
        self.features = nn.Sequential(nn.Conv2d(1, 32, 5, padding=2), nn.ReLU(), nn.MaxPool2d(2),
                                      nn.Conv2d(32, 64, 5, padding=2), nn.ReLU(), nn.MaxPool2d(2))
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(64 * (size // 4) ** 2, 128), nn.ReLU(), nn.Linear(128, 10))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, 2b, 2b) -> logits (B, 10)."""
        return self.fc(self.features(x[:, None]))


class SphericalClassifier(nn.Module):
    """S2 conv -> grid ReLU -> SO(3) conv -> max over the SO(3) grid -> BatchNorm -> linear.

    Args: L bandwidth; channels; ``act_grid`` / ``pool_grid`` SO(3) grid sizes per Euler angle
    of the ReLU (default 3L) and of the max-pool (default: the ReLU's grid; a max over a grid is
    only approximately invariant, which is all the paper's max-pooling claims).
    """

    def __init__(self, L: int, s2_channels: int, so3_channels: int, act_grid: int = 0, pool_grid: int = 0):
        super().__init__()
        self.s2 = S2Conv(1, s2_channels, L)
        self.act = SO3Act(L, act_grid or max(3 * L, 2 * L + 2), "relu")
        self.so3 = SO3Conv(s2_channels, so3_channels, L)
        self.grid = self.act.grid if not pool_grid else SO3Fourier(L, pool_grid, pool_grid, pool_grid)
        self.bn = nn.BatchNorm1d(so3_channels)
        self.fc = nn.Linear(so3_channels, 10)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        """f: (B, (L+1)^2) S2 coefficients -> logits (B, 10)."""
        F = self.so3(self.act(self.s2(f[:, None])))
        pooled = self.grid.to_grid(F).flatten(2).amax(dim=2)  # max-pool over SO(3)
        return self.fc(self.bn(pooled))


def _load(data: str | Path | None, cfg: MnistConfig) -> dict[str, np.ndarray]:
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


def _train(model: nn.Module, x: torch.Tensor, y: torch.Tensor, epochs: int, lr: float, batch: int,
           seed: int, tick: Callable[[], None]) -> nn.Module:
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    model.train()
    for _ in range(epochs):
        for idx in torch.randperm(len(y), generator=gen).split(batch):
            if len(idx) < 2:  # BatchNorm needs two samples
                continue
            loss = nn.functional.cross_entropy(model(x[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            tick()
    return model


@torch.no_grad()
def accuracy(model: nn.Module, x: torch.Tensor, y: torch.Tensor, batch: int = 128) -> float:
    """Fraction of correctly classified samples, in [0, 1]."""
    model.eval()
    pred = torch.cat([model(x[i:i + batch]).argmax(1) for i in range(0, len(y), batch)])
    return float((pred == y).float().mean())


def run_mnist(out_dir: str | Path, cfg: MnistConfig, data: str | Path | None = None,
              progress: Progress | None = None, command: str | None = None) -> dict[str, dict[str, float]]:
    """Run the experiment and write ``table_mnist.csv`` / ``table_mnist.md`` into ``out_dir``.

    ``progress(what, done, total)`` is called after every step; ``command`` (the command line)
    goes into the Markdown footer.

    Returns ``{"flat": {"nr_nr", "r_r", "nr_r"}, "spherical": {...}}`` accuracies in [0, 1].
    """
    t0 = time.time()
    torch.manual_seed(cfg.seed)
    d = _load(data, cfg)
    say = progress or (lambda *a: None)
    say("projecting digits onto the sphere", 0, 1)
    ytr, yte = torch.from_numpy(d["train_labels"]), torch.from_numpy(d["test_labels"])
    tr_nr = make_inputs(d["train_images"], cfg, None)
    tr_r = make_inputs(d["train_images"], cfg, cfg.seed + 1)
    te_nr = make_inputs(d["test_images"], cfg, None)
    te_r = make_inputs(d["test_images"], cfg, cfg.seed + 2)
    steps_per_epoch = -(-len(ytr) // cfg.batch)
    total = 2 * steps_per_epoch * (cfg.flat_epochs + cfg.sphere_epochs)
    done = [0]

    def tick() -> None:
        done[0] += 1
        say("training", done[0], total)

    results: dict[str, dict[str, float]] = {}
    for name in ("flat", "spherical"):
        acc = {}
        for train_set, tests in (("nr", (("nr_nr", te_nr), ("nr_r", te_r))), ("r", (("r_r", te_r),))):
            torch.manual_seed(cfg.seed)
            if name == "flat":
                model, epochs, lr = FlatCNN(2 * cfg.flat_bandwidth), cfg.flat_epochs, cfg.flat_lr
            else:
                model = SphericalClassifier(cfg.lmax, cfg.s2_channels, cfg.so3_channels, cfg.act_grid,
                                            cfg.pool_grid)
                epochs, lr = cfg.sphere_epochs, cfg.sphere_lr
            x = (tr_nr if train_set == "nr" else tr_r)[name]
            _train(model, x, ytr, epochs, lr, cfg.batch, cfg.seed, tick)
            for col, te in tests:
                acc[col] = accuracy(model, te[name], yte)
        results[name] = {k: acc[k] for k in ("nr_nr", "r_r", "nr_r")}
    write_tables(out_dir, results, cfg, data, time.time() - t0, len(ytr), len(yte), command)
    return results


def write_tables(out_dir: str | Path, results: dict, cfg: MnistConfig, data, seconds: float,
                 n_train: int, n_test: int, command: str | None = None) -> None:
    """``table_mnist.csv`` (model,nr_nr,r_r,nr_r) and ``table_mnist.md`` (with the paper's)."""
    from sphpose_cli.utils.atomic import staged_into

    csv = ["model,nr_nr,r_r,nr_r"] + [f"{m},{r['nr_nr']:.4f},{r['r_r']:.4f},{r['nr_r']:.4f}"
                                      for m, r in results.items()]
    md = ["# Rotated MNIST (paper Table \"MNIST\")", "",
          "| model | NR/NR ours | NR/NR paper | R/R ours | R/R paper | NR/R ours | NR/R paper |",
          "|---|---|---|---|---|---|---|"]
    for m, r in results.items():
        p = PAPER[m]
        md.append(f"| {m} | {r['nr_nr']:.3f} | {p[0]:.2f} | {r['r_r']:.3f} | {p[1]:.2f} | "
                  f"{r['nr_r']:.3f} | {p[2]:.2f} |")
    source = f"MNIST IDX files in `{data}`" if data else "scikit-learn `load_digits` (8x8 upsampled to 32x32)"
    md += ["", f"Data: {source}; {n_train} train / {n_test} test images.",
           f"Profile `{cfg.profile}`, seed {cfg.seed}, lmax {cfg.lmax}, epochs flat {cfg.flat_epochs} / "
           f"spherical {cfg.sphere_epochs}; time {seconds:.1f} s.", ""]
    if command:
        md += [f"Command: `{command}`", ""]
    md += [f"Config: `{asdict(cfg)}`"]
    with staged_into(out_dir) as stage:
        (Path(stage) / "table_mnist.csv").write_text("\n".join(csv) + "\n", encoding="utf-8")
        (Path(stage) / "table_mnist.md").write_text("\n".join(md) + "\n", encoding="utf-8")
