"""Masks completed in a zoom-in crop (``model.mask_refiner``, ``model/mask_refine.py``): the training's
cut masks, the crops' logits pasted back by hand, the join of one object's completions, a refiner
that learns to complete fragments, and the wiring into training and inference."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import torch

from sphpose_cli.model.mask_refine import (CUT_KEEP, MaskRefiner, completed_components, cut_mask, join_completions,
                                           paste_masks, refiner_crops, refiner_loss, seg_candidates)
from sphpose_cli.model.masks import components_from_logits
from sphpose_cli.model.network import build_model

ZOOM = ["model.crop_input=image", "model.zoom_size=16", "model.zoom_widths=4,6,8", "model.crop_classify=true"]


def test_cut_mask_keeps_one_side_of_a_line():
    mask = np.zeros((30, 40), bool)
    mask[5:25, 8:32] = True
    rng = np.random.default_rng(0)
    for _ in range(20):
        cut = cut_mask(mask, rng, p=1.0)
        frac = cut.sum() / mask.sum()
        assert not (cut & ~mask).any()                                     # a part of the mask
        assert CUT_KEEP[0] - 0.02 <= frac <= CUT_KEEP[1] + 0.02
        # the part is convex here (a rectangle cut by a line): its pixels fill their own hull's rows
        rows = np.nonzero(cut.any(1))[0]
        assert all(np.ptp(np.nonzero(cut[r])[0]) + 1 == cut[r].sum() for r in rows)
    assert cut_mask(mask, rng, p=0.0) is mask
    a, b = cut_mask(mask, np.random.default_rng(3), 1.0), cut_mask(mask, np.random.default_rng(3), 1.0)
    assert np.array_equal(a, b)


def test_paste_masks_by_hand():
    # a 4-cell crop whose two left cells are +5 and right ones −5: the logit crosses 0 at the crop's
    # centre; box (10, 8, side 8) covers pixels u, v in [6, 14] x [4, 12]
    lg = torch.tensor([5.0, 5.0, -5.0, -5.0]).repeat(4, 1)[None, None]
    (m,) = paste_masks(lg, torch.tensor([[10.0, 8.0, 8.0]]), (16, 20))
    want = np.zeros((16, 20), bool)
    want[4:13, 6:10] = True                       # u = 10 sits on the zero crossing: not > 0
    assert np.array_equal(m, want)
    # a box reaching past the image is clipped to it
    (m,) = paste_masks(torch.full((1, 1, 4, 4), 3.0), torch.tensor([[1.0, 1.0, 8.0]]), (16, 20))
    assert m.sum() == 6 * 6 and m[:6, :6].all()


def test_join_completions_groups_one_objects_pieces():
    a = np.zeros((10, 10), bool)
    a[1:6, 1:6] = True                             # 25 px
    a2 = a.copy()
    a2[6, 1:6] = True                              # IoU 25/30 with a: the same object
    b = np.zeros((10, 10), bool)
    b[4:9, 4:9] = True                             # IoU 4/46 with a: another object
    assert join_completions([a, b, a2]) == [[0, 2], [1]]
    assert join_completions([a, b, a2], iou=0.9) == [[0], [1], [2]]


class _RedRefiner(torch.nn.Module):
    """A refiner that completes to the crop's red pixels (the test images paint their objects red)."""

    def forward(self, x):
        return 20.0 * (torch.nn.functional.avg_pool2d(x[:, :1], 2) - 0.5)


def _scene():
    """A 24 × 48 image: one red object (rows 4-15, cols 4-19) that the segmentation splits between
    classes 1 (its left 8 columns) and 2 (its right 8), and a red object of class 2 beyond its crops."""
    H, W = 24, 48
    obj = np.zeros((H, W), bool)
    obj[4:16, 4:20] = True
    other = np.zeros((H, W), bool)
    other[17:23, 38:45] = True
    label = np.zeros((H, W), np.int64)
    label[4:16, 4:12], label[4:16, 12:20], label[other] = 1, 2, 2
    logits = torch.zeros(1, 3, H, W)
    logits[0].scatter_(0, torch.from_numpy(label)[None], 3.0)
    rgb = torch.zeros(1, 3, H, W)
    rgb[0, 0][torch.from_numpy(obj | other)] = 1.0
    K = torch.tensor([[[40.0, 0, W / 2], [0, 40.0, H / 2], [0, 0, 1]]])
    return obj, other, logits, rgb, K


