"""The object stage's losses, N objects at once: Chamfer (KD-tree gather) vs brute force,
PVN3D keypoint L1, the ADD / ADD-S point loss."""

import pytest
import torch

from sphpose_cli.model.graph.losses import (chamfer_distance, keypoint_offset_targets, kp_offset_l1_loss,
                                            pose_point_loss)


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


def test_chamfer_of_n_objects_is_each_objects():
    gen = torch.Generator().manual_seed(1)
    a = torch.randn(3, 9, 3, generator=gen, dtype=torch.float64)
    b = torch.randn(3, 5, 3, generator=gen, dtype=torch.float64)
    got = chamfer_distance(a, b)
    assert got.shape == (3,)
    for i in range(3):
        torch.testing.assert_close(got[i], brute_chamfer(a[i], b[i]), rtol=0, atol=1e-12)


def test_kp_l1_matches_pvn3d_formula():
    pred = torch.zeros(1, 3, 2, 3)
    target = torch.zeros(1, 3, 2, 3)
    target[0, 0, 0] = torch.tensor([1.0, 2.0, 3.0])   # fg vertex, keypoint 0
    target[0, 2, 1] = torch.tensor([9.0, 9.0, 9.0])   # background vertex: ignored
    labels = torch.tensor([[True, True, False]])
    loss = kp_offset_l1_loss(pred, target, labels)
    # kp0: 6 / (2 vertices · 3 + 1e-3); kp1: 0 → mean
    assert loss.item() == pytest.approx(0.5 * 6 / (6 + 1e-3), rel=1e-6)
    all_fg = kp_offset_l1_loss(pred, target, torch.ones(1, 3, dtype=torch.bool))
    assert all_fg.item() == pytest.approx(0.5 * (6 / (9 + 1e-3) + 27 / (9 + 1e-3)), rel=1e-6)


def test_kp_l1_is_the_mean_of_the_objects_and_zero_without_foreground():
    pred = torch.zeros(2, 2, 1, 3)
    target = torch.zeros(2, 2, 1, 3)
    target[0, 0, 0] = torch.tensor([3.0, 0.0, 0.0])    # object 0: |3| over 1 fg vertex · 3 coords
    target[1, :, 0] = 5.0                             # object 1 has no foreground vertex
    labels = torch.tensor([[True, False], [False, False]])
    assert kp_offset_l1_loss(pred, target, labels).item() == pytest.approx(0.5 * 3 / (3 + 1e-3), rel=1e-6)


def test_keypoint_targets_sign_and_detach():
    v = torch.tensor([[[0.0, 0, 1], [1, 0, 1]]], requires_grad=True)        # N = 1, V = 2
    kp = torch.tensor([[[0.0, 1, 1]]])                                     # K + 1 = 1
    t = keypoint_offset_targets(v, kp)
    assert t.shape == (1, 2, 1, 3)
    torch.testing.assert_close(t[0], torch.tensor([[[0.0, 1, 0]], [[-1.0, 1, 0]]]))
    torch.testing.assert_close(v.detach()[0] + t[0, :, 0], kp[0].expand(2, 3))
    assert not t.requires_grad


def test_pose_point_loss_add_and_adds():
    pts = torch.tensor([[[1.0, 0, 0], [-1.0, 0, 0]]])
    Rz = torch.tensor([[[-1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]]])      # 180° about z swaps the points
    I3, t0 = torch.eye(3)[None], torch.zeros(1, 3)
    d = torch.tensor([2.0])
    assert float(pose_point_loss(Rz, t0, I3, t0, pts, torch.tensor([False]), d)) == pytest.approx(1.0)
    assert float(pose_point_loss(Rz, t0, I3, t0, pts, torch.tensor([True]), d)) == pytest.approx(0.0)
    t1 = torch.tensor([[0.0, 0.0, 0.5]])
    assert float(pose_point_loss(I3, t1, I3, t0, pts, torch.tensor([True]), d)) == pytest.approx(0.25)


def test_pose_point_loss_of_n_objects_is_the_mean_of_each():
    """Mixed symmetric / non-symmetric objects: the mean of the N = 1 losses."""
    gen = torch.Generator().manual_seed(0)
    R = torch.linalg.qr(torch.randn(3, 3, 3, generator=gen, dtype=torch.float64))[0]
    R_gt = torch.linalg.qr(torch.randn(3, 3, 3, generator=gen, dtype=torch.float64))[0]
    t, t_gt = torch.randn(3, 3, generator=gen, dtype=torch.float64), torch.zeros(3, 3, dtype=torch.float64)
    pts = torch.randn(3, 20, 3, generator=gen, dtype=torch.float64)
    sym = torch.tensor([True, False, True])
    diam = torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64)
    one = [pose_point_loss(R[i:i + 1], t[i:i + 1], R_gt[i:i + 1], t_gt[i:i + 1], pts[i:i + 1], sym[i:i + 1],
                           diam[i:i + 1]) for i in range(3)]
    torch.testing.assert_close(pose_point_loss(R, t, R_gt, t_gt, pts, sym, diam), torch.stack(one).mean())
    # ADD-S ≤ ADD for the symmetric ones (the nearest point is at most the corresponding one)
    add = pose_point_loss(R[:1], t[:1], R_gt[:1], t_gt[:1], pts[:1], torch.tensor([False]), diam[:1])
    assert one[0] <= add
