"""The segmentation losses: per-pixel cross-entropy (the paper's), optionally plus a soft Dice term, and
(``seg.centre_offsets``; ours) the L1 loss of each object pixel's vote for its object's centre."""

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


def bootstrapped_ce(logits: torch.Tensor, label: torch.Tensor, top_k: float = 1.0) -> torch.Tensor:
    """The mean per-pixel cross-entropy over the ``top_k`` fraction of the batch's pixels with the largest one.

    Panoptic-DeepLab's (detectron2's ``DeepLabCE``) hard-pixel mining: the pixels the network already
    gets right stop diluting the gradient of those it gets wrong. ``top_k = 1`` is the plain mean (the paper's).

    Args:
        logits: (B, C, H, W) float; label: (B, H, W) int64 in [0, C). top_k: in (0, 1].
    Returns:
        () float tensor, nats: the mean of the ``max(1, round(top_k · B·H·W))`` largest pixel losses.
    """
    if top_k >= 1.0:
        return F.cross_entropy(logits, label)
    pix = F.cross_entropy(logits, label, reduction="none").flatten()
    k = max(1, int(round(top_k * pix.numel())))
    return pix.topk(k, sorted=False).values.mean()


def seg_loss(logits: torch.Tensor, label: torch.Tensor, w_dice: float = 0.0, top_k: float = 1.0) -> torch.Tensor:
    """Cross-entropy (over the ``top_k`` hardest pixels, ``loss.seg_topk``) + ``w_dice`` ×
    :func:`soft_dice_loss` (``loss.seg_dice``).

    Args:
        logits: (B, C, H, W); label: (B, H, W) int64. w_dice: ≥ 0 (0: CE only, the paper's).
        top_k: in (0, 1] (1: every pixel, the paper's); :func:`bootstrapped_ce`.
    Returns:
        () float tensor, nats (+ the Dice term).
    """
    loss = bootstrapped_ce(logits, label, top_k)
    if w_dice > 0:
        loss = loss + w_dice * soft_dice_loss(logits, label)
    return loss


def centre_offset_targets(instances: list[list[dict]], K: torch.Tensor, H: int, W: int
                          ) -> tuple[torch.Tensor, torch.Tensor]:
    """Per pixel, the 2D offset to the projected centre of the object it shows (``seg.centre_offsets``).

    The centre of instance ``t_m2c`` projects to ``(u_c, v_c) = (K t)[:2] / (K t)[2]`` (pixels,
    integer coordinates at pixel centres: column j is u = j); the target of a pixel (row i,
    column j) of its visible mask is ``((u_c − j) / W, (v_c − i) / W)``, in image widths. Later
    instances of a frame overwrite earlier ones where masks overlap (the loader's masks do not).

    Args:
        instances: per image a list of dicts with ``mask`` (H, W) bool and ``t_m2c`` (3,) metres
            (the loader's); K: (B, 3, 3) pixels; H, W: the image size.
    Returns:
        ``target`` (B, 2, H, W) float32, image widths, and ``valid`` (B, H, W) bool: the pixels
        of an instance.
    """
    B = len(instances)
    target = torch.zeros(B, 2, H, W)
    valid = torch.zeros(B, H, W, dtype=torch.bool)
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float32), torch.arange(W, dtype=torch.float32), indexing="ij")
    for b, lst in enumerate(instances):
        Kb = torch.as_tensor(K[b], dtype=torch.float32).cpu()
        for inst in lst:
            m = torch.as_tensor(inst["mask"]).bool().cpu()
            if not bool(m.any()):
                continue
            p = Kb @ torch.as_tensor(inst["t_m2c"], dtype=torch.float32).cpu()
            uc, vc = p[0] / p[2], p[1] / p[2]
            target[b, 0][m] = (uc - u[m]) / W
            target[b, 1][m] = (vc - v[m]) / W
            valid[b] |= m
    return target, valid


def offset_loss(offsets: torch.Tensor, instances: list[list[dict]], K: torch.Tensor) -> torch.Tensor:
    """L1 error of the centre offsets over the objects' pixels (Panoptic-DeepLab's offset loss).

    Args:
        offsets: (B, 2, H, W) image widths (the segmentation's ``offsets``); instances, K: as
            :func:`centre_offset_targets`.
    Returns:
        () float tensor, image widths: the mean over the valid pixels of |du| + |dv|; 0 (with
        a gradient path) when no pixel shows an object.
    """
    B, _, H, W = offsets.shape
    target, valid = centre_offset_targets(instances, K, H, W)
    target, valid = target.to(offsets.device, offsets.dtype), valid.to(offsets.device)
    if not bool(valid.any()):
        return offsets.sum() * 0.0
    err = (offsets - target).abs().sum(1)
    return err[valid].mean()


def seg_losses(seg_out: dict, batch: dict, n: int, w) -> dict:
    """The segmentation's loss terms for the first ``n`` frames of a loader ``batch``:
    ``loss_seg`` (:func:`seg_loss` with ``w.seg_dice`` and ``w.seg_topk``) and, when the network votes centres
    (``seg_out["offsets"]``), ``loss_offset`` (:func:`offset_loss`)."""
    logits = seg_out["logits"]
    out = {"loss_seg": seg_loss(logits, batch["label"][:n].to(logits.device), w.seg_dice, w.seg_topk)}
    if seg_out.get("offsets") is not None:
        out["loss_offset"] = offset_loss(seg_out["offsets"], batch["instances"][:n], batch["K"][:n])
    return out
