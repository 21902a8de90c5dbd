"""Kabsch/Umeyama, robust keypoint fit, PnP, ICP (numpy vs Open3D)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sphpose_cli.geometry.camera import project, transform_points
from sphpose_cli.geometry.rotations import angle_between, random_rotations
from sphpose_cli.model.graph.fitting import (fit_pose, fit_pose_pnp, fit_pose_rgb, icp, icp_radii, kabsch,
                                             open3d_available, project_keypoints)

K = np.array([[572.4, 0, 325.3], [0, 573.6, 242.0], [0, 0, 1]])


def pose(rng):
    return random_rotations(1, rng)[0], np.array([0.05, -0.03, 0.8]) + rng.normal(0, 0.02, 3)


def test_noiseless_keypoints_recover_pose(rng):
    for _ in range(5):
        R, t = pose(rng)
        kp_m = rng.uniform(-0.08, 0.08, size=(9, 3))
        for thr in (None, 0.01):
            R_est, t_est = fit_pose(kp_m, transform_points(kp_m, R, t), inlier_m=thr)
            assert np.abs(R_est - R).max() < 1e-6 and np.abs(t_est - t).max() < 1e-6


def test_reflection_fix_gives_proper_rotation(rng):
    src = rng.normal(size=(10, 3))
    dst = src * np.array([1.0, 1.0, -1.0])           # a mirror: best orthogonal map has det −1
    R, _ = kabsch(src, dst)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_weighted_kabsch_ignores_zero_weight(rng):
    R, t = pose(rng)
    src = rng.normal(size=(6, 3)) * 0.1
    dst = transform_points(src, R, t)
    dst[0] += 5.0
    w = np.array([0.0, 1, 1, 1, 1, 1])
    R_est, t_est = kabsch(src, dst, w)
    np.testing.assert_allclose(R_est, R, atol=1e-9)
    np.testing.assert_allclose(t_est, t, atol=1e-9)


def test_robust_fit_rejects_outlier_keypoints(rng):
    R, t = pose(rng)
    kp_m = rng.uniform(-0.08, 0.08, size=(9, 3))
    kp_c = transform_points(kp_m, R, t)
    kp_c[[2, 6]] += [[0.05, 0.0, 0.0], [0.0, -0.04, 0.03]]
    R_ls, _ = fit_pose(kp_m, kp_c)
    R_rb, t_rb = fit_pose(kp_m, kp_c, inlier_m=0.01)
    assert np.abs(R_rb - R).max() < 1e-6 and np.abs(t_rb - t).max() < 1e-6
    assert np.abs(R_ls - R).max() > 1e-3            # plain least squares is pulled away


def test_pnp_recovers_pose_from_exact_projections(rng):
    for _ in range(3):
        R, t = pose(rng)
        kp_m = rng.uniform(-0.08, 0.08, size=(9, 3))
        uv = project(transform_points(kp_m, R, t), K)
        R_est, t_est = fit_pose_pnp(kp_m, uv, K)
        assert angle_between(R_est, R) < 1e-6 and np.abs(t_est - t).max() < 1e-6


def test_pnp_with_one_outlier_and_project_keypoints(rng):
    R, t = pose(rng)
    kp_m = rng.uniform(-0.08, 0.08, size=(9, 3))
    kp_c = transform_points(kp_m, R, t)
    uv = project_keypoints(kp_c, K)
    np.testing.assert_allclose(uv, project(kp_c, K))
    uv[4] += [40.0, -25.0]
    R_est, t_est = fit_pose_pnp(kp_m, uv, K, reproj_px=3.0)
    assert angle_between(R_est, R) < 1e-6 and np.abs(t_est - t).max() < 1e-6


def test_rgb_fit_keeps_pnp_when_votes_agree_and_rejects_a_far_pnp_depth(rng):
    R, t = pose(rng)
    kp_m = rng.uniform(-0.08, 0.08, size=(9, 3))
    kp_m[-1] = 0.0                                     # the centre keypoint is last
    kp_c = transform_points(kp_m, R, t)
    R_est, t_est = fit_pose_rgb(kp_m, kp_c, K)         # consistent votes: the PnP pose
    assert angle_between(R_est, R) < 1e-6 and np.abs(t_est - t).max() < 1e-6
    # Votes whose 2D projections say depth z but whose 3D positions sit at z / 3 (as the
    # plane-initialised graph can vote): PnP recovers z, the guard rejects it (3x > 2x) and
    # returns the least-squares fit of the 3D votes instead.
    near = kp_c / 3.0
    R_fb, t_fb = fit_pose_rgb(kp_m, near, K, max_depth_ratio=2.0)
    R_ls, t_ls = fit_pose(kp_m, near)
    np.testing.assert_allclose(R_fb, R_ls, atol=1e-9)
    np.testing.assert_allclose(t_fb, t_ls, atol=1e-9)
    assert abs(t_fb[2] - t[2] / 3.0) < 0.05
    # a looser guard keeps the PnP depth
    _, t_keep = fit_pose_rgb(kp_m, near, K, max_depth_ratio=4.0)
    assert abs(t_keep[2] - t[2]) < 1e-3


def _icp_case(rng):
    model = rng.uniform(-0.05, 0.05, size=(1500, 3)) * [1.0, 0.6, 0.3]
    R, t = pose(rng)
    dst = transform_points(model, R, t)
    dR = Rotation.from_rotvec([0.02, -0.025, 0.01]).as_matrix()    # ~2 degrees, then ~5 mm
    return model, dst, R, t, dR @ R, t + [0.004, -0.002, 0.003]


def test_icp_numpy_recovers_small_perturbation(rng):
    model, dst, R, t, R0, t0 = _icp_case(rng)
    R_est, t_est = icp(model, dst, R0, t0, max_corr_m=0.02, max_iter=60, backend="numpy")
    assert angle_between(R_est, R) < 1e-4 and np.abs(t_est - t).max() < 1e-4


def test_icp_radii_shrink_geometrically_then_hold():
    r = icp_radii(0.01, 10, 0.08)                    # h = 5: 8, 8·(1/8)^(1/5), ..., 1 cm, then 1 cm
    assert r.shape == (10,) and r[0] == pytest.approx(0.08) and np.allclose(r[5:], 0.01)
    assert np.allclose(r[1:6] / r[:5], (0.01 / 0.08) ** 0.2)
    assert np.allclose(icp_radii(0.02, 7), 0.02) and np.allclose(icp_radii(0.02, 7, 0.01), 0.02)


def test_icp_coarse_to_fine_recovers_what_a_fixed_radius_cannot(rng):
    # a 3 cm cube's surface, the pose 6 cm off across the ray (3 cm between their nearest faces): within 2 cm no
    # point finds a partner, so nothing moves; a radius shrinking from 8 cm pulls it in
    face = rng.uniform(-0.015, 0.015, size=(6, 300, 3))
    for f in range(6):
        face[f, :, f // 2] = 0.015 * (1 if f % 2 else -1)
    model = face.reshape(-1, 3)
    R, t = Rotation.from_rotvec([0.1, -0.2, 0.05]).as_matrix(), np.array([0.0, 0.0, 0.8])
    dst = transform_points(model, R, t)
    t0 = t + [0.06, 0.0, 0.0]
    _, t_fix = icp(model, dst, R, t0, 0.02, 60, backend="numpy")
    R_c2f, t_c2f = icp(model, dst, R, t0, 0.02, 60, backend="numpy", start_corr_m=0.08)
    assert np.abs(t_fix - t0).max() < 1e-9
    assert angle_between(R_c2f, R) < 1e-3 and np.abs(t_c2f - t).max() < 1e-3


@pytest.mark.skipif(not open3d_available(), reason="open3d not installed (extra sphpose_cli[open3d])")
def test_icp_open3d_agrees_with_numpy(rng):
    model, dst, R, t, R0, t0 = _icp_case(rng)
    R_np, t_np = icp(model, dst, R0, t0, 0.02, 60, backend="numpy")
    R_o3, t_o3 = icp(model, dst, R0, t0, 0.02, 60, backend="open3d")
    assert angle_between(R_np, R_o3) < 1e-4 and np.abs(t_np - t_o3).max() < 1e-4


def _slab(rng, n=400):
    """A 10 × 6 × 3 cm box's surface points and outward normals, model frame."""
    half = np.array([0.05, 0.03, 0.015])
    pts, nrm = [], []
    for ax in range(3):
        for sgn in (-1.0, 1.0):
            p = rng.uniform(-half, half, size=(n, 3))
            p[:, ax] = sgn * half[ax]
            pts.append(p)
            nrm.append(np.tile(np.eye(3)[ax] * sgn, (n, 1)))
    return np.concatenate(pts), np.concatenate(nrm)


