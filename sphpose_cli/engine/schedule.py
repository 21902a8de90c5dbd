"""The training learning-rate schedule: linear warm-up, then cosine to 5 % (or constant)."""

from __future__ import annotations

import math


def lr_factor(step: int, total: int, warmup: int, schedule: str = "cosine") -> float:
    """Learning-rate multiplier: linear warm-up over ``warmup`` steps, then cosine to 5 %
    (``schedule="cosine"``) or 1 (``"constant"``).

    ``lr_factor(0) = 1/warmup``, ``lr_factor(warmup - 1) = 1``, ``lr_factor(total) = 0.05``.
    """
    if warmup > 0 and step < warmup:
        return (step + 1) / warmup
    if schedule == "constant":
        return 1.0
    span = max(total - warmup, 1)
    p = min(max(step - warmup, 0) / span, 1.0)
    return 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * p))
