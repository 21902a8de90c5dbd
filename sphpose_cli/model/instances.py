"""The objects of an image at inference: masks from the segmentation, and (``model.crop_classify``;
ours, issue #13) which object each of them is, asked of the object CNN.

At 160 × 120 the segmentation CNN tells objects apart mostly by colour: the mini set's red foam
brick and red mug, or its yellow print box and yellow drill, swap labels whole (docs/network.md,
"Which object a mask is"). The zoom-in crop of the component shows its shape at 64², so the
object CNN gets a class head (:class:`CropClassifier`, trained on the GT crops with a CE,
``loss.w_cls``), and at inference:

1. candidates: every connected component of every class's argmax region with at least
   ``model.min_mask_px`` pixels (:func:`components_from_logits`; the paper's rule keeps only
   each class's largest); with ``seg.centre_offsets`` and ``seg.merge_centre``, the components
   that vote for one centre joined;
   with ``model.mask_refiner``, each completed in a crop of its own and those that are one object
   joined (``model/mask_refine.py``);
2. each candidate's crop through the object CNN and the class head: ``p_crop`` (n, J);
3. one instance per class (the datasets' single-instance convention): the Hungarian assignment
   of candidates to classes (or to none) by ``log p_crop + model.class_seg_weight · log p_seg``
   (``p_seg``: the candidate's mean segmentation probability of each class), relative to the
   candidate's best class and weighted by its pixels (:func:`assign_classes`);
4. with ``model.class_challenge``, a class whose holder the head is unsure of goes to an unassigned
   candidate it is sure of (:func:`challenge_classes`).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn
from scipy.optimize import linear_sum_assignment

from sphpose_cli.model.mask_refine import completed_components
from sphpose_cli.model.masks import as_bool_mask, components_from_logits, depth_consistent_mask, predicted_masks

#: a candidate is given a class only if that class's likelihood is at least this fraction of its
#: best class's (below it the assignment would merely fill an unclaimed class with a fragment)
MIN_LIKELIHOOD_RATIO = 0.05
_LOG_FLOOR = 1e-6


class CropClassifier(nn.Module):
    """Which object a zoom-in crop shows, from the object CNN's stride-4 map.

    ``forward(crop (N, C + 1, S, S)) -> (N, J)`` logits over the J objects (class index − 1):
    ``crop`` is the rotation head's input (the map ⊕ the crop's mask in its last channel); the
    map's mean over the mask and its maximum over the crop, through a 2-layer MLP.

    Args:
        c_in: C + 1, the crop's channels; n_obj: J; hidden: the MLP's width.
    """

    def __init__(self, c_in: int, n_obj: int, hidden: int = 64):
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(2 * (c_in - 1), hidden), nn.ReLU(inplace=True), nn.Linear(hidden, n_obj))

    def forward(self, crop: torch.Tensor) -> torch.Tensor:
        f, m = crop[:, :-1], crop[:, -1:]
        w = m / m.sum((2, 3), keepdim=True).clamp_min(1e-6)
        return self.mlp(torch.cat([(f * w).sum((2, 3)), f.amax((2, 3))], 1))


def assign_classes(p_crop: np.ndarray, p_seg: np.ndarray, seg_weight: float,
                   sizes: np.ndarray | None = None) -> list[tuple[int, int, float]]:
    """Candidates to classes, one candidate per class at most, a candidate possibly to none.

    Each candidate's score for class c is ``s = log p_crop + seg_weight · log p_seg``, taken
    relative to its best class and weighted by its size: every pixel of a component casts the
    component's log-likelihood ratio, so a 40-pixel fragment cannot take a class from the
    2,000-pixel object it broke off. Leaving a candidate unassigned scores
    ``size · log MIN_LIKELIHOOD_RATIO`` (a class whose likelihood is below that ratio of the
    candidate's best is never given). The assignment maximising the total is the Hungarian
    one over the classes plus one "none" column per candidate.

    Args:
        p_crop: (n, J) the class head's probabilities; p_seg: (n, J) the segmentation's mean
            probabilities (each row need not sum to 1: the background takes the rest);
            seg_weight: w ≥ 0; sizes: (n,) pixels (None: all equal).
    Returns:
        ``(candidate index, cls (1-based), posterior)`` for the assigned candidates, by index;
        posterior: the softmax of ``s`` over the classes at the assigned one.
    """
    n, J = p_crop.shape
    if n == 0:
        return []
    score = np.log(np.maximum(p_crop, _LOG_FLOOR)) + seg_weight * np.log(np.maximum(p_seg, _LOG_FLOOR))
    rel = score - score.max(1, keepdims=True)
    post = np.exp(rel) / np.exp(rel).sum(1, keepdims=True)
    w = np.ones(n) if sizes is None else np.asarray(sizes, float)
    none = np.repeat(w[:, None] * np.log(MIN_LIKELIHOOD_RATIO), n, axis=1)
    gain = np.concatenate([w[:, None] * rel, none], axis=1)
    rows, cols = linear_sum_assignment(-gain)
    return sorted((int(k), int(j) + 1, float(post[k, j])) for k, j in zip(rows, cols) if j < J)


#: a candidate the class head is this sure of takes its class from a holder less sure of it (``model.class_challenge``)
SURE = 0.9
#: ... if it has at least this fraction of the holder's pixels (a small fragment never does)
CHALLENGE_SIZE = 0.5


def challenge_classes(assigned: list[tuple[int, int, float]], p_crop: np.ndarray,
                      sizes: np.ndarray) -> list[tuple[int, int, float]]:
    """``model.class_challenge`` (ours, issue #13): each class held by a candidate the class head is less than
    :data:`SURE` of goes to the unassigned candidate it is surest of, if that one is at least :data:`SURE` of it
    and has :data:`CHALLENGE_SIZE` of the holder's pixels or more; the holder is then left out. (The segmentation
    can call a red mug's body "foam brick" and the class head, shown it without the handle, half agree: the
    larger piece took the class from the real brick, of which the head was sure.)

    Args:
        assigned: :func:`assign_classes`'s ``(candidate, cls (1-based), posterior)``; p_crop: (n, J);
            sizes: (n,) pixels.
    Returns:
        the assignment, by candidate index; a challenger's posterior is its class-head probability.
    """
    taken = {k for k, _, _ in assigned}
    out = []
    for k, c, post in assigned:
        free = [j for j in range(len(p_crop)) if j not in taken and p_crop[j, c - 1] >= SURE
                and sizes[j] >= CHALLENGE_SIZE * sizes[k]]
        if p_crop[k, c - 1] < SURE and free:
            j = max(free, key=lambda j: p_crop[j, c - 1])
            taken.add(j)
            out.append((j, c, float(p_crop[j, c - 1])))
        else:
            out.append((k, c, post))
    return sorted(out)


def image_objects(net, seg_out: dict, rgb: torch.Tensor, depth: torch.Tensor | None, K: torch.Tensor,
                  gt_instances: list | None = None) -> list[list[tuple[int, np.ndarray, float]]]:
    """The objects of a batch for :meth:`PoseNet.predict`: per image ``(cls, mask (H, W) bool,
    score)``. GT masks with ``model.oracle_masks`` (score 1); else the segmentation's masks, each
    class's largest component (score: its mean class probability) or, with a class head,
    the assigned candidates (score: the posterior); with depth and ``model.mask_depth_band``,
    each mask trimmed to the depth of its object (:func:`depth_consistent_mask`).

    Args:
        net: the :class:`~sphpose_cli.model.network.PoseNet`; seg_out: its segmentation's outputs;
        rgb (B, 3, H, W); depth (B, 1, H, W) metres or None; K (B, 3, 3).
    """
    m, meta = net.cfg.model, net.meta
    if m.oracle_masks and gt_instances is not None:
        return [[(int(d["cls"]), as_bool_mask(d["mask"]), 1.0) for d in lst if as_bool_mask(d["mask"]).any()]
                for lst in gt_instances]
    trim = depth is not None and m.use_depth and m.mask_depth_band > 0
    depth_np = depth[:, 0].cpu().numpy() if depth is not None else None
    band = {c: m.mask_depth_band * meta.diameters_m[meta.obj_of(c)] for c in range(1, meta.num_classes)}
    off, merge = seg_out.get("offsets"), net.cfg.seg.merge_centre
    if net.classifier is None:
        return predicted_masks(seg_out["logits"], m.min_mask_px, depth_np if trim else None, band if trim else None,
                               off, merge)
    per_img = components_from_logits(seg_out["logits"], m.min_mask_px, off, merge)
    d_obj = depth_np if depth is not None and m.use_depth else None
    if net.refiner is not None and m.mask_refine_rounds:       # each candidate completed (model/mask_refine.py)
        per_img = completed_components(net, per_img, seg_out["logits"], rgb, d_obj, K, m.mask_refine_rounds)
    cands = [dict(b=b, cls=c, mask=mk) for b, lst in enumerate(per_img) for c, mk, _ in lst]
    out: list[list[tuple[int, np.ndarray, float]]] = [[] for _ in per_img]
    if not cands:
        return out
    p_crop = net.class_probs(cands, rgb, d_obj, K)
    start = 0
    for b, lst in enumerate(per_img):
        p_seg = np.stack([p for _, _, p in lst]) if lst else np.zeros((0, meta.num_classes - 1))
        sizes = np.array([int(mk.sum()) for _, mk, _ in lst])
        pc = p_crop[start:start + len(lst)]
        assigned = assign_classes(pc, p_seg, m.class_seg_weight, sizes)
        for k, c, post in challenge_classes(assigned, pc, sizes) if m.class_challenge else assigned:
            mk = depth_consistent_mask(lst[k][1], depth_np[b], band[c], m.min_mask_px) if trim else lst[k][1]
            if mk.any():
                out[b].append((c, mk, post))
        out[b].sort(key=lambda x: x[0])
        start += len(lst)
    return out