def test_icp_to_the_visible_surface_escapes_the_far_side_trap(rng):
    # the depth sees the slab's front face (z = −1.5 cm, model frame) at 0.785 m; the start pose is
    # 2.6 cm too near the camera, which puts the model's far face 4 mm from the seen surface:
    # matched to all model points the fit settles there, 3 cm off; matched to the faces that face
    # the camera (coarse to fine, the near face is 2.6 cm away) it finds the true pose
    from types import SimpleNamespace

    from sphpose_cli.geometry.camera import facing_camera
    from sphpose_cli.model.poses import icp_to_depth

    model, normals = _slab(rng)
    R, t = np.eye(3), np.array([0.0, 0.0, 0.8])
    obs = transform_points(model[normals[:, 2] < -0.5], R, t)
    t0 = t + [0.0, 0.0, -0.026]
    g = SimpleNamespace(icp_max_corr_m=0.02, icp_max_iter=60, icp_start_corr_m=0.05, icp_visible=False)
    _, t_all = icp_to_depth(obs, model, R, t0, g, normals)
    assert abs(t_all[2] - t[2]) > 0.02
    g.icp_visible = True
    R_vis, t_vis = icp_to_depth(obs, model, R, t0, g, normals)
    assert angle_between(R_vis, R) < 1e-3 and np.abs(t_vis - t).max() < 1e-3
    facing = facing_camera(normals, model, R, t)       # seen from (0, 0, −0.8): the near face only
    assert facing.sum() == 400 and facing[normals[:, 2] < -0.5].all()
