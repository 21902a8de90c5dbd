"""Which object each segmentation component is (``model.crop_classify``, ``model/instances.py``):
candidates, the assignment (hand-computed), the wiring into inference, the class head's training;
components joined by their voted centres (``seg.merge_centre``)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from sphpose_cli.engine.object_phase import object_phase_losses, run_object_phase
from sphpose_cli.model.instances import (MIN_LIKELIHOOD_RATIO, CropClassifier, assign_classes, challenge_classes,
                                         image_objects)
from sphpose_cli.model.masks import components_from_logits, merge_by_centre, predicted_masks, voted_centre
from sphpose_cli.model.network import build_model
from tests.model.test_centre_field import _objs, crop_cache

ZOOM = ["model.crop_input=image", "model.zoom_size=16", "model.zoom_widths=4,6,8", "model.crop_classify=true"]


def _logits(label: np.ndarray, n_cls: int, hi: float = math.log(3.0)) -> torch.Tensor:
    """(1, n_cls, H, W) logits: ``hi`` on each pixel's label, 0 elsewhere (softmax 3/(n_cls+2)
    on the label and 1/(n_cls+2) on every other class when ``hi = ln 3``)."""
    lg = torch.zeros(1, n_cls, *label.shape)
    lg[0].scatter_(0, torch.from_numpy(label)[None].long(), hi)
    return lg


def test_components_lists_every_component_largest_first():
    label = np.zeros((6, 8), np.int64)
    label[0:2, 0:2] = 1            # 4 px of class 1
    label[4:5, 6:8] = 1            # 2 px of class 1, not touching
    label[3:5, 0:3] = 2            # 6 px of class 2
    lg = _logits(label, 3)
    cands = components_from_logits(lg, 2)[0]
    assert [(c, int(m.sum())) for c, m, _ in cands] == [(2, 6), (1, 4), (1, 2)]
    # softmax of (ln 3 on the label, 0, 0): 0.6 on it, 0.2 on each other class; p_seg is over objects
    np.testing.assert_allclose(cands[1][2], [0.6, 0.2], atol=1e-6)
    np.testing.assert_allclose(cands[0][2], [0.2, 0.6], atol=1e-6)
    assert [int(m.sum()) for _, m, _ in components_from_logits(lg, 3)[0]] == [6, 4]
    # the paper's rule keeps each class's largest component only
    assert [int(m.sum()) for _, m, _ in predicted_masks(lg, 2)[0]] == [4, 6]


def test_assignment_hand_computed():
    # the segmentation says mug (class 2), the head says brick (class 1): ln .9 + ln .1 > ln .1 + ln .8
    keep = assign_classes(np.array([[0.9, 0.1]]), np.array([[0.1, 0.8]]), 1.0)
    assert [(k, c) for k, c, _ in keep] == [(0, 1)]
    assert keep[0][2] == pytest.approx(1 / (1 + 0.1 * 0.8 / (0.9 * 0.1)))
    assert assign_classes(np.array([[0.9, 0.1]]), np.array([[0.1, 0.8]]), 0.0)[0][2] == pytest.approx(0.9)
    # with the segmentation's weight high enough, its label wins
    assert [c for _, c, _ in assign_classes(np.array([[0.9, 0.1]]), np.array([[0.1, 0.8]]), 3.0)] == [2]
    # two candidates claim class 1: the better-explained keeps it; the other is given class 2
    # while that class's likelihood is >= MIN_LIKELIHOOD_RATIO of its best (.3·.1 / (.7·.5) = 0.086)
    p_seg = np.array([[0.5, 0.1], [0.5, 0.1]])
    keep = assign_classes(np.array([[0.95, 0.05], [0.7, 0.3]]), p_seg, 1.0)
    assert [(k, c) for k, c, _ in keep] == [(0, 1), (1, 2)]
    assert keep[1][2] == pytest.approx(1 / (1 + 0.7 * 0.5 / (0.3 * 0.1))) and keep[1][2] > MIN_LIKELIHOOD_RATIO
    # .1·.1 / (.9·.5) = 0.022 < MIN_LIKELIHOOD_RATIO: the second is left out; the larger keeps class 1
    keep = assign_classes(np.array([[0.95, 0.05], [0.9, 0.1]]), p_seg, 1.0, sizes=np.array([100, 50]))
    assert [(k, c) for k, c, _ in keep] == [(0, 1)]
    assert [(k, c) for k, c, _ in assign_classes(np.array([[0.95, 0.05], [0.9, 0.1]]), p_seg, 1.0,
                                                 sizes=np.array([50, 100]))] == [(1, 1)]
    # a 40-px fragment sure of class 1 beside a 2,000-px object unsure between 1 and 2: unweighted,
    # the fragment takes class 1 and pushes the object to 2 (ln(.2/.3) > ln .05); by pixels the
    # object keeps class 1 (2000 · ln(.2/.3) = -811 < 40 · ln .05 = -120) and the fragment is left out
    p_crop, p_seg = np.array([[0.5, 0.5], [0.95, 0.05]]), np.array([[0.6, 0.4], [0.5, 0.05]])
    assert [(k, c) for k, c, _ in assign_classes(p_crop, p_seg, 1.0)] == [(0, 2), (1, 1)]
    assert [(k, c) for k, c, _ in assign_classes(p_crop, p_seg, 1.0, sizes=np.array([2000, 40]))] == [(0, 1)]
    assert assign_classes(np.zeros((0, 2)), np.zeros((0, 2)), 1.0) == []


def _fake_net(p_crop=None, **model):
    m = SimpleNamespace(**{**dict(oracle_masks=False, use_depth=True, mask_depth_band=0.0, min_mask_px=2,
                                  class_seg_weight=1.0, class_challenge=False), **model})
    meta = SimpleNamespace(num_classes=3, diameters_m={1: 0.1, 2: 0.1}, obj_of=lambda c: c)
    calls = []

    def class_probs(objs, rgb, depth_np, K):
        calls.append([o["cls"] for o in objs])
        return np.asarray(p_crop, float)

    return SimpleNamespace(cfg=SimpleNamespace(model=m, seg=SimpleNamespace(merge_centre=0.0)), meta=meta,
                           classifier=None if p_crop is None else object(), refiner=None,
                           class_probs=class_probs, calls=calls)


def test_image_objects_relabels_by_the_class_head():
    label = np.zeros((6, 8), np.int64)
    label[0:3, 0:3] = 2            # 9 px the segmentation calls class 2
    label[4:6, 5:8] = 1            # 6 px it calls class 1
    lg = _logits(label, 3)
    rgb, K = torch.zeros(1, 3, 6, 8), torch.eye(3)[None]
    seg_out = {"logits": lg}
    # without a head: the paper's rule, labels as segmented
    plain = image_objects(_fake_net(), seg_out, rgb, None, K)
    assert [(c, int(m.sum())) for c, m, _ in plain[0]] == [(1, 6), (2, 9)]
    # the head sees the 9-px component as object 1 and the 6-px one as object 2: labels swap
    net = _fake_net(p_crop=[[0.97, 0.03], [0.03, 0.97]])
    swapped = image_objects(net, seg_out, rgb, None, K)
    assert net.calls == [[2, 1]]                                   # candidates largest first
    assert [(c, int(m.sum())) for c, m, _ in swapped[0]] == [(1, 9), (2, 6)]
    assert np.array_equal(swapped[0][0][1], label == 2)
    # an undecided head leaves the segmentation's labels
    kept = image_objects(_fake_net(p_crop=[[0.5, 0.5], [0.5, 0.5]]), seg_out, rgb, None, K)
    assert [(c, int(m.sum())) for c, m, _ in kept[0]] == [(1, 6), (2, 9)]
    # GT masks bypass both
    gt = [[{"cls": 2, "mask": torch.from_numpy(label == 1)}]]
    oracle = image_objects(_fake_net(p_crop=[[1.0, 0.0]], oracle_masks=True), seg_out, rgb, None, K, gt)
    assert [(c, int(m.sum()), s) for c, m, s in oracle[0]] == [(2, 6, 1.0)]


def test_a_sure_candidate_takes_its_class_from_an_unsure_larger_holder():
    """``challenge_classes`` by hand: the holder of class 1 (700 px) is 0.65 sure of it, an unassigned
    candidate (470 px) 0.99: it takes the class; not when it is under half the holder's size, not below 0.9
    sure, and never from a sure holder."""
    p = np.array([[0.65, 0.35], [0.99, 0.01], [0.05, 0.95]])
    assigned = [(0, 1, 0.8), (2, 2, 0.99)]
    assert challenge_classes(assigned, p, np.array([700, 470, 300])) == [(1, 1, 0.99), (2, 2, 0.99)]
    assert challenge_classes(assigned, p, np.array([700, 340, 300])) == assigned          # 340 < 350
    p_unsure = p.copy()
    p_unsure[1] = (0.85, 0.15)
    assert challenge_classes(assigned, p_unsure, np.array([700, 470, 300])) == assigned
    p_sure = p.copy()
    p_sure[0] = (0.92, 0.08)
    assert challenge_classes(assigned, p_sure, np.array([700, 470, 300])) == assigned


def test_image_objects_gives_the_class_to_the_candidate_the_head_is_sure_of():
    """Two components the segmentation calls class 1 and a third, class 2, the head is sure of: by pixels the
    larger class-1 component (9 px) takes class 1, though the head reads it 0.6 and the smaller (6 px) 0.99;
    with ``model.class_challenge`` the smaller does."""
    label = np.zeros((6, 8), np.int64)
    label[0:3, 0:3] = 1
    label[4:6, 5:8] = 1
    label[0:2, 6:8] = 2
    seg_out = {"logits": _logits(label, 3)}
    rgb, K = torch.zeros(1, 3, 6, 8), torch.eye(3)[None]
    heads = [[0.6, 0.4], [0.99, 0.01], [0.01, 0.99]]            # largest first: 9, 6, 4 px
    plain = image_objects(_fake_net(p_crop=heads), seg_out, rgb, None, K)
    assert [(c, int(m.sum())) for c, m, _ in plain[0]] == [(1, 9), (2, 4)]
    sure = image_objects(_fake_net(p_crop=heads, class_challenge=True), seg_out, rgb, None, K)
    assert [(c, int(m.sum())) for c, m, _ in sure[0]] == [(1, 6), (2, 4)] and sure[0][0][2] == 0.99
    assert np.array_equal(sure[0][0][1], (label == 1) & (np.arange(6)[:, None] >= 4))          # the lower one


def test_classifier_reads_the_masked_mean_and_the_max():
    clf = CropClassifier(3, 4, hidden=5)
    crop = torch.zeros(1, 3, 4, 4)
    crop[0, 2, :2, :2] = 1.0                   # the mask: the top-left quarter
    crop[0, 0, :2, :2], crop[0, 0, 3, 3] = 2.0, 7.0
    crop[0, 1] = -1.0
    feats = []
    clf.mlp[0].register_forward_hook(lambda mod, inp, out: feats.append(inp[0]))
    assert clf(crop).shape == (1, 4)
    torch.testing.assert_close(feats[0], torch.tensor([[2.0, -1.0, 7.0, -1.0]]))


def test_network_class_head_trains_in_both_phases_and_runs_at_inference(tiny):
    torch.manual_seed(0)
    cfg = tiny.config(*ZOOM, "train.object_steps=2")
    net = build_model(cfg, tiny.meta())
    batch = tiny.batch()
    res = net(batch)
    assert 0 < float(res["loss_cls"].detach()) < 5
    res["loss"].backward()
    assert all(float(p.grad.abs().sum()) > 0 for p in net.classifier.parameters())
    # the object phase: its losses have the CE and its optimiser moves the head
    objs, depth = _objs(batch), batch["depth"][:, 0].numpy()
    cache = crop_cache(net, batch)
    assert "loss_cls" in object_phase_losses(net, cache, torch.arange(len(cache)), torch.zeros(len(cache)))
    before = [p.detach().clone() for p in net.classifier.parameters()]
    run_object_phase(net, cache, cfg, seed=0)
    assert any(not torch.equal(a, p) for a, p in zip(before, net.classifier.parameters()))
    # inference: the head's probabilities for candidate crops, and whole predictions
    p = net.class_probs(objs, batch["rgb"], depth, batch["K"])
    assert p.shape == (len(objs), 2) and np.allclose(p.sum(1), 1)
    dets = net.predict(batch["rgb"], batch["depth"], batch["K"])
    assert all(0 < d.score <= 1 for lst in dets for d in lst)
    assert build_model(tiny.config(*ZOOM[:-1]), tiny.meta()).classifier is None
    # ignored without the object CNN (the paper's feature crops): nothing to classify with
    assert build_model(tiny.config("model.crop_classify=true"), tiny.meta()).classifier is None


def _votes_for(centres: dict, label: np.ndarray, W: int) -> np.ndarray:
    """(2, H, W) offsets (image widths): each pixel of region ``k`` of ``label`` votes ``centres[k]`` (u, v)."""
    H = label.shape[0]
    v, u = np.mgrid[0:H, 0:W].astype(float)
    off = np.zeros((2, H, W))
    for k, (uc, vc) in centres.items():
        m = label == k
        off[0][m], off[1][m] = (uc - u[m]) / W, (vc - v[m]) / W
    return off


def test_merge_by_centre_joins_the_fragments_of_one_object_only():
    # an object split between class 1 (rows 0-3, cols 0-3: 16 px) and class 2 (rows 0-3, col 4: 4 px), both
    # voting (2.5, 1.5); a class-2 object apart (rows 6-7, cols 6-9: 8 px) voting its own centre (7.5, 6.5)
    label = np.zeros((8, 10), np.int64)
    label[0:4, 0:4] = 1
    label[0:4, 4] = 2
    label[6:8, 6:10] = 2
    lg = _logits(label, 3)
    region = label.copy()
    region[6:8, 6:10] = 3                              # the second class-2 component votes elsewhere
    off = _votes_for({1: (2.5, 1.5), 2: (2.5, 1.5), 3: (7.5, 6.5)}, region, 10)
    cands = components_from_logits(lg, 1)[0]
    assert [int(m.sum()) for _, m, _ in cands] == [16, 8, 4]
    merged = merge_by_centre(cands, off, 0.25)
    assert [(c, int(m.sum())) for c, m, _ in merged] == [(1, 20), (2, 8)]
    whole = np.zeros(label.shape, bool)
    whole[0:4, 0:5] = True
    assert np.array_equal(merged[0][1], whole)
    # p_seg: pixel-weighted, (16 · (.6, .2) + 4 · (.2, .6)) / 20
    np.testing.assert_allclose(merged[0][2], [(16 * 0.6 + 4 * 0.2) / 20, (16 * 0.2 + 4 * 0.6) / 20], atol=1e-6)
    np.testing.assert_allclose(voted_centre(cands[2][1], off), [2.5, 1.5])
    # the 4-px piece votes 4 px off the anchor's centre: apart at frac 0.2 (box side 4: 0.8 px), joined at 1.5
    far = _votes_for({1: (2.5, 1.5), 2: (6.5, 1.5), 3: (7.5, 6.5)}, region, 10)
    assert [int(m.sum()) for _, m, _ in merge_by_centre(cands, far, 0.2)] == [16, 8, 4]
    assert [int(m.sum()) for _, m, _ in merge_by_centre(cands, far, 1.5)] == [20, 8]
    # through components_from_logits (the network's path): merge 0 leaves the components as they are
    off_t = torch.from_numpy(off)[None].float()
    assert [int(m.sum()) for _, m, _ in components_from_logits(lg, 1, off_t, 0.25)[0]] == [20, 8]
    assert [int(m.sum()) for _, m, _ in components_from_logits(lg, 1, off_t, 0.0)[0]] == [16, 8, 4]
    # the paper's rule then keeps class 1's merged mask whole
    assert [int(m.sum()) for _, m, _ in predicted_masks(lg, 1, offsets=off_t, merge=0.25)[0]] == [20, 8]