def test_completed_components_make_one_object_of_its_pieces():
    obj, other, logits, rgb, K = _scene()
    m = SimpleNamespace(zoom_size=16, min_mask_px=2)
    net = SimpleNamespace(refiner=_RedRefiner(), diam=torch.tensor([0.1, 0.1]), cfg=SimpleNamespace(model=m))
    per_img = components_from_logits(logits, 2)
    assert len(per_img[0]) == 3                               # the two halves and the other object
    out = completed_components(net, per_img, logits, rgb, None, K, rounds=2)[0]
    assert len(out) == 2                                      # the halves joined
    (c0, m0, p0), (c1, m1, p1) = out
    assert (m0 & obj).sum() / (m0 | obj).sum() > 0.8 and not (m0 & other).any()   # 3-px output cells
    assert np.array_equal(m1 & other, m1) and (m1 & other).sum() / other.sum() > 0.8
    assert np.allclose(p0[0], p0[1], atol=0.05)              # half and half of either label
    assert c1 == 2 and p1[1] > 0.9


def _stub_net(mask_from_seg: float = 0.0):
    """A stand-in for PoseNet with a refiner, unmoved crops, two classes of diameter 0.1 m."""
    m = SimpleNamespace(zoom_size=16, min_mask_px=2, use_depth=False)
    return SimpleNamespace(refiner=MaskRefiner(), diam=torch.tensor([0.1, 0.1]),
                           cfg=SimpleNamespace(model=m, data=SimpleNamespace(crop_shift=0.0, crop_scale=0.0),
                                               loss=SimpleNamespace(mask_from_seg=mask_from_seg)))


def _touching():
    """Two touching objects in frame 0 of a 24 × 48 batch of two: A (rows 4-15, cols 4-19), B (rows 4-15,
    cols 20-31). The segmentation's argmax: A's left half (class 1, 96 px), the rest of A spilling onto
    most of B (class 2: 96 px on A, 120 on B), B's last two columns (class 1, 24 px) and a blob on the
    background (class 1); frame 1 has the same GT objects and no candidate on them."""
    H, W = 24, 48
    a, b = np.zeros((H, W), bool), np.zeros((H, W), bool)
    a[4:16, 4:20], b[4:16, 20:32] = True, True
    label = np.zeros((2, H, W), np.int64)
    label[0, 4:16, 4:12] = 1
    label[0, 4:16, 12:30] = 2
    label[0, 4:16, 30:32] = 1          # a second class-1 component: 24 px, all on B
    label[0, 18:22, 40:46] = 1          # 24 px of background
    logits = torch.zeros(2, 3, H, W)
    logits.scatter_(1, torch.from_numpy(label)[:, None], 3.0)
    objs = [dict(b=f, cls=c, mask=m) for f in (0, 1) for c, m in ((1, a), (2, b))]
    return a, b, label, logits, objs


def test_seg_candidates_go_to_the_object_holding_most_of_them():
    a, b, label, logits, objs = _touching()
    got = seg_candidates(logits, objs)
    left, right, edge = label[0] == 1, label[0] == 2, np.zeros_like(a)
    left[:, 28:] = False
    edge[4:16, 30:32] = True
    assert len(got[0]) == 1 and np.array_equal(got[0][0], left)    # 96 px, all on A
    # the class-2 component holds 96 px of A and 120 of B (more than half of its 216): B's, spill and all
    assert len(got[1]) == 2 and np.array_equal(got[1][0], right) and np.array_equal(got[1][1], edge)
    assert got[2] == [] and got[3] == []                            # frame 1: its argmax is background
    # the candidate must lie mostly on its object: at 0.6 the 216-px component (120 on B) is nobody's
    assert [len(g) for g in seg_candidates(logits, objs, frac=0.6)] == [1, 1, 0, 0]
    assert seg_candidates(logits[:1], objs)[2:] == [[], []]          # frames past the logits' batch


def test_refiner_loss_reads_the_segmentations_candidates():
    """``loss.mask_from_seg = 1``: every object with a candidate of its own is cropped on it (not on a cut
    of its GT mask); the crops otherwise as :func:`refiner_crops` makes them."""
    torch.manual_seed(0)
    a, b, label, logits, objs = _touching()
    rgb = torch.rand(2, 3, *a.shape)
    K = torch.tensor([[40.0, 0, 24.0], [0, 40.0, 12.0], [0, 0, 1]]).expand(2, 3, 3)
    insts = [[{"cls": 1, "mask": torch.from_numpy(a)}, {"cls": 2, "mask": torch.from_numpy(b)}]] * 2
    batch = dict(rgb=rgb, K=K, instances=insts)
    net = _stub_net(mask_from_seg=1.0)
    seen = []
    net.refiner.register_forward_hook(lambda mod, inp, out: seen.append(inp[0]))
    loss = refiner_loss(net, batch, np.random.default_rng(0), seg_logits=logits)
    assert torch.isfinite(loss) and 0 < float(loss.detach()) < 5
    cands = seg_candidates(logits, objs)
    want_a, _ = refiner_crops(net, [dict(objs[0], mask=cands[0][0])], rgb, None, K)
    assert torch.allclose(seen[0][0], want_a[0])
    want_b = [refiner_crops(net, [dict(objs[1], mask=c)], rgb, None, K)[0][0] for c in cands[1]]
    assert any(torch.allclose(seen[0][1], w) for w in want_b)
    # without logits, or at 0, the inputs are cut GT masks: the same draws as session 29's loss
    for kw, p in ((dict(seg_logits=None), 1.0), (dict(seg_logits=logits), 0.0)):
        net.cfg.loss.mask_from_seg = p
        refiner_loss(net, batch, np.random.default_rng(0), **kw)
    net.cfg.loss.mask_from_seg = 0.0
    refiner_loss(net, batch, np.random.default_rng(0))
    assert torch.equal(seen[1], seen[2]) and torch.equal(seen[1], seen[3]) and not torch.equal(seen[0], seen[1])


