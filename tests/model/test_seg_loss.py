"""Segmentation losses: the soft Dice term against hand-computed values; CE alone at weight 0; the centre
offsets' targets and L1 loss (``seg.centre_offsets``) by hand."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from sphpose_cli.config import LossConfig
from sphpose_cli.errors import SphposeError
from sphpose_cli.model.seg_loss import (bootstrapped_ce, centre_offset_targets, offset_loss, seg_loss, seg_losses,
                                        soft_dice_loss)


def test_dice_uniform_prediction_hand_value():
    # 2 classes, 4 pixels all of class 1, uniform p = 0.5: inter 2, sum p 2, sum y 4
    logits = torch.zeros(1, 2, 2, 2)
    label = torch.ones(1, 2, 2, dtype=torch.long)
    assert math.isclose(float(soft_dice_loss(logits, label)), 1 - (2 * 2 + 1) / (2 + 4 + 1), rel_tol=1e-6)


def test_dice_perfect_prediction_near_zero_and_absent_class_ignored():
    label = torch.tensor([[[0, 1], [1, 0]]])
    logits = 50.0 * F.one_hot(label, 3).permute(0, 3, 1, 2).float()  # class 2 absent from the label
    assert float(soft_dice_loss(logits, label)) < 1e-6
    assert float(soft_dice_loss(torch.zeros(1, 3, 2, 2), torch.zeros(1, 2, 2, dtype=torch.long))) == 0.0


def test_seg_loss_is_ce_at_weight_zero_and_adds_dice():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 4, 5, 6, generator=g, requires_grad=True)
    label = torch.randint(0, 4, (2, 5, 6), generator=g)
    ce = F.cross_entropy(logits, label)
    assert torch.equal(seg_loss(logits, label, 0.0), ce)
    both = seg_loss(logits, label, 0.5)
    assert torch.allclose(both, ce + 0.5 * soft_dice_loss(logits, label))
    both.backward()
    assert logits.grad is not None and torch.isfinite(logits.grad).all()


def test_bootstrapped_ce_hand_values_and_gradient_on_the_hard_pixels_only():
    """Two classes, four pixels: logit margins 4, 0, -2, 2 for the true class give CEs log(1 + e^-m);
    the top half is the pixels of margins -2 and 0, the others get no gradient; top_k = 1 is the plain mean."""
    margins = torch.tensor([4.0, 0.0, -2.0, 2.0])
    logits = torch.stack([torch.zeros(4), margins]).reshape(1, 2, 2, 2).requires_grad_(True)
    label = torch.ones(1, 2, 2, dtype=torch.long)
    ce = [math.log1p(math.exp(-float(m))) for m in margins]
    assert math.isclose(float(bootstrapped_ce(logits, label, 1.0)), np.mean(ce), rel_tol=1e-6)
    assert torch.equal(bootstrapped_ce(logits, label, 1.0), F.cross_entropy(logits, label))
    half = bootstrapped_ce(logits, label, 0.5)
    assert math.isclose(float(half), (ce[1] + ce[2]) / 2, rel_tol=1e-6)
    half.backward()
    hit = logits.grad.abs().sum(1).flatten() > 0
    assert hit.tolist() == [False, True, True, False]
    # at least one pixel, however small the fraction
    assert math.isclose(float(bootstrapped_ce(logits.detach(), label, 1e-6)), ce[2], rel_tol=1e-6)


def test_seg_loss_mines_with_the_config_key_and_the_key_is_checked():
    g = torch.Generator().manual_seed(2)
    logits = torch.randn(2, 3, 4, 4, generator=g)
    label = torch.randint(0, 3, (2, 4, 4), generator=g)
    mined = seg_loss(logits, label, 0.5, 0.25)
    assert torch.allclose(mined, bootstrapped_ce(logits, label, 0.25) + 0.5 * soft_dice_loss(logits, label))
    # seg_losses reads the key from the loss section
    out = seg_losses({"logits": logits}, {"label": label}, 2, LossConfig(seg_dice=0.5, seg_topk=0.25))
    assert torch.allclose(out["loss_seg"], mined)
    assert float(bootstrapped_ce(logits, label, 0.25)) > float(F.cross_entropy(logits, label))
    assert LossConfig().seg_topk == 1.0
    for bad in (0.0, -0.1, 1.5):
        with pytest.raises(SphposeError, match="loss.seg_topk"):
            LossConfig(seg_topk=bad)


def _inst(mask, t):
    return {"mask": torch.as_tensor(mask), "t_m2c": torch.tensor(t, dtype=torch.float32)}


def test_centre_offset_targets_hand_values():
    # K: f = 100, c = (3, 2); the centre t = (0.01, -0.02, 0.5) projects to u = 3 + 100·0.02 = 5, v = 2 − 4 = −2
    K = torch.tensor([[[100.0, 0, 3], [0, 100.0, 2], [0, 0, 1]]])
    mask = np.zeros((4, 8), bool)
    mask[1, 2] = mask[3, 6] = True
    target, valid = centre_offset_targets([[_inst(mask, (0.01, -0.02, 0.5))]], K, 4, 8)
    assert valid.shape == (1, 4, 8) and valid[0].numpy().tolist() == mask.tolist()
    # pixel (row 1, col 2): ((5 − 2) / 8, (−2 − 1) / 8); pixel (3, 6): ((5 − 6) / 8, (−2 − 3) / 8)
    assert torch.allclose(target[0, :, 1, 2], torch.tensor([3 / 8, -3 / 8]))
    assert torch.allclose(target[0, :, 3, 6], torch.tensor([-1 / 8, -5 / 8]))
    assert float(target[0][:, ~valid[0]].abs().sum()) == 0.0


def test_offset_loss_zero_at_targets_l1_elsewhere_and_zero_without_objects():
    K = torch.tensor([[[50.0, 0, 4], [0, 50.0, 3], [0, 0, 1]]]).repeat(2, 1, 1)
    m = np.zeros((6, 8), bool)
    m[2:4, 3:6] = True
    inst = [[_inst(m, (0.0, 0.0, 1.0))], []]
    target, _ = centre_offset_targets(inst, K, 6, 8)
    off = target.clone().requires_grad_(True)
    assert offset_loss(off, inst, K).item() == 0.0
    shifted = (target + torch.tensor([0.1, -0.05]).view(1, 2, 1, 1)).requires_grad_(True)
    loss = offset_loss(shifted, inst, K)
    assert math.isclose(loss.item(), 0.15, rel_tol=1e-5)          # |0.1| + |−0.05| on every valid pixel
    loss.backward()
    assert shifted.grad[1].abs().sum() == 0 and shifted.grad[0][:, ~torch.from_numpy(m)].abs().sum() == 0
    empty = torch.zeros(1, 2, 6, 8, requires_grad=True)
    z = offset_loss(empty, [[]], K[:1])
    assert z.item() == 0.0 and z.requires_grad


def test_seg_losses_adds_the_offset_term_only_with_offsets():
    g = torch.Generator().manual_seed(1)
    logits = torch.randn(1, 3, 6, 8, generator=g)
    label = torch.zeros(1, 6, 8, dtype=torch.long)
    m = np.zeros((6, 8), bool)
    m[1:3, 1:3] = True
    batch = {"label": label, "instances": [[_inst(m, (0.0, 0.0, 1.0))]],
             "K": torch.tensor([[[50.0, 0, 4], [0, 50.0, 3], [0, 0, 1]]])}
    w = SimpleNamespace(seg_dice=0.0, seg_topk=1.0)
    assert set(seg_losses({"logits": logits}, batch, 1, w)) == {"loss_seg"}
    out = seg_losses({"logits": logits, "offsets": torch.zeros(1, 2, 6, 8)}, batch, 1, w)
    assert set(out) == {"loss_seg", "loss_offset"}
    assert torch.equal(out["loss_seg"], F.cross_entropy(logits, label))
    # the centre (4, 3) seen from pixels (1..2, 1..2): |4 − u| + |3 − v| over 8, mean over the 4 pixels
    assert math.isclose(float(out["loss_offset"]), np.mean([(4 - u + 3 - v) / 8 for u in (1, 2) for v in (1, 2)]),
                        rel_tol=1e-6)
