"""Chamfer (KD-tree gather) vs brute force, PVN3D keypoint L1, parameter loss."""

import numpy as np
import torch

from sphpose_cli.model.graph.losses import (camera_facing_points, chamfer_distance,
                                            keypoint_offset_targets, kp_offset_l1_loss,
                                            param_pose_loss)


def brute_chamfer(a, b):
    d = torch.cdist(a, b)
    return d.min(1).values.mean() + d.min(0).values.mean()


def test_chamfer_equals_brute_force_with_gradients():
    gen = torch.Generator().manual_seed(0)
    for n, m in [(7, 11), (40, 25)]:
        a = torch.randn(n, 3, generator=gen, dtype=torch.float64, requires_grad=True)
        b = torch.randn(m, 3, generator=gen, dtype=torch.float64, requires_grad=True)
        fast = chamfer_distance(a, b)
        ga, gb = torch.autograd.grad(fast, (a, b))
        slow = brute_chamfer(a, b)
        sa, sb = torch.autograd.grad(slow, (a, b))
        torch.testing.assert_close(fast, slow)
        torch.testing.assert_close(ga, sa)
        torch.testing.assert_close(gb, sb)


def test_chamfer_hand_computed():
    a = torch.tensor([[0.0, 0, 0], [1, 0, 0]])
    b = torch.tensor([[0.0, 0, 0]])
    # A→B: (0 + 1)/2; B→A: 0
    assert chamfer_distance(a, b).item() == 0.5
    assert chamfer_distance(a, a).item() == 0.0


def test_kp_l1_matches_pvn3d_formula():
    pred = torch.zeros(3, 2, 3)
    target = torch.zeros(3, 2, 3)
    target[0, 0] = torch.tensor([1.0, 2.0, 3.0])   # fg vertex, keypoint 0
    target[2, 1] = torch.tensor([9.0, 9.0, 9.0])   # background vertex: ignored
    labels = torch.tensor([True, True, False])
    loss = kp_offset_l1_loss(pred, target, labels)
    # kp0: 6 / (2 vertices · 3 + 1e-3); kp1: 0 → mean
    assert abs(loss.item() - 0.5 * 6 / (6 + 1e-3)) < 1e-7
    all_fg = kp_offset_l1_loss(pred, target)
    assert abs(all_fg.item() - 0.5 * (6 / (9 + 1e-3) + 27 / (9 + 1e-3))) < 1e-6


def test_keypoint_targets_sign_and_detach():
    v = torch.tensor([[0.0, 0, 1], [1, 0, 1]], requires_grad=True)
    kp = torch.tensor([[0.0, 1, 1]])
    t = keypoint_offset_targets(v, kp)
    torch.testing.assert_close(t, torch.tensor([[[0.0, 1, 0]], [[-1.0, 1, 0]]]))
    torch.testing.assert_close(v.detach() + t[:, 0], kp.expand(2, 3))
    assert not t.requires_grad


def test_param_loss_zero_at_truth_and_translation_offset():
    pts = torch.randn(50, 3, dtype=torch.float64)
    R = torch.eye(3, dtype=torch.float64)
    t = torch.tensor([0.1, 0.2, 0.7], dtype=torch.float64)
    assert param_pose_loss(R, t, R, t, pts).item() == 0.0
    shifted = t + torch.tensor([0.0, 0.0, 0.05], dtype=torch.float64)
    assert abs(param_pose_loss(R, shifted, R, t, pts).item() - 0.05) < 1e-12


def test_camera_facing_points_on_a_sphere():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(2000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    pts = 0.05 * n
    t = np.array([0.0, 0.0, 0.5])
    out = camera_facing_points(pts, n, np.eye(3), t, 300, rng)
    assert out.shape == (300, 3)
    # the visible cap of a sphere at distance d lies in front of z = d − r²/d
    assert (out[:, 2] < 0.5 - 0.05 ** 2 / 0.5 + 1e-9).all()
