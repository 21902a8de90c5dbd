"""Pieces of one object joined where the class head reads their union as one object (``model.class_merge``;
ours, issue #13; inference only, with ``model.crop_classify``).

At 160 × 120 the segmentation can label most of a red mug "foam brick" and leave the mug a smaller piece; the
class head, shown that body without its handle, agrees, and the larger piece takes the brick's class from the
real brick (session 28: 16–18 held-out frames a seed). Joining pieces by the assignment's likelihood merged
touching objects (session 14: a bowl into a print box). Here two touching components (and, with depth, at one
depth along where they touch) are joined only when the class head reads their union as one object at least as
surely as it reads the surer piece (:data:`MARGIN` below it at most): two different objects side by side make a
crop it is less sure of, and a piece the class head is sure is something else is never joined.
"""

from __future__ import annotations

import numpy as np

#: the union's best class probability may fall this far below the surer piece's and still join them
MARGIN = 0.05
#: a piece the class head reads as another object than the union with at least this probability is never joined
SURE = 0.9
#: with depth, the median depth step across where two pieces touch must be below this, metres
DEPTH_STEP_M = 0.01


def touching(a: np.ndarray, b: np.ndarray, depth_m: np.ndarray | None) -> bool:
    """Whether masks ``a`` and ``b`` (H, W) bool touch (4-neighbours) and, with ``depth_m`` (H, W) metres (0
    invalid), the median |depth step| across the pixel pairs where they touch, of those with valid depth on both
    sides, is below :data:`DEPTH_STEP_M` (no such pair: they do not count as touching)."""
    z = np.zeros(a.shape) if depth_m is None else np.asarray(depth_m, np.float64)
    sides = ((np.s_[:, :-1], np.s_[:, 1:]), (np.s_[:, 1:], np.s_[:, :-1]),
             (np.s_[:-1, :], np.s_[1:, :]), (np.s_[1:, :], np.s_[:-1, :]))
    steps, met = [], False
    for sa, sb in sides:                      # a's pixel on one side, b's neighbour on the other
        t = a[sa] & b[sb]
        met |= bool(t.any())
        za, zb = z[sa][t], z[sb][t]
        ok = (za > 0) & (zb > 0)
        steps.append(np.abs(za - zb)[ok])
    if depth_m is None or not met:
        return met
    s = np.concatenate(steps)
    return bool(len(s)) and float(np.median(s)) < DEPTH_STEP_M


def merge_by_class_head(cands: list[tuple[int, np.ndarray, np.ndarray]], p_crop: np.ndarray, union_probs,
                        depth_m: np.ndarray | None) -> tuple[list[tuple[int, np.ndarray, np.ndarray]], np.ndarray]:
    """One image's candidates with the pieces the class head reads as one object joined.

    Every touching pair (:func:`touching`) is read as a union by ``union_probs``; from the surest union down, a
    pair neither of whose pieces has been joined yet is joined when the union's best class probability is at least
    the surer piece's best less :data:`MARGIN` and neither piece is read as another class than the union's with
    :data:`SURE` probability (a bowl and the brick it touches: the union reads "bowl", the brick "brick"). A joined candidate's mask is the union, its ``p_seg`` the pieces'
    pixel-weighted mean, its label the argmax of that.

    Args:
        cands: ``(cls, mask (H, W) bool, p_seg (J,))`` as ``components_from_logits``; p_crop: (n, J) the class
            head's probabilities of each; union_probs: ``[(cls, mask)] -> (m, J)`` the class head on those masks (``cls``: the
            union's label, which sets the diameter its crop's depth is scaled by);
            depth_m: (H, W) metres or None.
    Returns:
        (the candidates, largest first, and their (n', J) class probabilities in the same order).
    """
    n = len(cands)
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n) if touching(cands[i][1], cands[j][1], depth_m)]
    if not pairs:
        return cands, p_crop
    unions = []
    for i, j in pairs:
        w_i, w_j = cands[i][1].sum(), cands[j][1].sum()
        p_seg = (cands[i][2] * w_i + cands[j][2] * w_j) / (w_i + w_j)
        unions.append((int(np.argmax(p_seg)) + 1, cands[i][1] | cands[j][1], p_seg))
    pu = np.asarray(union_probs([(c, mk) for c, mk, _ in unions]))
    used, joined = set(), []
    for k in sorted(range(len(pairs)), key=lambda k: -pu[k].max()):
        i, j = pairs[k]
        cu = int(pu[k].argmax())
        other = any(p_crop[x].argmax() != cu and p_crop[x].max() >= SURE for x in (i, j))
        if i in used or j in used or other or pu[k].max() < max(p_crop[i].max(), p_crop[j].max()) - MARGIN:
            continue
        used |= {i, j}
        joined.append((unions[k], pu[k]))
    rows = [(cands[i], p_crop[i]) for i in range(n) if i not in used] + joined
    rows.sort(key=lambda x: -int(x[0][1].sum()))
    return [c for c, _ in rows], np.stack([p for _, p in rows])
