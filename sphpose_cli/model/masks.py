"""Object masks from the segmentation (inference): its connected components (optionally those
voting for one centre joined), per class the largest, optionally trimmed to the pixels whose
depth agrees with the object."""

from __future__ import annotations

import numpy as np
import torch
from scipy import ndimage


def depth_consistent_mask(mask: np.ndarray, depth_m: np.ndarray, band_m: float, min_px: int) -> np.ndarray:
    """Drop predicted-mask pixels whose depth is off the object: farther than ``band_m`` from
    the mask's median valid depth (a mask bleeding onto the table or a neighbour).

    Args:
        mask: (H, W) bool; depth_m: (H, W) metres, 0 = invalid (kept: no evidence against it);
        band_m: metres (the network passes a multiple of the object's diameter); min_px: if
            fewer pixels would survive, the mask is returned unchanged.
    Returns:
        (H, W) bool, a subset of ``mask``.
    """
    d = depth_m[mask]
    valid = d > 0
    if valid.sum() < min_px:
        return mask
    med = np.median(d[valid])
    keep = mask & ((depth_m <= 0) | (np.abs(depth_m - med) <= band_m))
    return keep if keep.sum() >= min_px else mask


def components_from_logits(logits: torch.Tensor, min_px: int, offsets: torch.Tensor | None = None,
                           merge: float = 0.0) -> list[list[tuple[int, np.ndarray, np.ndarray]]]:
    """Every connected component (4-connected) of every object class's argmax region; with
    ``offsets`` and ``merge`` > 0, those voting for one centre joined (:func:`merge_by_centre`).

    Args:
        logits: (B, J+1, H, W) segmentation logits (class 0 = background); min_px: smaller
            components are dropped; offsets: (B, 2, H, W) image widths (the segmentation's
            ``offsets``) or None; merge: ``seg.merge_centre``.
    Returns:
        per image a list of ``(cls, mask (H, W) bool, p_seg (J,) float)``, largest first:
        the component's argmax class (1-based) and its mean probability of each object class.
    """
    prob = logits.softmax(dim=1)
    label = prob.argmax(dim=1).cpu().numpy()
    prob_np = prob.cpu().numpy()
    out = []
    for b in range(label.shape[0]):
        cands = []
        for c in np.unique(label[b]):
            if c == 0:
                continue
            comp, n = ndimage.label(label[b] == c)
            sizes = np.bincount(comp.ravel(), minlength=n + 1)
            for k in range(1, n + 1):
                if sizes[k] >= max(min_px, 1):
                    m = comp == k
                    cands.append((int(c), m, prob_np[b][1:][:, m].mean(axis=1)))
        cands.sort(key=lambda x: -int(x[1].sum()))
        if offsets is not None and merge > 0:
            cands = merge_by_centre(cands, offsets[b].detach().cpu().numpy(), merge)
        out.append(cands)
    return out


