"""MeanShift keypoint voting with outliers (paper §4.1, PVN3D's MeanShiftTorch)."""

import numpy as np
import torch

from sphpose_cli.model.graph import GraphConfig, meanshift_mode, vote_keypoints


def test_meanshift_finds_the_dense_mode_despite_outliers():
    rng = np.random.default_rng(0)
    truth = np.array([0.1, -0.05, 0.7])
    inl = truth + rng.normal(0, 0.005, size=(300, 3))
    out = rng.uniform(-0.5, 0.5, size=(400, 3)) + [0, 0, 0.7]   # 57 % outliers
    bw = 0.02
    mode = meanshift_mode(np.concatenate([out, inl]), bw, np.random.default_rng(1),
                          cap=500, n_seeds=64)
    assert np.linalg.norm(mode - truth) < bw / 4


def test_meanshift_single_point_and_identical_votes_exact():
    p = np.array([[0.3, 0.2, 0.9]])
    np.testing.assert_array_equal(meanshift_mode(p, 0.05, np.random.default_rng(0)), p[0])
    v = np.repeat(p, 50, axis=0)
    np.testing.assert_allclose(meanshift_mode(v, 0.05, np.random.default_rng(0)), p[0], atol=1e-15)


def test_vote_keypoints_recovers_keypoints_with_outlier_vertices():
    cfg = GraphConfig.for_profile("mini", vote_bandwidth_m=0.03)
    rng = np.random.default_rng(2)
    kp = rng.uniform(-0.1, 0.1, size=(9, 3)) + [0, 0, 0.8]
    pts = rng.uniform(-0.1, 0.1, size=(800, 3)) + [0, 0, 0.8]
    off = kp[None] - pts[:, None] + rng.normal(0, 0.003, size=(800, 9, 3))
    bad = rng.random(800) < 0.3                       # 30 % of vertices vote garbage
    off[bad] = rng.uniform(-0.3, 0.3, size=(bad.sum(), 9, 3))
    got = vote_keypoints(torch.tensor(pts), torch.tensor(off), cfg)
    err = np.linalg.norm(got - kp, axis=1)
    assert err.max() < cfg.vote_bandwidth_m / 3, err
    again = vote_keypoints(pts, off, cfg)
    np.testing.assert_array_equal(got, again)                       # seeded by cfg.eval_seed


def test_voters_mask_excludes_vertices():
    cfg = GraphConfig.for_profile("mini", vote_bandwidth_m=0.02)
    kp_a = np.full((9, 3), 0.5)
    pts = np.zeros((100, 3))
    off = np.broadcast_to(kp_a, (100, 9, 3)).copy()
    off[:70] = 1.0                                    # majority voting elsewhere ...
    voters = np.zeros(100, bool)
    voters[70:] = True                                # ... but only the minority may vote
    np.testing.assert_allclose(vote_keypoints(pts, off, cfg, voters=voters), kp_a, atol=1e-12)
    np.testing.assert_allclose(vote_keypoints(pts, off, cfg), np.ones((9, 3)), atol=1e-12)
