"""Segmentation loss: the soft Dice term against hand-computed values; CE alone at weight 0."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from sphpose_cli.model.seg_loss import seg_loss, soft_dice_loss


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
