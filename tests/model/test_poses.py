"""The pipeline pose's translation re-centred on (``centroid``, ``ray``) or fitted to (``surface``) the depth
(``model.t_align``)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from sphpose_cli.config.sections import T_ALIGN, GraphConfig
from sphpose_cli.model.poses import aligned_translation, centroid_translation, surface_translation, weighted_median

K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
R_GT, T_GT = Rotation.from_rotvec([0.5, -0.4, 0.2]).as_matrix(), np.array([0.03, -0.02, 0.7])


def _box():
    """A 10 × 6 × 3 cm box: the mesh, and 3,000 area-uniform surface points with their normals."""
    mesh = trimesh.creation.box(extents=(0.1, 0.06, 0.03))
    pts, fi = trimesh.sample.sample_surface(mesh, 3000, seed=0)
    return mesh, np.asarray(pts), np.asarray(mesh.face_normals[fi])


def _depth_view(mesh, R, t, occlude_left=False):
    """The box's depth image cast pixel by pixel (240 × 320): the masked points (camera frame,
    metres) and the mask; ``occlude_left`` hides the left half of it, as an occluder would."""
    posed = mesh.copy()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    posed.apply_transform(T)
    v, u = np.mgrid[0:240, 0:320]
    rays = np.stack([(u.ravel() - K[0, 2]) / K[0, 0], (v.ravel() - K[1, 2]) / K[1, 1], np.ones(u.size)], 1)
    loc, ray_idx, _ = posed.ray.intersects_location(np.zeros_like(rays), rays, multiple_hits=False)
    mask = np.zeros(240 * 320, bool)
    mask[ray_idx] = True
    obs = loc
    if occlude_left:
        cut = np.median(u.ravel()[ray_idx])
        keep = u.ravel()[ray_idx] > cut
        mask[ray_idx[~keep]] = False
        obs = loc[keep]
    return obs, mask.reshape(240, 320)


def test_weighted_median_by_hand():
    x = np.array([[1.0, 5.0], [2.0, 4.0], [3.0, 3.0]])
    assert np.array_equal(weighted_median(x, np.ones(3)), [2.0, 4.0])
    assert np.array_equal(weighted_median(x, np.array([1.0, 1.0, 5.0])), [3.0, 3.0])


@pytest.mark.parametrize("occlude", [False, True])
def test_depth_alignment_removes_the_bias_along_the_ray(occlude):
    mesh, model, normals = _box()
    obs, mask = _depth_view(mesh, R_GT, T_GT, occlude)
    ray = T_GT / np.linalg.norm(T_GT)
    t0 = T_GT - 0.035 * ray + [0.004, -0.004, 0.0]    # 3.5 cm too near, as a depth median puts a box
    t_ray = centroid_translation(obs, mask, K, model, normals, R_GT, t0, 0.12, along_ray=True)
    assert abs((t_ray - T_GT) @ ray) < 0.003
    ray0 = t0 / np.linalg.norm(t0)                    # the ray through the start pose's centre
    assert np.allclose(np.cross(t_ray - t0, ray0), 0, atol=1e-12)       # moved along it only
    if not occlude:       # unoccluded, the full shift finds the pose (medians of 3,000 samples: ~2 px)
        t_all = centroid_translation(obs, mask, K, model, normals, R_GT, t0, 0.12)
        assert np.linalg.norm(t_all - T_GT) < 0.007 < 0.2 * np.linalg.norm(t0 - T_GT)


def test_alignment_keeps_t_when_the_pose_shows_nothing_in_the_mask():
    mesh, model, normals = _box()
    obs, mask = _depth_view(mesh, np.eye(3), np.array([0.0, 0.0, 0.7]))
    t_far = np.array([0.5, 0.0, 0.7])                  # projects off the mask
    assert np.array_equal(centroid_translation(obs, mask, K, model, normals, np.eye(3), t_far, 0.12), t_far)


def test_surface_fit_recovers_the_translation_under_the_true_rotation():
    """``model.t_align=surface``, the rotation held, 3.6 cm off in all three axes: unoccluded, the
    fit lands on the pose (< 1 mm); with the left half hidden the depth no longer shows where the
    box ends on that side (every observed point also lies on the box slid a few mm along its face),
    so it stays within 8 mm, where the median re-centring is 2.5 cm off."""
    mesh, model, normals = _box()
    g = GraphConfig(icp_max_corr_m=0.02, icp_max_iter=50, icp_start_corr_m=0.05)
    t0 = T_GT + np.array([0.02, -0.015, -0.025])
    obs, _ = _depth_view(mesh, R_GT, T_GT)
    assert np.linalg.norm(surface_translation(obs, model, normals, R_GT, t0, g) - T_GT) < 0.001
    obs, mask = _depth_view(mesh, R_GT, T_GT, occlude_left=True)
    err = np.linalg.norm(surface_translation(obs, model, normals, R_GT, t0, g) - T_GT)
    err_median = np.linalg.norm(centroid_translation(obs, mask, K, model, normals, R_GT, t0, 0.12) - T_GT)
    assert err < 0.008 < 0.5 * err_median


def test_surface_fit_keeps_t_without_pairs_in_reach():
    mesh, model, normals = _box()
    obs, _ = _depth_view(mesh, R_GT, T_GT)
    g = GraphConfig(icp_max_corr_m=0.02, icp_max_iter=50, icp_start_corr_m=0.05)
    t_far = T_GT + np.array([0.3, 0.0, 0.0])                        # 30 cm away: no pair within 5 cm
    assert np.array_equal(surface_translation(obs, model, normals, R_GT, t_far, g), t_far)


def test_ray_then_surface_reaches_a_start_beyond_the_surface_fit():
    """``model.t_align=ray_surface``: a start 9 cm too near along the ray and 1 cm aside (the demo's
    large print boxes) is beyond the surface fit's 5 cm reach, so ``surface`` alone stays centimetres
    off; re-centred along the ray first, the surface fit lands on the pose (< 1 mm). Before ICP
    both ``*surface`` values are the ray's re-centring."""
    mesh, model, normals = _box()
    obs, mask = _depth_view(mesh, R_GT, T_GT)
    g = GraphConfig(icp_max_corr_m=0.02, icp_max_iter=50, icp_start_corr_m=0.05)
    ray = T_GT / np.linalg.norm(T_GT)
    t0 = T_GT - 0.09 * ray + np.cross(ray, [0.0, 1.0, 0.0]) * 0.01
    args = (obs, mask, K, model, normals, R_GT, t0, 0.12, np.zeros(3), g)
    err = {how: np.linalg.norm(aligned_translation(how, False, *args) - T_GT) for how in T_ALIGN}
    assert err["ray_surface"] < 0.001 and err["surface"] > 0.02 and err["none"] > 0.08
    t_ray = aligned_translation("ray", True, *args)
    for how in ("surface", "ray_surface"):
        assert np.array_equal(aligned_translation(how, True, *args), t_ray)