def voted_centre(mask: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(2,) pixels: the per-coordinate median over ``mask``'s pixels of their votes ``(u + W du, v + W dv)``
    (``offsets`` (2, H, W) in image widths, the segmentation's ``offsets``; u = column, v = row)."""
    v, u = np.nonzero(mask)
    W = offsets.shape[-1]
    return np.array([np.median(u + W * offsets[0][v, u]), np.median(v + W * offsets[1][v, u])])


def merge_by_centre(cands: list[tuple[int, np.ndarray, np.ndarray]], offsets: np.ndarray,
                    frac: float) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """Join the candidate components that vote for one object's centre (``seg.merge_centre``; ours, issue #13).

    Without depth the segmentation splits an object between classes of its colour (the yellow print
    box's pieces called the drill): each piece is a component of its own, a fragment of the object.
    From the largest down, a component joins the group whose anchor (the group's largest
    component) votes the nearest centre (:func:`voted_centre`), if that is within ``frac`` × the
    anchor's box side (the larger of its box's width and height, pixels); else it anchors a
    group of its own. A group's mask is its members' union, its ``p_seg`` their pixel-weighted mean
    and its class the argmax of that.

    Args:
        cands: one image's ``(cls, mask (H, W) bool, p_seg (J,))``, largest first
            (:func:`components_from_logits`); offsets: (2, H, W) image widths; frac: ≥ 0.
    Returns:
        the groups in the same format, largest first.
    """
    groups: list[dict] = []
    for c, m, p in cands:
        centre = voted_centre(m, offsets)
        best, best_d = None, np.inf
        for g in groups:
            d = float(np.linalg.norm(centre - g["centre"]))
            if d <= frac * g["side"] and d < best_d:
                best, best_d = g, d
        if best is None:
            rows, cols = np.nonzero(m)
            side = float(max(rows.max() - rows.min(), cols.max() - cols.min()) + 1)
            groups.append(dict(centre=centre, side=side, mask=m.copy(), wsum=p * m.sum()))
        else:
            best["mask"] |= m
            best["wsum"] = best["wsum"] + p * m.sum()
    out = [(int(np.argmax(g["wsum"])) + 1, g["mask"], g["wsum"] / g["mask"].sum()) for g in groups]
    out.sort(key=lambda x: -int(x[1].sum()))
    return out


def masks_from_logits(logits: torch.Tensor, min_px: int, offsets: torch.Tensor | None = None,
                      merge: float = 0.0) -> list[list[tuple[int, np.ndarray, float]]]:
    """Object masks from segmentation logits: per class its largest connected component (the paper's rule).

    Args:
        logits: (B, N+1, H, W). min_px: components smaller than this are dropped. offsets, merge:
            as :func:`components_from_logits`.
    Returns:
        per image a list of ``(cls, mask (H, W) bool, score)`` by class, score = mean class
        probability over the mask.
    """
    out = []
    for cands in components_from_logits(logits, min_px, offsets, merge):
        best: dict[int, tuple[int, np.ndarray, float]] = {}
        for c, m, p_seg in cands:                      # largest first
            best.setdefault(c, (c, m, float(p_seg[c - 1])))
        out.append([best[c] for c in sorted(best)])
    return out


def predicted_masks(logits: torch.Tensor, min_px: int, depth_m: np.ndarray | None = None,
                    band_m: dict[int, float] | None = None, offsets: torch.Tensor | None = None,
                    merge: float = 0.0) -> list[list[tuple[int, np.ndarray, float]]]:
    """The detections of a batch: :func:`masks_from_logits`, then (with ``depth_m`` and
    ``band_m``) :func:`depth_consistent_mask` per mask; masks left empty are dropped.

    Args:
        logits: (B, N+1, H, W). min_px: smallest mask, pixels. depth_m: (B, H, W) metres or None.
        band_m: class index → depth band, metres, or None (no depth trimming). offsets, merge: as
            :func:`components_from_logits`.
    Returns:
        per image a list of ``(cls, mask (H, W) bool, score)``.
    """
    per_img = masks_from_logits(logits, min_px, offsets, merge)
    if depth_m is None or band_m is None:
        return per_img
    per_img = [[(c, depth_consistent_mask(mk, depth_m[b], band_m[c], min_px), s) for c, mk, s in lst]
               for b, lst in enumerate(per_img)]
    return [[(c, mk, s) for c, mk, s in lst if mk.any()] for lst in per_img]


def foreground(logits: torch.Tensor, objs: list[dict]) -> np.ndarray:
    """(B, H, W) bool: the pixels the segmentation labels as any object (argmax not the
    background), with the masks of the detections ``objs`` (dicts: b, mask (H, W) bool) added.

    Args:
        logits: (B, C, H, W) the segmentation's logits at the image's size (class 0: background).
    """
    fg = (logits.argmax(1) != 0).cpu().numpy()
    for o in objs:
        fg[o["b"]] |= np.asarray(o["mask"], bool)
    return fg


def silhouette_foreground(logits: torch.Tensor, objs: list[dict], m, use_depth: bool) -> np.ndarray | None:
    """:func:`foreground` where a silhouette fit reads it (its possible occluders), else None: without depth
    with ``model.rgb_translation=silhouette``, with depth with ``model.mask_shift`` (``m``: the model config)."""
    need = m.mask_shift > 0 if use_depth else m.rgb_translation == "silhouette"
    return foreground(logits, objs) if need else None


def as_bool_mask(mask) -> np.ndarray:
    """A mask (tensor or array-like, (H, W)) as a numpy bool array."""
    return mask.detach().cpu().numpy().astype(bool) if isinstance(mask, torch.Tensor) else np.asarray(mask, bool)
