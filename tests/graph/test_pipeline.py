"""Graph input → exact keypoint offsets → voting → fit: the pose comes back (with and without
depth)."""

import numpy as np

from sphpose_cli.geometry.camera import transform_points
from sphpose_cli.geometry.rotations import angle_between, random_rotations
from sphpose_cli.model.graph import (GraphConfig, build_graph_input, fit_pose, fit_pose_pnp,
                                     object_keypoints, project_keypoints, vote_keypoints)

K = np.array([[300.0, 0, 80], [0, 300, 60], [0, 0, 1]])


def _case(seed):
    rng = np.random.default_rng(seed)
    model = rng.uniform(-0.05, 0.05, size=(400, 3))
    kp_m = object_keypoints(model, 8, seed=0)
    R, t = random_rotations(1, rng)[0], np.array([0.01, -0.01, 0.6])
    yy, xx = np.mgrid[:120, :160]
    mask = ((xx - 80) / 30) ** 2 + ((yy - 60) / 25) ** 2 < 1
    depth = np.where(mask, 0.58, 0.0)
    return kp_m, R, t, mask, depth


def test_noiseless_offsets_give_the_pose_with_depth():
    cfg = GraphConfig.for_profile("mini")
    kp_m, R, t, mask, depth = _case(0)
    g = build_graph_input(mask, K, depth, 0.8, cfg, np.random.default_rng(0))
    kp_c = transform_points(kp_m, R, t)
    off = kp_c[None] - g.vertices_xyz[:, None]
    votes = vote_keypoints(g.vertices_xyz, off, cfg, voters=g.in_mask)
    np.testing.assert_allclose(votes, kp_c, atol=1e-9)
    R_est, t_est = fit_pose(kp_m, votes, inlier_m=cfg.fit_inlier_m)
    assert np.abs(R_est - R).max() < 1e-6 and np.abs(t_est - t).max() < 1e-6


def test_noiseless_offsets_give_the_pose_without_depth():
    cfg = GraphConfig.for_profile("mini")
    kp_m, R, t, mask, _ = _case(1)
    g = build_graph_input(mask, K, None, 0.8, cfg, np.random.default_rng(0))
    kp_c = transform_points(kp_m, R, t)
    votes = vote_keypoints(g.vertices_xyz, kp_c[None] - g.vertices_xyz[:, None], cfg)
    R_est, t_est = fit_pose_pnp(kp_m, project_keypoints(votes, K), K)
    assert angle_between(R_est, R) < 1e-6 and np.abs(t_est - t).max() < 1e-6
