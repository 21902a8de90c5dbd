"""Per-object pieces with hand-computed values: crops, ray rotations, baseline decoding,
point losses, stratified sampling, visible surface points, meta round trip."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sphpose_cli.geometry.rotations import random_rotations
from sphpose_cli.model import instances as I
from sphpose_cli.model.batched_graph import stratified_mask_samples
from sphpose_cli.model.graph import kp_offset_l1_loss
from sphpose_cli.model.graph.sampling import points_in_mask
from sphpose_cli.model.meta import DatasetMeta, visible_surface_points


def test_mask_boxes_hand_values():
    m = np.zeros((20, 30), bool)
    m[4:8, 10:20] = True            # cols 10..19, rows 4..7 → box u 9.5..19.5, v 3.5..7.5
    (cu, cv, side), = I.mask_boxes([m], margin=0.25)
    assert (cu, cv, side) == (14.5, 5.5, 15.0)


def test_crop_of_a_ramp_is_the_ramp():
    H, W = 12, 16
    u = torch.arange(W, dtype=torch.float32).expand(H, W)
    maps = torch.stack([u, u.T.new_tensor(np.arange(H, dtype=np.float32)[:, None].repeat(W, 1))])[None]
    box = torch.tensor([[7.0, 5.0, 4.0]])                 # 4 px square centred at (7, 5), 4 cells
    c = I.crop_maps(maps, torch.tensor([0]), box, 4)
    assert torch.allclose(c[0, 0, 0], torch.tensor([5.5, 6.5, 7.5, 8.5]))   # cell centres u
    assert torch.allclose(c[0, 1, :, 0], torch.tensor([3.5, 4.5, 5.5, 6.5]))


def test_crop_of_a_half_resolution_map_addresses_image_pixels():
    """A (h, w) = (H/2, W/2) map of the same image, cropped with image_hw=(H, W), gives the
    full-resolution crop: the linear ramps u, v are reproduced exactly away from the border."""
    H, W = 24, 32
    u_half = (2 * torch.arange(W // 2, dtype=torch.float32) + 0.5).expand(H // 2, W // 2)   # centres 0.5, 2.5, ...
    v_half = (2 * torch.arange(H // 2, dtype=torch.float32) + 0.5)[:, None].expand(H // 2, W // 2)
    box = torch.tensor([[15.0, 11.0, 8.0]])
    c = I.crop_maps(torch.stack([u_half, v_half])[None], torch.tensor([0]), box, 4, image_hw=(H, W))
    assert torch.allclose(c[0, 0, 0], torch.tensor([12.0, 14.0, 16.0, 18.0]), atol=1e-5)
    assert torch.allclose(c[0, 1, :, 0], torch.tensor([8.0, 10.0, 12.0, 14.0]), atol=1e-5)


def test_ray_rotation_turns_the_axis_onto_the_ray():
    K = torch.tensor([[100.0, 0, 32], [0, 120.0, 24], [0, 0, 1]]).expand(3, 3, 3)
    uv = torch.tensor([[32.0, 24.0], [80.0, 3.0], [0.0, 40.0]])
    R = I.ray_rotation(uv, K)
    d = torch.stack([(uv[:, 0] - 32) / 100, (uv[:, 1] - 24) / 120, torch.ones(3)], 1)
    d = d / d.norm(dim=1, keepdim=True)
    assert torch.allclose(R[:, :, 2], d, atol=1e-6)
    assert torch.allclose(R[0], torch.eye(3))
    assert torch.allclose(R @ R.transpose(1, 2), torch.eye(3).expand(3, 3, 3), atol=1e-6)
    assert torch.allclose(torch.det(R), torch.ones(3), atol=1e-6)


def test_baseline_pose_decoding():
    K = torch.tensor([[[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]]])
    p = torch.tensor([[1.0, 0, 0, 0, 1, 0, 0.5, 0, np.log(2.0)]], dtype=torch.float32)
    R, t = I.baseline_pose(p, torch.tensor([[50.0, 40.0, 20.0]]), torch.tensor([0.3]), K)
    # centre moves half a half-side right: u = 55; z = 0.3·2; x = (55−50)/100·0.6
    assert torch.allclose(t, torch.tensor([[0.03, 0.0, 0.6]]), atol=1e-6)
    assert torch.allclose(R[0], torch.eye(3), atol=1e-6)   # at the principal point R_ray = I


def test_pose_point_loss_add_and_adds():
    pts = torch.tensor([[[1.0, 0, 0], [-1.0, 0, 0]]])
    Rz = torch.tensor([[[-1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]]])      # 180° about z swaps the points
    I3, t0 = torch.eye(3)[None], torch.zeros(1, 3)
    d = torch.tensor([2.0])
    assert float(I.pose_point_loss(Rz, t0, I3, t0, pts, torch.tensor([False]), d)) == pytest.approx(1.0)
    assert float(I.pose_point_loss(Rz, t0, I3, t0, pts, torch.tensor([True]), d)) == pytest.approx(0.0)
    t1 = torch.tensor([[0.0, 0.0, 0.5]])
    assert float(I.pose_point_loss(I3, t1, I3, t0, pts, torch.tensor([True]), d)) == pytest.approx(0.25)


def test_batched_kp_loss_equals_the_graph_packages():
    g = torch.Generator().manual_seed(0)
    pred, tgt = torch.randn(3, 7, 5, 3, generator=g), torch.randn(3, 7, 5, 3, generator=g)
    lab = torch.rand(3, 7, generator=g) > 0.4
    ref = torch.stack([kp_offset_l1_loss(pred[i], tgt[i], lab[i]) for i in range(3)]).mean()
    assert torch.allclose(I.kp_l1_batched(pred, tgt, lab), ref)


def test_stratified_samples_are_on_the_mask_and_spread(rng):
    m = np.zeros((60, 80), bool)
    m[10:50, 5:70] = True
    m[20:30, 20:40] = False
    p = stratified_mask_samples(m, 150, rng)
    assert p.shape == (150, 2) and points_in_mask(p, m).all()
    from scipy.spatial import cKDTree
    d, _ = cKDTree(p).query(p, k=2)
    assert d[:, 1].min() > 0.3 and d[:, 1].mean() > 0.6 * np.sqrt(m.sum() / 150)   # well spread
    tiny = np.zeros((5, 5), bool)
    tiny[2, 2] = True
    assert points_in_mask(stratified_mask_samples(tiny, 10, rng), tiny).all()
    assert np.array_equal(stratified_mask_samples(m, 50, np.random.default_rng(1)),
                          stratified_mask_samples(m, 50, np.random.default_rng(1)))


def test_visible_points_of_a_cube_are_its_front_faces(rng, tiny):
    pts, nrm = tiny.box_points((0.05, 0.05, 0.05), 3000, rng)
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    t = np.array([0.0, 0.0, 0.6])
    vis = visible_surface_points(pts, nrm, np.eye(3), t, K, 400, rng, 0.173)
    assert vis.shape == (400, 3)
    assert np.allclose(vis[:, 2], 0.55)                 # only the face z = −5 cm (towards camera)
    R = random_rotations(1, rng)[0]
    x = pts @ R.T + t
    front = np.einsum("ij,ij->i", nrm @ R.T, -x) > 0
    vis = visible_surface_points(pts, None, R, t, K, 3000, rng, 0.173)   # z-buffer only
    # which input points were kept (sampling with replacement from the visible ones)
    _, idx = __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(x).query(vis)
    # the back faces are hidden but for grazing points at the silhouette (within the tolerance)
    assert front[idx].mean() > 0.85
    assert front[np.unique(idx)].sum() > 0.5 * front.sum()   # and most front points survive


def test_meta_round_trip(tiny):
    m = tiny.meta()
    back = DatasetMeta.from_dict(m.to_dict())
    assert back.obj_ids == m.obj_ids and back.symmetric == m.symmetric and back.image_size == m.image_size
    assert np.array_equal(back.keypoints[5], m.keypoints[5])
    assert np.array_equal(back.model_normals[1], m.model_normals[1])
    assert m.cls_of(5) == 2 and m.obj_of(2) == 5 and m.num_classes == 3 and m.is_symmetric(5)
