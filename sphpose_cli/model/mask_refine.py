"""Masks completed in a zoom-in crop (``model.mask_refiner``; ours, issue #13).

At 160 × 120 the segmentation CNN splits an object between the classes of its colour: a red mug's
body called the foam brick, a yellow print box's pieces called the drill. Each piece is a
candidate of its own and a fragment of its object (without depth the median detection IoU is
0.72, and the ground-truth masks are worth 21 ALL ADD-S points; docs/network.md, session 25). As
Mask R-CNN's mask head and CDPN / GDR-Net's visible-mask branch do, a small U-Net
(:class:`MaskRefiner`) reads a candidate's zoom-in crop — RGB, its mask, depth — around the
candidate's box widened by :data:`REFINE_MARGIN` and predicts the visible mask of the whole object
the candidate is a part of.

Training (:func:`refiner_loss`): the ground-truth objects of each frame, each input mask cut by a
random straight line to a part of it with probability :data:`CUT_P` (:func:`cut_mask`), the crop
taken on the cut mask's box (then moved as ``data.crop_*`` moves the other crops); the target is the
whole visible mask in the crop; a per-pixel binary cross-entropy (``loss.w_mask``). With
``loss.mask_from_seg`` = p > 0 (session 30), an object's input is instead, with probability p, one of the
segmentation's own candidates on it (:func:`seg_candidates`: a component of the training frame's argmax
with at least :data:`MATCH_FRAC` of its pixels on that object), as Mask R-CNN's mask head learns on the
proposals: the fragments, and the spill onto a touching neighbour, that inference meets.

Inference (``model.mask_refine_rounds`` = n ≥ 1, :func:`completed_components`): every candidate's
mask replaced by its completion n times (each round crops on the last one's box, so a fragment's
narrow box widens to its object's), then the candidates whose completions are one object
(IoU ≥ :data:`JOIN_IOU`) joined, the largest piece's completion kept; the segmentation's class
probabilities are read again over the completed mask. The class head then names whole objects.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from sphpose_cli.model.crops import crop_maps, jitter_boxes, object_geometry
from sphpose_cli.model.masks import as_bool_mask, components_from_logits
from sphpose_cli.model.zoom import ZoomCNN, zoom_inputs

#: the refiner's crop: the candidate's box side × (1 + 2 · this) (a fragment's box is its object's part)
REFINE_MARGIN = 0.5
#: the refiner's channels at strides 2, 4 and 8 (its output is at stride 2)
REFINER_WIDTHS = (16, 32, 48)
#: training: the probability that an input mask is cut; the fraction of its pixels a cut keeps
CUT_P = 0.6
CUT_KEEP = (0.3, 0.8)
#: inference: two candidates whose completions overlap this much (IoU) are one object
JOIN_IOU = 0.5
#: masks with fewer pixels are neither cut in training nor replaced at inference
MIN_PX = 8
#: training (``loss.mask_from_seg``): a segmentation candidate belongs to the object holding this much of it
MATCH_FRAC = 0.5


class MaskRefiner(nn.Module):
    """The visible mask of the object a crop's input mask is part of.

    ``forward(x (N, 6, Z, Z)) -> (N, 1, Z/2, Z/2)`` logits over the crop (``model/zoom.py``'s
    channels and crop frame): an object CNN of its own (:class:`~sphpose_cli.model.zoom.ZoomCNN`
    at :data:`REFINER_WIDTHS`) and a 1×1 convolution on its stride-2 map.
    """

    def __init__(self, widths: tuple[int, int, int] = REFINER_WIDTHS):
        super().__init__()
        self.cnn = ZoomCNN(widths)
        self.head = nn.Conv2d(widths[0], 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.cnn(x)[1])


def cut_mask(mask: np.ndarray, rng: np.random.Generator, p: float = CUT_P,
             keep: tuple[float, float] = CUT_KEEP) -> np.ndarray:
    """With probability ``p``, the part of ``mask`` (H, W) bool on one side of a random straight line
    (direction uniform, placed so that a fraction uniform in ``keep`` of its pixels stays); else
    ``mask`` itself (also when it has fewer than :data:`MIN_PX` pixels). Returns (H, W) bool."""
    if rng.random() >= p or mask.sum() < MIN_PX:
        return mask
    v, u = np.nonzero(mask)
    theta = rng.uniform(0.0, 2.0 * math.pi)
    proj = u * math.cos(theta) + v * math.sin(theta)
    inside = proj <= np.quantile(proj, rng.uniform(*keep))
    out = np.zeros_like(mask)
    out[v[inside], u[inside]] = True
    return out


def refiner_crops(net, objs: list[dict], rgb: torch.Tensor, depth_np, K: torch.Tensor,
                  u: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The refiner's zoom-in crops of N candidates (dicts ``b``, ``cls``, ``mask`` (H, W) bool).

    Args:
        net: the :class:`~sphpose_cli.model.network.PoseNet`; rgb: (B, 3, H, W); depth_np: (B, H, W)
            metres or None; K: (B, 3, 3); u: (N, 3) uniform draws to move the boxes by ``data.crop_*``
            (training) or None.
    Returns:
        ``(x (N, 6, Z, Z), boxes (N, 3) pixels)``.
    """
    geo = object_geometry(objs, K, depth_np, net.diam, REFINE_MARGIN, rgb, depth_np is not None)
    boxes = geo["boxes"]
    if u is not None:
        d = net.cfg.data
        boxes = jitter_boxes(boxes, d.crop_shift, d.crop_scale, u.to(boxes))
    depth_t = None if depth_np is None else torch.from_numpy(depth_np)[:, None].to(rgb.device, rgb.dtype)
    x = zoom_inputs(rgb, depth_t, geo["mask"], geo["b"], boxes, net.cfg.model.zoom_size, geo["z_ref"], geo["diam"])
    return x, boxes


