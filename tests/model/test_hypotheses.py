"""Rotation hypotheses verified by depth (model/hypotheses.py): NMS on the SO(3) grid, the
depth picks the pose that explains it, K = 1 is the pipeline bit for bit, K > 1 in PoseNet."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import sphpose_cli.model.hypotheses as hypotheses
import sphpose_cli.model.network as network
from sphpose_cli.config import load_config, with_inference_overrides
from sphpose_cli.geometry.rotations import angle_between, is_rotation
from sphpose_cli.model.hypotheses import (HALF_TURNS, depth_fitness, fit_points, flipped_candidates,
                                          free_space_violation, nms_cells, nms_radius, verification_rotations,
                                          verified_pose)
from sphpose_cli.model.network import build_model
from sphpose_cli.model.poses import icp_to_depth, pipeline_pose
from sphpose_cli.geometry.torch_rotations import geodesic_angle
from sphpose_cli.model.sphere.so3grid import grid_rotations


def _mug(rng, n=1500):
    """A box (8 × 6 × 4 cm) with a handle block on its +x side: no rotation but the identity
    maps it onto itself. (n, 3) metres, model frame."""
    axis = rng.integers(0, 3, n)
    p = rng.uniform(-1, 1, (n, 3))
    p[np.arange(n), axis] = rng.choice([-1.0, 1.0], n)
    body = p * (0.04, 0.03, 0.02)
    handle = rng.uniform((0.04, -0.005, -0.01), (0.07, 0.005, 0.01), (n // 3, 3))
    return np.concatenate([body, handle])


def _scene(seed=0):
    rng = np.random.default_rng(seed)
    model = _mug(rng)
    R_true = Rotation.from_euler("xyz", (0.4, -0.3, 0.9)).as_matrix()
    t_true = np.array([0.02, -0.01, 0.5])
    obs = _mug(np.random.default_rng(seed + 1)) @ R_true.T + t_true      # other samples of the surface
    flip = R_true @ Rotation.from_euler("z", math.pi).as_matrix()          # handle on the other side
    return model, R_true, t_true, obs, flip


#: the verification's candidates as given: no half-turned extras, no free-space term
PLAIN = ["model.hypothesis_flips=0", "model.hypothesis_free_space=0"]


def test_depth_picks_the_hypothesis_that_explains_it_over_a_flipped_pipeline_pose():
    model, R_true, t_true, obs, flip = _scene()
    cfg = load_config("mini", overrides=PLAIN)
    centre = np.zeros(3)
    base = (flip, t_true - flip @ centre)                                   # pipeline: the 180° twin
    R_hyp = np.stack([flip, R_true])

    def no_fit(o, p, R, t):
        return R, t

    R, t, j = verified_pose(base, R_hyp, obs, model, centre, cfg, no_fit)
    assert j == 2 and np.array_equal(R, R_true) and np.array_equal(t, t_true)
    tree = cKDTree(model)
    f_true = depth_fitness(tree, obs, R_true, t_true, cfg.model.hypothesis_inlier_m)[0]
    f_flip = depth_fitness(tree, obs, flip, t_true, cfg.model.hypothesis_inlier_m)[0]
    assert f_true > f_flip

    # a grid cell is never exact: the true mode 8° off, refined by ICP, still wins
    off = R_true @ Rotation.from_rotvec((0.1, 0.08, 0.0)).as_matrix()
    R, t, j = verified_pose(base, np.stack([flip, off]), obs, model, centre, cfg,
                            lambda o, p, R0, t0: icp_to_depth(o, p, R0, t0, cfg.graph))
    assert j == 2 and angle_between(R, R_true) < angle_between(off, R_true) < angle_between(flip, R_true)


def test_candidates_fit_on_a_subsample_and_the_chosen_one_on_every_point():
    """``model.hypothesis_fit_points=n``: every candidate's fit sees n evenly spaced points, the
    chosen candidate (not the base) is refitted once on all of them; the base is never refitted."""
    model, R_true, t_true, obs, flip = _scene()
    assert fit_points(obs, 0) is obs and fit_points(obs, len(obs)) is obs
    sub = fit_points(obs, 100)
    assert len(sub) == 100 and np.array_equal(sub[0], obs[0]) and np.array_equal(sub[-1], obs[-1])
    seen = []

    def record(o, p, R, t):
        seen.append(len(o))
        return R, t

    cfg = load_config("mini", overrides=[*PLAIN, "model.hypothesis_fit_points=100", "model.hypothesis_twins=false"])
    R, t, j = verified_pose((flip, t_true), np.stack([flip, R_true]), obs, model, np.zeros(3), cfg, record)
    assert j == 2 and np.array_equal(R, R_true) and seen == [100, 100, len(obs)]
    seen.clear()
    R, t, j = verified_pose((R_true, t_true), np.stack([flip]), obs, model, np.zeros(3), cfg, record)
    assert j == 0 and seen == [100]                                      # the base wins: no refit


def test_free_space_violation_counts_points_hiding_seen_depth():
    """A wall at 1 m fills the view (fx = fy = 100, 80 × 60): a 10 cm plate posed 0.5 m in front
    of it would hide the wall at every one of its points (1.0); on the wall, or behind it
    (occluded), nothing (0.0); points on invalid depth do not count, points behind an occluder
    do not violate; out of the image entirely, 0."""
    K = np.array([[100.0, 0, 40], [0, 100.0, 30], [0, 0, 1]])
    depth = np.full((60, 80), 1.0)
    g = np.linspace(-0.05, 0.05, 11)
    plate = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    plate = np.concatenate([plate, np.zeros((len(plate), 1))], 1)
    I = np.eye(3)
    assert free_space_violation(plate, I, np.array([0, 0, 0.5]), depth, K, 0.01) == 1.0
    assert free_space_violation(plate, I, np.array([0, 0, 1.0]), depth, K, 0.01) == 0.0
    assert free_space_violation(plate, I, np.array([0, 0, 1.5]), depth, K, 0.01) == 0.0
    # left half invalid; right half an occluder at 0.3 m above row 30, the wall at 0.8 m below:
    # the plate at 0.5 m lands on valid depth where x >= 0 (u = 40 + 200 x), 6 of its 11 columns,
    # and violates it where also y >= 0 (v = 30 + 200 y), 6 of its 11 rows: 36 / 66
    part = np.zeros((60, 80))
    part[:30, 40:], part[30:, 40:] = 0.3, 0.8
    assert free_space_violation(plate, I, np.array([0, 0, 0.5]), part, K, 0.01) == pytest.approx(6 / 11)
    assert free_space_violation(plate, I, np.array([5.0, 0, 0.5]), depth, K, 0.01) == 0.0


def test_free_space_breaks_a_tie_that_fitness_alone_leaves():
    """Two poses explain the visible points equally (the same visible face), but one (the box
    turned 180° about its face's x axis) puts the box's body in front of that face, where the
    camera would have seen it: with ``model.hypothesis_free_space`` the other wins; without it
    the tie goes to the earlier candidate."""
    K = np.array([[100.0, 0, 40], [0, 100.0, 30], [0, 0, 1]])
    rng = np.random.default_rng(0)
    # a box 4 × 4 × 20 cm seen end-on: its near face (z = 0.5 m) is what the depth shows
    g = np.arange(-4, 5) * 0.005                                     # a grid the turn maps onto itself
    face = np.concatenate([np.stack(np.meshgrid(g, g), -1).reshape(-1, 2), np.zeros((81, 1))], 1)
    body = rng.uniform((-0.02, -0.02, 0.0), (0.02, 0.02, 0.2), (600, 3))
    model = np.concatenate([face, body])
    depth = np.full((60, 80), 0.9)                                   # a wall at 0.9 m
    R_good, t = np.eye(3), np.array([0.0, 0.0, 0.5])                 # the body goes away from the camera
    R_bad = np.diag([1.0, -1.0, -1.0])                               # turned about x: the body comes forward
    u = np.rint(face[:, 0] / 0.5 * 100 + 40).astype(int)
    v = np.rint(face[:, 1] / 0.5 * 100 + 30).astype(int)
    depth[v, u] = 0.5
    obs = face + t
    fit = lambda o, p, R0, t0: (R0, t0)  # noqa: E731
    cfg = load_config("mini", overrides=["model.hypothesis_free_space=0"])
    _, _, j = verified_pose((R_bad, t), np.stack([R_good]), obs, model, np.zeros(3), cfg, fit, (depth, K))
    assert j == 0
    cfg = load_config("mini", overrides=["model.hypothesis_free_space=1"])
    _, _, j = verified_pose((R_bad, t), np.stack([R_good]), obs, model, np.zeros(3), cfg, fit, (depth, K))
    assert j == 1


def test_visible_fitness_rejects_a_pose_that_explains_the_seen_face_with_its_far_side():
    # a 10 × 6 × 3 cm box whose near face is seen; the pipeline's pose is 3 cm too near the
    # camera, which lays the model's far face on the seen one: counted with all its points it
    # explains the depth as well as the true pose does; counted with the faces that face the
    # camera (``model.hypothesis_visible``) it explains none of it
    rng = np.random.default_rng(0)
    half = np.array([0.05, 0.03, 0.015])
    pts, nrm = [], []
    for ax in range(3):
        for sgn in (-1.0, 1.0):
            p = rng.uniform(-half, half, size=(400, 3))
            p[:, ax] = sgn * half[ax]
            pts.append(p)
            nrm.append(np.tile(np.eye(3)[ax] * sgn, (400, 1)))
    model, normals = np.concatenate(pts), np.concatenate(nrm)
    t_true = np.array([0.0, 0.0, 0.8])
    seen = rng.uniform(-half, half, size=(300, 3))
    seen[:, 2] = -half[2]
    obs = seen + t_true                                                     # the near face, camera frame
    near = (np.eye(3), t_true - [0.0, 0.0, 0.03])
    cfg = with_inference_overrides(load_config("mini", overrides=PLAIN), ["model.hypothesis_visible=true"])
    args = (np.eye(3)[None], obs, model, np.zeros(3), cfg, lambda o, p, R0, t0: (R0, t_true))
    tree = cKDTree(model)
    f_near = depth_fitness(tree, obs, *near, cfg.model.hypothesis_inlier_m)[0]
    f_true = depth_fitness(tree, obs, np.eye(3), t_true, cfg.model.hypothesis_inlier_m)[0]
    assert f_near > 0.9 and f_true > 0.9                                   # all points: the trap
    _, t, j = verified_pose(near, *args, normals=normals)
    assert j == 1 and np.array_equal(t, t_true)
    facing = cKDTree(model[normals[:, 2] < -0.5])
    assert depth_fitness(facing, obs, *near, cfg.model.hypothesis_inlier_m)[0] == 0.0


def test_the_pipeline_pose_wins_ties_and_is_kept_unchanged():
    model, R_true, t_true, obs, flip = _scene()
    cfg = load_config("mini", overrides=PLAIN)
    R, t, j = verified_pose((R_true, t_true), np.stack([R_true, flip]), obs, model, np.zeros(3), cfg,
                            lambda o, p, R0, t0: (R0, t0))
    assert j == 0 and np.array_equal(R, R_true) and np.array_equal(t, t_true)


def test_a_half_turned_mode_is_recovered_by_its_flip():
    """``model.hypothesis_flips``: every candidate is the true pose turned half about the model's
    y axis (the handle's side swapped and the block upside down); only the flips of a candidate
    reach the true pose (or its turn about x, which maps this handle onto itself), and they win."""
    model, R_true, t_true, obs, _ = _scene()
    cfg = load_config("mini", overrides=PLAIN)
    wrong = R_true @ HALF_TURNS[1]
    no_fit = lambda o, p, R0, t0: (R0, t0)                                   # noqa: E731
    R, t, j = verified_pose((wrong, t_true), wrong[None], obs, model, np.zeros(3), cfg, no_fit)
    assert angle_between(R, R_true) > math.radians(170)
    cfg.model.hypothesis_flips = 1
    R, t, j = verified_pose((wrong, t_true), wrong[None], obs, model, np.zeros(3), cfg, no_fit)
    assert j in (3, 4) and np.allclose(t, t_true, atol=1e-12)            # the y flip, or the z flip = R_true · F_x
    assert any(np.allclose(R, R_true @ S, atol=1e-12) for S in (np.eye(3), HALF_TURNS[0]))


def test_flips_skip_geometric_twins_and_follow_the_score():
    R0, R1 = np.eye(3), Rotation.from_rotvec((0.0, 0.3, 0.0)).as_matrix()
    cands = [(R0, np.zeros(3)), (R1, np.array([0.0, 0.0, 0.5]))]
    centre = np.array([0.01, 0.0, 0.0])
    scores = [0.2, 0.9]                                                       # the second is better explained
    out = flipped_candidates(cands, scores, np.zeros((0, 3)), np.zeros((0, 3)), centre, lambda o, p, R, t: (R, t), 1,
                             twins=HALF_TURNS[:1])
    assert len(out) == 2                                  # y and z turns of the second candidate only
    for (R, t), F in zip(out, HALF_TURNS[1:]):
        assert np.allclose(R, R1 @ F)
        assert np.allclose(R @ centre + t, R1 @ centre + cands[1][1])      # the same object centre


def test_depth_fitness_counts_points_within_the_threshold():
    tree = cKDTree(np.array([[0.0, 0, 0], [1.0, 0, 0]]))
    obs = np.array([[0.0, 0, 0.003], [1.0, 0, 0.004], [0.5, 0, 0]]) + (0, 0, 1.0)
    f, rmse = depth_fitness(tree, obs, np.eye(3), np.array([0.0, 0, 1.0]), 0.01)
    assert f == pytest.approx(2 / 3) and rmse == pytest.approx(math.sqrt((0.003 ** 2 + 0.004 ** 2) / 2))
    assert depth_fitness(tree, obs, np.eye(3), np.array([0.0, 5, 1.0]), 0.01) == (0.0, math.inf)


@pytest.mark.parametrize("k", [1, 4, 7])
def test_nms_returns_distinct_cells_geodesic_gap_apart_in_score_order(k):
    G = 10
    cells = grid_rotations(G)
    logits = torch.randn(3, G ** 3, generator=torch.Generator().manual_seed(k))
    radius = 2 * 2 * math.pi / G
    picks = nms_cells(logits, G, k, radius)
    for b, p in enumerate(picks):
        assert len(p) == k and p[0] == logits[b].argmax()
        for n in range(1, k):
            gaps = geodesic_angle(cells[p[n]], cells[p[:n]])
            assert (gaps > radius).all()
            # the best cell outside every earlier pick's radius
            free = torch.stack([geodesic_angle(cells[q], cells) > radius for q in p[:n]]).all(0)
            assert logits[b, p[n]] == logits[b][free].max()
        assert (logits[b, p[:-1]] >= logits[b, p[1:]]).all()


def test_nms_skips_a_neighbour_of_the_peak_and_honours_first():
    G = 10
    cells = grid_rotations(G)
    ang = geodesic_angle(cells[0], cells)
    near = int(torch.nonzero((ang > 0) & (ang < 0.3))[0])
    far = int(ang.argmax())
    logits = torch.zeros(1, G ** 3)
    logits[0, 0], logits[0, near], logits[0, far] = 3.0, 2.0, 1.0
    assert nms_cells(logits, G, 2, 0.5)[0].tolist() == [0, far]
    small = float(ang[near]) / 2
    assert nms_cells(logits, G, 2, small)[0].tolist() == [0, near]     # outside a smaller radius
    assert nms_cells(logits, G, 1, 0.5, first=torch.tensor([far]))[0].tolist() == [far]
    assert len(nms_cells(logits, G, 3, 4.0)[0]) == 1                    # π < 4: one cell covers all


def test_nms_radius_is_cells_times_the_alpha_step():
    cfg = load_config("mini", overrides=["sphere.grid=10", "model.hypothesis_nms_cells=1.5"])
    assert nms_radius(cfg) == pytest.approx(1.5 * 2 * math.pi / 10)


def test_head_top_cells_dense_and_streamed_agree(tiny):
    torch.manual_seed(0)
    net = build_model(tiny.config(), tiny.meta())
    head = net.rot_head.eval()
    with torch.no_grad():
        out = head(torch.randn(2, tiny.config().seg.feat_channels + 1, 8, 8))
        streamed = {k: v for k, v in out.items() if k != "logits"}
        torch.testing.assert_close(head.grid_logits(streamed), out["logits"], rtol=0, atol=1e-5)
        top = head.top_cells(out, 4, 0.6)
    assert [int(c[0]) for c in top] == out["index"].tolist()


def _predict(net, batch, depth="given"):
    net.cfg.model.oracle_masks = True
    d = batch["depth"] if depth == "given" else None
    return net.predict(batch["rgb"], d, batch["K"], batch["instances"])


@pytest.mark.parametrize("extra", [[], ["model.icp=true"], ["model.refine=false"]])
def test_one_hypothesis_is_the_pipeline_bit_for_bit(tiny, monkeypatch, extra):
    torch.manual_seed(0)
    net = build_model(tiny.config(*extra), tiny.meta())
    batch = tiny.batch()
    assert net.cfg.model.hypotheses == 1
    got = _predict(net, batch)
    monkeypatch.setattr(network, "final_pose", lambda *a, **kw: pipeline_pose(*a, model_nrm=kw.get("model_nrm")))  # without it
    monkeypatch.setattr(hypotheses, "hypothesis_rotations", None)    # never called with K = 1
    want = _predict(net, batch)
    for dg, dw in zip(got[0] + got[1], want[0] + want[1]):
        assert np.array_equal(dg.R_m2c, dw.R_m2c) and np.array_equal(dg.t_m2c, dw.t_m2c)
        assert np.array_equal(dg.R_coarse, dw.R_coarse)


def test_hypotheses_without_depth_fall_back_to_the_pipeline(tiny):
    """Without depth and without the silhouette fit nothing verifies: K = 4 gives K = 1's poses."""
    torch.manual_seed(0)
    net = build_model(tiny.config("model.use_depth=false", "model.rgb_translation=none"), tiny.meta())
    batch = tiny.batch()
    one = _predict(net, batch, depth=None)
    net.cfg = with_inference_overrides(net.cfg, ["model.hypotheses=4"])
    four = _predict(net, batch, depth=None)
    for a, b in zip(one[0] + one[1], four[0] + four[1]):
        assert np.array_equal(a.R_m2c, b.R_m2c) and np.array_equal(a.t_m2c, b.t_m2c)


def test_without_depth_the_mask_verifies_every_detection(tiny, monkeypatch):
    """``rgb_translation=silhouette`` without depth, K = 3: every detection goes through
    ``silhouette_verified_pose`` with its 3 top cells (row 0: the coarse rotation) and is what it chose."""
    import sphpose_cli.model.poses as poses

    torch.manual_seed(0)
    net = build_model(tiny.config("model.use_depth=false", "model.rgb_translation=silhouette"), tiny.meta())
    batch = tiny.batch()
    base = _predict(net, batch, depth=None)
    seen = []
    real = poses.silhouette_verified_pose

    def spy(R, t, score, R_hyp, mask, K, model_pts, fg, faces=None):
        assert faces is None                      # the profile's silhouette: the surface points
        res = real(R, t, score, R_hyp, mask, K, model_pts, fg, faces=faces)
        seen.append((R_hyp, res))
        return res

    monkeypatch.setattr(poses, "silhouette_verified_pose", spy)
    net.cfg = with_inference_overrides(net.cfg, ["model.hypotheses=3"])
    dets = _predict(net, batch, depth=None)
    flat, flat_base = dets[0] + dets[1], base[0] + base[1]
    assert len(seen) == len(flat) == 4
    for (R_hyp, (R, t, _)), d, d0 in zip(seen, flat, flat_base):
        assert R_hyp.shape == (3, 3, 3) and np.allclose(R_hyp[0], d0.R_coarse, atol=1e-6)
        assert np.array_equal(d.R_m2c, R) and np.array_equal(d.t_m2c, t)


def _verified_through_posenet(tiny, monkeypatch, sets):
    """A tiny PoseNet's detections before and after the inference overrides ``sets``, with every call of
    the verification recorded: (calls [(base pose, R_hyp, its result)], detections, detections before)."""
    import sphpose_cli.model.poses as poses

    torch.manual_seed(0)
    net = build_model(tiny.config(), tiny.meta())
    batch = tiny.batch()
    base = _predict(net, batch)
    seen = []
    real = poses.verified_pose

    def spy(base_pose, R_hyp, obs, model_pts, centre, cfg, fit, view, **kw):
        res = real(base_pose, R_hyp, obs, model_pts, centre, cfg, fit, view, **kw)
        assert view[0].shape == batch["depth"].shape[-2:] and view[1].shape == (3, 3)
        seen.append((base_pose, R_hyp, res))
        return res

    monkeypatch.setattr(poses, "verified_pose", spy)
    net.cfg = with_inference_overrides(net.cfg, sets)
    dets = _predict(net, batch)
    return seen, dets[0] + dets[1], base[0] + base[1]


def test_posenet_verifies_every_detection(tiny, monkeypatch):
    """K = 3 in PoseNet: every detection is verified, from the pipeline's own pose (today's
    output) and 3 top cells (row 0: the coarse rotation), and is what the verification chose."""
    seen, flat, flat_base = _verified_through_posenet(tiny, monkeypatch, ["model.hypotheses=3"])
    assert len(seen) == len(flat) == 4
    for (bp, R_hyp, (R, t, j)), d, d0 in zip(seen, flat, flat_base):
        assert R_hyp.shape == (3, 3, 3) and np.allclose(R_hyp[0], d0.R_coarse, atol=1e-6)
        assert np.array_equal(bp[0], d0.R_m2c) and np.array_equal(bp[1], d0.t_m2c)
        assert np.array_equal(d.R_m2c, R) and np.array_equal(d.t_m2c, t) and is_rotation(R, 1e-6)
        if j == 0:
            assert np.array_equal(R, d0.R_m2c)


def test_verification_rotations_by_hypotheses_and_twin_check():
    """K > 1: the head's cells; K = 1 with ``model.twin_check`` and depth: no hypothesis, an empty
    (0, 3, 3) per object (the pipeline's pose against its twins and flips); else no verification."""
    class Head:
        def top_cells(self, *a):
            raise AssertionError("not asked for cells at K = 1")

    for sets, use_depth, want in ((["model.twin_check=false"], True, None), (["model.twin_check=true"], False, None),
                                  (["model.twin_check=true"], True, (0, 3, 3))):
        got = verification_rotations(Head(), {}, load_config("mini", overrides=sets), 3, use_depth)
        if want is None:
            assert got is None
        else:
            assert len(got) == 3 and all(r.shape == want for r in got)


def test_twin_check_verifies_the_pipeline_pose_alone(tiny, monkeypatch):
    """K = 1 with ``model.twin_check``: every detection goes through the verification from the
    pipeline's own pose with no hypothesis, and is what the verification chose (the base when it
    kept candidate 0)."""
    monkeypatch.setattr(hypotheses, "hypothesis_rotations", None)    # no head cells at K = 1
    seen, flat, flat_base = _verified_through_posenet(tiny, monkeypatch, ["model.twin_check=true"])
    assert len(seen) == len(flat) == 4
    for (bp, R_hyp, (R, t, j)), d, d0 in zip(seen, flat, flat_base):
        assert R_hyp.shape == (0, 3, 3)
        assert np.array_equal(bp[0], d0.R_m2c) and np.array_equal(bp[1], d0.t_m2c)
        assert np.array_equal(d.R_m2c, R) and np.array_equal(d.t_m2c, t)
        if j == 0:
            assert np.array_equal(R, d0.R_m2c) and np.array_equal(t, d0.t_m2c)
