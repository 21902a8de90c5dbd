"""Per-object pieces with hand-computed values: crops, baseline decoding and its reference
depth, predicted masks, visible surface points, meta round trip."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sphpose_cli.geometry.rotations import random_rotations
from sphpose_cli.model.crops import crop_maps, mask_boxes, uv_to_crop
from sphpose_cli.model.heads import baseline_pose, reference_depth
from sphpose_cli.model.masks import depth_consistent_mask, masks_from_logits, predicted_masks
from sphpose_cli.model.meta import DatasetMeta, visible_surface_points


def test_mask_boxes_hand_values():
    m = np.zeros((20, 30), bool)
    m[4:8, 10:20] = True            # cols 10..19, rows 4..7 → box u 9.5..19.5, v 3.5..7.5
    (cu, cv, side), = mask_boxes([m], margin=0.25)
    assert (cu, cv, side) == (14.5, 5.5, 15.0)


def test_crop_of_a_ramp_is_the_ramp():
    H, W = 12, 16
    u = torch.arange(W, dtype=torch.float32).expand(H, W)
    maps = torch.stack([u, u.T.new_tensor(np.arange(H, dtype=np.float32)[:, None].repeat(W, 1))])[None]
    box = torch.tensor([[7.0, 5.0, 4.0]])                 # 4 px square centred at (7, 5), 4 cells
    c = crop_maps(maps, torch.tensor([0]), box, 4)
    assert torch.allclose(c[0, 0, 0], torch.tensor([5.5, 6.5, 7.5, 8.5]))   # cell centres u
    assert torch.allclose(c[0, 1, :, 0], torch.tensor([3.5, 4.5, 5.5, 6.5]))


def test_crop_of_a_half_resolution_map_addresses_image_pixels():
    """A (h, w) = (H/2, W/2) map of the same image, cropped with image_hw=(H, W), gives the
    full-resolution crop: the linear ramps u, v are reproduced exactly away from the border."""
    H, W = 24, 32
    u_half = (2 * torch.arange(W // 2, dtype=torch.float32) + 0.5).expand(H // 2, W // 2)   # centres 0.5, 2.5, ...
    v_half = (2 * torch.arange(H // 2, dtype=torch.float32) + 0.5)[:, None].expand(H // 2, W // 2)
    box = torch.tensor([[15.0, 11.0, 8.0]])
    c = crop_maps(torch.stack([u_half, v_half])[None], torch.tensor([0]), box, 4, image_hw=(H, W))
    assert torch.allclose(c[0, 0, 0], torch.tensor([12.0, 14.0, 16.0, 18.0]), atol=1e-5)
    assert torch.allclose(c[0, 1, :, 0], torch.tensor([8.0, 10.0, 12.0, 14.0]), atol=1e-5)


def test_uv_to_crop_maps_the_box_to_the_unit_square():
    boxes = torch.tensor([[10.0, 20.0, 8.0], [0.0, 0.0, 2.0]])
    uv = torch.tensor([[[10.0, 20.0], [14.0, 16.0]], [[1.0, -1.0], [0.5, 0.0]]])
    torch.testing.assert_close(uv_to_crop(uv, boxes), torch.tensor([[[0.0, 0.0], [1.0, -1.0]],
                                                                     [[1.0, -1.0], [0.5, 0.0]]]))


def test_baseline_pose_decoding():
    K = torch.tensor([[[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]]])
    p = torch.tensor([[1.0, 0, 0, 0, 1, 0, 0.5, 0, np.log(2.0)]], dtype=torch.float32)
    R, t = baseline_pose(p, torch.tensor([[50.0, 40.0, 20.0]]), torch.tensor([0.3]), K)
    # centre moves half a half-side right: u = 55; z = 0.3·2; x = (55−50)/100·0.6
    assert torch.allclose(t, torch.tensor([[0.03, 0.0, 0.6]]), atol=1e-6)
    assert torch.allclose(R[0], torch.eye(3), atol=1e-6)   # at the principal point R_ray = I


def test_baseline_pose_off_axis_uses_the_ray_rotation():
    """An allocentric identity at a crop right of the principal point is turned by the ray's
    rotation: the camera-frame z axis of the object points along the crop's viewing ray."""
    K = torch.tensor([[[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]]])
    p = torch.tensor([[1.0, 0, 0, 0, 1, 0, 0, 0, 0]])
    R, t = baseline_pose(p, torch.tensor([[150.0, 40.0, 20.0]]), torch.tensor([0.5]), K)
    ray = torch.tensor([1.0, 0.0, 1.0]) / 2 ** 0.5
    torch.testing.assert_close(R[0, :, 2], ray)
    torch.testing.assert_close(t[0], torch.tensor([0.5, 0.0, 0.5]))       # x = (150 − 50)/100 · 0.5


def test_reference_depth_median_then_size_prior():
    mask = np.zeros((4, 4), bool)
    mask[1:3, 1:3] = True
    depth = np.zeros((4, 4))
    depth[1, 1], depth[1, 2], depth[2, 1] = 0.4, 0.6, 0.5                  # one mask pixel invalid (0)
    assert reference_depth(mask, depth, 0.1, 24.0, 500.0, 0.1) == 0.5
    # without depth (or none valid): fx · diameter / (side / (1 + 2 margin)) = 500 · 0.1 / 20
    assert reference_depth(mask, None, 0.1, 24.0, 500.0, 0.1) == pytest.approx(2.5)
    assert reference_depth(mask, np.zeros((4, 4)), 0.1, 24.0, 500.0, 0.1) == pytest.approx(2.5)


def test_masks_from_logits_largest_component_and_score():
    logits = torch.zeros(1, 3, 6, 8)
    logits[0, 0] = 5.0                                                      # background
    logits[0, 1, 0:2, 0:2] = 10.0                                          # class 1: 4 px ...
    logits[0, 1, 4:6, 5:8] = 10.0                                          # ... and 6 px: kept
    logits[0, 2, 0, 7] = 10.0                                              # class 2: 1 px < min_px
    (dets,) = masks_from_logits(logits, min_px=2)
    assert [c for c, _, _ in dets] == [1]
    c, m, score = dets[0]
    assert m.sum() == 6 and m[4:6, 5:8].all()
    assert score == pytest.approx(float(torch.softmax(torch.tensor([5.0, 10.0, 0.0]), 0)[1]))


def test_depth_consistent_mask_drops_the_bleed_and_keeps_invalid_depth():
    mask = np.ones((4, 5), bool)
    depth = np.full((4, 5), 0.5)
    depth[:, 4] = 0.9                                                       # a neighbour behind
    depth[0, 0] = 0.0                                                       # invalid: kept
    keep = depth_consistent_mask(mask, depth, band_m=0.05, min_px=3)
    assert keep[:, :4].all() and not keep[:, 4].any()
    assert depth_consistent_mask(mask, depth, band_m=0.05, min_px=19) is mask   # too few survive
    (dets,) = predicted_masks(_one_class_logits(mask), 3, depth[None], {1: 0.05})
    assert np.array_equal(dets[0][1], keep)
    (raw,) = predicted_masks(_one_class_logits(mask), 3)
    assert raw[0][1].all()


def _one_class_logits(mask):
    lg = torch.zeros(1, 2, *mask.shape)
    lg[0, 1][torch.from_numpy(mask)] = 10.0
    return lg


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