def seg_candidates(seg_logits: torch.Tensor, objs: list[dict], frac: float = MATCH_FRAC) -> list[list[np.ndarray]]:
    """The segmentation's candidates on each ground-truth object (``loss.mask_from_seg``).

    Args:
        seg_logits: (B', J+1, H, W) the segmentation's logits on the batch's first B' frames; objs: dicts
            ``b`` (frame), ``mask`` (H, W) bool (the frame's visible GT masks); frac: the part of a candidate's
            pixels its object must hold.
    Returns:
        per object, the masks (H, W) bool of the connected components of the frame's argmax classes
        (``masks.components_from_logits``, at least :data:`MIN_PX` pixels: pieces that inference's
        ``model.min_mask_px`` drops are inputs too) whose largest overlap with a GT object is this one and holds
        ≥ ``frac`` of the component; [] for frames past B'.
    """
    out: list[list[np.ndarray]] = [[] for _ in objs]
    for b, cands in enumerate(components_from_logits(seg_logits.detach(), MIN_PX)):
        own = [i for i, o in enumerate(objs) if o["b"] == b]
        for _, mk, _ in cands if own else ():
            inter = [int(np.logical_and(mk, objs[i]["mask"]).sum()) for i in own]
            j = int(np.argmax(inter))
            if inter[j] >= frac * mk.sum():
                out[own[j]].append(mk)
    return out


def refiner_loss(net, batch: dict, rng: np.random.Generator, max_objs: int = 64,
                 seg_logits: torch.Tensor | None = None) -> torch.Tensor:
    """The refiner's training loss on a batch's ground-truth objects (nats, a mean over crop cells).

    Args:
        net: the network (its ``cfg.model.use_depth`` says whether the crops read depth); batch: the loader's
            format (``rgb`` (B, 3, H, W), ``depth`` (B, 1, H, W) metres, ``K`` (B, 3, 3), ``instances``: per image
            dicts with ``cls``, ``mask`` (H, W)); rng: the draws (cuts, boxes, which objects); max_objs: at most
            this many objects (drawn without replacement); seg_logits: (B', J+1, H, W) the segmentation's
            logits on the first B' frames, read with ``loss.mask_from_seg`` > 0 (else unused).
    Returns:
        scalar: the binary cross-entropy of the crops' logits against the whole visible masks
        (:func:`cut_mask` inputs, or :func:`seg_candidates`'); 0 (with a graph) when the batch has no object.
    """
    dev = next(net.refiner.parameters()).device
    rgb, K = batch["rgb"].to(dev), batch["K"].to(dev)
    depth = batch.get("depth") if net.cfg.model.use_depth else None
    depth_np = None if depth is None else depth[:, 0].detach().cpu().numpy()
    objs = [dict(b=b, cls=int(d["cls"]), mask=as_bool_mask(d["mask"])) for b, lst in enumerate(batch["instances"])
            for d in lst]
    objs = [o for o in objs if o["mask"].sum() >= MIN_PX]
    if not objs:
        return sum(p.sum() for p in net.refiner.parameters()) * 0.0
    p_seg = float(net.cfg.loss.mask_from_seg)
    cands = seg_candidates(seg_logits, objs) if p_seg > 0 and seg_logits is not None else None
    if len(objs) > max_objs:
        keep = np.sort(rng.choice(len(objs), max_objs, replace=False))
        objs = [objs[i] for i in keep]
        cands = None if cands is None else [cands[i] for i in keep]
    if cands is None:
        cut = [dict(o, mask=cut_mask(o["mask"], rng)) for o in objs]
    else:   # one draw per object: a candidate of its own (when it has one) with probability p_seg, else a cut
        cut = [dict(o, mask=c[rng.integers(len(c))] if rng.random() < p_seg and c else cut_mask(o["mask"], rng))
               for o, c in zip(objs, cands)]
    u = torch.from_numpy(rng.random((len(objs), 3)))
    x, boxes = refiner_crops(net, cut, rgb, depth_np, K, u)
    logits = net.refiner(x)
    whole = torch.from_numpy(np.stack([o["mask"] for o in objs]))[:, None].to(rgb.device, rgb.dtype)
    own = torch.arange(len(objs), device=rgb.device)
    target = (crop_maps(whole, own, boxes, logits.shape[-1]) > 0.5).to(logits.dtype)
    return F.binary_cross_entropy_with_logits(logits, target)


