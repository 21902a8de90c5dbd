"""The segmentation loss: per-pixel cross-entropy (the paper's), optionally plus a soft Dice term."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def soft_dice_loss(logits: torch.Tensor, label: torch.Tensor, eps: float = 1.0) -> torch.Tensor:
    """1 − soft Dice, averaged over the object classes present in the batch.

    Dice_c = (2 Σ p_c y_c + eps) / (Σ p_c + Σ y_c + eps) over all pixels of the batch, with
    p = softmax(logits) and y the one-hot label; class 0 (background) is left out, and so is
    every class absent from ``label`` (its Dice would only push its probability down, which the
    CE already does).

    Args:
        logits: (B, C, H, W) float; label: (B, H, W) int64 in [0, C).
    Returns:
        () float tensor in [0, 1]; 0 when no object class is present.
    """
    C = logits.shape[1]
    p = logits.softmax(dim=1)
    y = F.one_hot(label, C).permute(0, 3, 1, 2).to(p.dtype)
    inter = (p * y).sum(dim=(0, 2, 3))
    size_p, size_y = p.sum(dim=(0, 2, 3)), y.sum(dim=(0, 2, 3))
    present = size_y[1:] > 0
    if not bool(present.any()):
        return logits.sum() * 0.0
    dice = (2 * inter[1:] + eps) / (size_p[1:] + size_y[1:] + eps)
    return 1.0 - dice[present].mean()


def seg_loss(logits: torch.Tensor, label: torch.Tensor, w_dice: float = 0.0) -> torch.Tensor:
    """Cross-entropy + ``w_dice`` × :func:`soft_dice_loss` (``loss.seg_dice``).

    Args:
        logits: (B, C, H, W); label: (B, H, W) int64. w_dice: ≥ 0 (0: CE only, the paper's).
    Returns:
        () float tensor, nats (+ the Dice term).
    """
    loss = F.cross_entropy(logits, label)
    if w_dice > 0:
        loss = loss + w_dice * soft_dice_loss(logits, label)
    return loss
