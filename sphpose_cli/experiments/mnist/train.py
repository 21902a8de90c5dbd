"""Training and scoring one classifier: Adam on cross-entropy, accuracy in [0, 1]."""

from __future__ import annotations

from typing import Callable

import torch
from torch import nn


SCHEDULES = ("constant", "onecycle")


def train_classifier(model: nn.Module, x: torch.Tensor, y: torch.Tensor, epochs: int, lr: float, batch: int,
                     seed: int, tick: Callable[[], None], schedule: str = "constant") -> nn.Module:
    """Adam on cross-entropy over ``epochs`` shuffled passes of batches of ``batch``.

    Args:
        x: (N, ...) inputs; y: (N,) int64 labels. ``schedule``: ``constant`` lr, or ``onecycle``
        (torch's OneCycleLR: 30 % warm-up to ``lr``, cosine to ~0; the spherical model trains at
        a 3x higher peak than its constant lr with it). ``tick()`` after every step.
    """
    if schedule not in SCHEDULES:
        raise ValueError(f"unknown schedule {schedule!r}; expected one of {SCHEDULES}")
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    steps = epochs * sum(1 for i in range(0, len(y), batch) if len(y) - i >= 2)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=steps) if schedule == "onecycle" and steps else None
    model.train()
    for _ in range(epochs):
        for idx in torch.randperm(len(y), generator=gen).split(batch):
            if len(idx) < 2:  # BatchNorm needs two samples
                continue
            loss = nn.functional.cross_entropy(model(x[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            if sched is not None:
                sched.step()
            tick()
    return model


@torch.no_grad()
def accuracy(model: nn.Module, x: torch.Tensor, y: torch.Tensor, batch: int = 128) -> float:
    """Fraction of correctly classified samples, in [0, 1]."""
    model.eval()
    pred = torch.cat([model(x[i:i + batch]).argmax(1) for i in range(0, len(y), batch)])
    return float((pred == y).float().mean())