def test_a_trained_refiner_completes_cut_masks():
    """Trained on cut masks of red rectangles over noise, the refiner gives back more of the whole
    object than its cut input (the training loss falls, the completion's IoU beats the cut's)."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    H, W = 32, 40
    net = _stub_net()

    def batch(seed):
        g = np.random.default_rng(seed)
        rgb = torch.rand(4, 3, H, W, generator=torch.Generator().manual_seed(seed)) * 0.5
        insts = []
        for b in range(4):
            v0, u0 = g.integers(2, 14), g.integers(2, 20)
            h, w = g.integers(8, 16), g.integers(8, 16)
            mk = np.zeros((H, W), bool)
            mk[v0:v0 + h, u0:u0 + w] = True
            rgb[b, 0][torch.from_numpy(mk)] = 1.0
            insts.append([{"cls": 1, "mask": torch.from_numpy(mk)}])
        return rgb, insts

    K = torch.tensor([[40.0, 0, W / 2], [0, 40.0, H / 2], [0, 0, 1]]).expand(4, 3, 3)
    opt = torch.optim.Adam(net.refiner.parameters(), lr=1e-2)
    losses = []
    for step in range(80):
        rgb, insts = batch(step)
        loss = refiner_loss(net, dict(rgb=rgb, K=K, instances=insts), rng)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:10])
    net.refiner.eval()
    rgb, insts = batch(1000)
    whole = [i[0]["mask"].numpy() for i in insts]
    cut = [cut_mask(w, np.random.default_rng(k), p=1.0) for k, w in enumerate(whole)]
    with torch.no_grad():
        x, boxes = refiner_crops(net, [dict(b=b, cls=1, mask=c) for b, c in enumerate(cut)], rgb, None, K)
        done = paste_masks(net.refiner(x), boxes, (H, W))
    iou = lambda a, b: (a & b).sum() / (a | b).sum()                                 # noqa: E731
    assert np.mean([iou(d, w) for d, w in zip(done, whole)]) > np.mean([iou(c, w) for c, w in zip(cut, whole)]) + 0.1


def test_network_trains_the_refiner_and_uses_it_at_inference(tiny):
    torch.manual_seed(0)
    cfg = tiny.config(*ZOOM, "model.mask_refiner=true")
    net = build_model(cfg, tiny.meta())
    # the refiner's module comes last: the other modules start as without it
    torch.manual_seed(0)
    plain = build_model(tiny.config(*ZOOM), tiny.meta())
    assert all(torch.equal(p, net.state_dict()[k]) for k, p in plain.state_dict().items())
    batch = tiny.batch()
    res = net(batch)
    assert 0 < float(res["loss_mask"].detach()) < 5
    res["loss"].backward()
    assert all(float(p.grad.abs().sum()) > 0 for p in net.refiner.parameters())
    # inference runs the refiner once a round on every candidate, and not at all with 0 rounds (the
    # untrained segmentation replaced by the batch's labels, so that there are candidates)
    seg = net.segment
    n_cls = tiny.meta().num_classes
    net.segment = lambda rgb, depth: {**seg(rgb, depth), "logits": 5.0 * torch.nn.functional.one_hot(
        batch["label"], n_cls).permute(0, 3, 1, 2).float()}
    crops = []
    net.refiner.register_forward_hook(lambda mod, inp, out: crops.append(inp[0].shape[0]))
    dets = net.predict(batch["rgb"], batch["depth"], batch["K"])
    assert dets[0] and all(0 < d.score <= 1 for lst in dets for d in lst)
    assert len(crops) == net.cfg.model.mask_refine_rounds == 2 and crops[0] == crops[1] == 4   # 2 images x 2
    net.cfg.model.mask_refine_rounds = 0
    net.predict(batch["rgb"], batch["depth"], batch["K"])
    assert len(crops) == 2
    # off, or without the class head, there is none
    assert build_model(tiny.config(*ZOOM), tiny.meta()).refiner is None
    assert build_model(tiny.config(*ZOOM[:-1], "model.mask_refiner=true"), tiny.meta()).refiner is None