def paste_masks(logits: torch.Tensor, boxes: torch.Tensor, hw: tuple[int, int]) -> list[np.ndarray]:
    """Crop logits back in the image: per crop, the pixels of its box whose bilinear logit is > 0.

    Args:
        logits: (N, 1, S, S) over the crops (cell j's centre at crop coordinate ``(2j + 1)/S − 1``);
        boxes: (N, 3) ``(c_u, c_v, side)`` pixels; hw: (H, W).
    Returns:
        N (H, W) bool masks (False outside their box).
    """
    H, W = hw
    out = []
    for lg, (cu, cv, side) in zip(logits, boxes.tolist()):
        half = side / 2
        u0, u1 = max(0, math.ceil(cu - half)), min(W, math.floor(cu + half) + 1)
        v0, v1 = max(0, math.ceil(cv - half)), min(H, math.floor(cv + half) + 1)
        m = np.zeros((H, W), bool)
        if u1 > u0 and v1 > v0:
            gx = (torch.arange(u0, u1, dtype=lg.dtype) - cu) / half
            gy = (torch.arange(v0, v1, dtype=lg.dtype) - cv) / half
            grid = torch.stack([gx[None].expand(len(gy), -1), gy[:, None].expand(-1, len(gx))], -1)[None]
            s = F.grid_sample(lg[None], grid.to(lg.device), mode="bilinear", padding_mode="border",
                              align_corners=False)
            m[v0:v1, u0:u1] = (s[0, 0] > 0).cpu().numpy()
        out.append(m)
    return out


def join_completions(masks: list[np.ndarray], iou: float = JOIN_IOU) -> list[list[int]]:
    """Groups of one image's completed masks that are one object: in the given order (largest piece
    first), each joins the first group whose first mask it overlaps with IoU ≥ ``iou``, else starts
    one. Returns the groups as index lists, in order of their first member."""
    groups: list[list[int]] = []
    for i, m in enumerate(masks):
        for g in groups:
            a = masks[g[0]]
            inter = np.logical_and(a, m).sum()
            if inter and inter / np.logical_or(a, m).sum() >= iou:
                g.append(i)
                break
        else:
            groups.append([i])
    return groups


@torch.no_grad()
def completed_components(net, per_img: list, logits: torch.Tensor, rgb: torch.Tensor, depth_np,
                         K: torch.Tensor, rounds: int) -> list[list[tuple[int, np.ndarray, np.ndarray]]]:
    """Candidates completed by the refiner and joined (``model.mask_refine_rounds``).

    Args:
        per_img: ``masks.components_from_logits``'s per-image ``(cls, mask, p_seg)``, largest first;
        logits: (B, J+1, H, W) the segmentation's; rgb: (B, 3, H, W); depth_np: (B, H, W) metres or
        None; K: (B, 3, 3); rounds: n ≥ 1.
    Returns:
        the same structure: one entry per group of :func:`join_completions`, its mask the largest
        piece's completion, ``p_seg`` (J,) the segmentation's mean class probabilities over that
        mask and ``cls`` their argmax (1-based); largest first.
    """
    flat = [(b, c, mk) for b, lst in enumerate(per_img) for c, mk, _ in lst]
    if not flat:
        return [[] for _ in per_img]
    masks = [mk for _, _, mk in flat]
    hw = tuple(logits.shape[-2:])
    for _ in range(rounds):
        objs = [dict(b=b, cls=c, mask=mk) for (b, c, _), mk in zip(flat, masks)]
        x, boxes = refiner_crops(net, objs, rgb, depth_np, K)
        new = paste_masks(net.refiner(x), boxes, hw)
        masks = [n if n.sum() >= max(MIN_PX, net.cfg.model.min_mask_px) else m for n, m in zip(new, masks)]
    prob = logits.softmax(dim=1)[:, 1:].cpu().numpy()
    out = []
    for b in range(len(per_img)):
        idx = [i for i, (bb, _, _) in enumerate(flat) if bb == b]
        lst = []
        for g in join_completions([masks[i] for i in idx]):
            mk = masks[idx[g[0]]]
            p = prob[b][:, mk].mean(axis=1)
            lst.append((int(p.argmax()) + 1, mk, p))
        lst.sort(key=lambda x: -int(x[1].sum()))
        out.append(lst)
    return out
