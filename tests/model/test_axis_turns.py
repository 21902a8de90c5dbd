"""Turns about a near-symmetry axis (``model/axis_turns.py``, ``model.hypothesis_axis_turns``)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from sphpose_cli.config import load_config
from sphpose_cli.geometry.rotations import angle_between
from sphpose_cli.model.axis_turns import axis_rotation, axis_turn_candidates, near_symmetry_axis
from sphpose_cli.model.hypotheses import verified_pose

#: the cup's axis: parallel to z through (x, y) = (-0.017, 0), as the mini mug's after bounding-box centring
AXIS_XY = np.array([-0.017, 0.0])


def _cup_with_handle(rng, n=2000) -> np.ndarray:
    """A closed cylinder (radius 4 cm, height 9 cm, axis z through ``AXIS_XY``) and a handle block on
    its +x side (about 8 % of the points): (n, 3) metres, model frame."""
    n_handle = n // 12
    n_side, n_cap = (n - n_handle) * 2 // 3, (n - n_handle) - (n - n_handle) * 2 // 3
    a = rng.uniform(0, 2 * np.pi, n_side)
    side = np.stack([0.04 * np.cos(a), 0.04 * np.sin(a), rng.uniform(-0.045, 0.045, n_side)], 1)
    r, b = 0.04 * np.sqrt(rng.uniform(0, 1, n_cap)), rng.uniform(0, 2 * np.pi, n_cap)
    caps = np.stack([r * np.cos(b), r * np.sin(b), rng.choice([-0.045, 0.045], n_cap)], 1)
    handle = rng.uniform((0.04, -0.006, -0.03), (0.07, 0.006, 0.03), (n_handle, 3))
    pts = np.concatenate([side, caps, handle])
    pts[:, :2] += AXIS_XY
    return pts


def test_axis_rotation_turns_about_the_named_axis():
    for k in range(3):
        R = axis_rotation(k, 0.7)
        e = np.eye(3)[k]
        assert np.allclose(R @ e, e) and np.isclose(np.linalg.det(R), 1.0)
        assert math.isclose(angle_between(R, np.eye(3)), 0.7, abs_tol=1e-12)
        assert np.allclose(R, Rotation.from_rotvec(0.7 * e).as_matrix())


def test_a_cup_with_a_handle_has_its_body_axis_and_a_box_none(tiny):
    rng = np.random.default_rng(0)
    cup = _cup_with_handle(rng)
    found = near_symmetry_axis(cup, 0.12)
    assert found is not None
    axis, point = found
    assert axis == 2
    assert np.linalg.norm(point[:2] - AXIS_XY) < 0.004          # the body's axis, not the box centre (0, 0)
    assert near_symmetry_axis(tiny.box_points((0.04, 0.03, 0.02), 2000, rng)[0], 0.1) is None
    # the same cup tipped over: its axis is the model's x now
    tipped = cup @ axis_rotation(1, np.pi / 2).T
    assert near_symmetry_axis(tipped, 0.12)[0] == 0


def test_axis_turns_keep_the_axis_in_place_and_reach_every_step():
    R = Rotation.from_euler("xyz", (0.3, -0.5, 1.1)).as_matrix()
    t = np.array([0.02, -0.03, 0.6])
    c = np.array([-0.017, 0.0, 0.0])
    out = axis_turn_candidates((R, t), (2, c), 4, np.zeros((0, 3)), np.zeros((0, 3)), lambda o, p, R0, t0: (R0, t0))
    assert len(out) == 3
    for step, (R1, t1) in enumerate(out, start=1):
        for h in (0.0, 0.04):                                   # every point of the axis stays where it was
            q = c + (0, 0, h)
            assert np.allclose(R1 @ q + t1, R @ q + t)
        assert math.isclose(angle_between(R1, R), min(step, 4 - step) * np.pi / 2, abs_tol=1e-6)
    assert axis_turn_candidates((R, t), (2, c), 1, None, None, None) == []


def test_verification_turns_the_handle_back_where_the_depth_sees_it():
    """The pipeline's pose has the cup's axis right and its handle a quarter turn off; the flips cannot
    reach the truth, the axis turns can (the depth shows the handle), and they win."""
    rng = np.random.default_rng(1)
    model = _cup_with_handle(rng)
    R_true = Rotation.from_euler("xyz", (1.2, 0.2, -0.4)).as_matrix()
    t_true = np.array([0.01, 0.02, 0.55])
    obs = _cup_with_handle(np.random.default_rng(2)) @ R_true.T + t_true
    c = near_symmetry_axis(model, 0.12)[1]
    A = axis_rotation(2, np.pi / 2)
    wrong = (R_true @ A, t_true + R_true @ (c - A @ c))        # the true pose turned by 90° about the body axis
    cfg = load_config("mini", overrides=["model.hypothesis_flips=0", "model.hypothesis_free_space=0"])
    no_fit = lambda o, p, R0, t0: (R0, t0)                     # noqa: E731
    R, t, j = verified_pose(wrong, np.zeros((0, 3, 3)), obs, model, np.zeros(3), cfg, no_fit, axis=(2, c))
    assert j == 0 and np.array_equal(R, wrong[0])               # the key off: the pipeline's pose
    cfg.model.hypothesis_axis_turns = 4
    R, t, j = verified_pose(wrong, np.zeros((0, 3, 3)), obs, model, np.zeros(3), cfg, no_fit, axis=(2, c))
    assert j == 3                                               # the third turn: 270° more, 360° in all
    assert angle_between(R, R_true) < 1e-9 and np.linalg.norm(t - t_true) < 0.005
    R, t, j = verified_pose(wrong, np.zeros((0, 3, 3)), obs, model, np.zeros(3), cfg, no_fit, axis=None)
    assert j == 0                                               # no axis (a box, a symmetric object): none


def test_posenet_hands_the_verification_the_axis_of_an_asymmetric_cup_only(tiny, monkeypatch):
    """Through ``PoseNet.predict`` with ``model.twin_check``: with ``model.hypothesis_axis_turns`` the
    asymmetric object, a cup, comes with its body axis, the symmetric one with none; without the key
    neither does, and the meta works the axis out once."""
    import torch

    import sphpose_cli.model.poses as poses
    from sphpose_cli.config import with_inference_overrides
    from sphpose_cli.model.network import build_model

    meta = tiny.meta()
    meta.model_points[1] = _cup_with_handle(np.random.default_rng(3), 300).astype(np.float32)
    meta.model_normals = None
    torch.manual_seed(0)
    net = build_model(tiny.config(), meta)
    batch = tiny.batch()
    seen = []
    real = poses.verified_pose

    def spy(*args, **kw):
        seen.append(kw.get("axis"))
        return real(*args, **kw)

    monkeypatch.setattr(poses, "verified_pose", spy)
    for sets, want in ((["model.twin_check=true"], {None}), (["model.twin_check=true", "model.hypothesis_axis_turns=8"],
                                                              {"cup", None})):
        seen.clear()
        net.cfg = with_inference_overrides(tiny.config(), sets)
        net.cfg.model.oracle_masks = True
        dets = net.predict(batch["rgb"], batch["depth"], batch["K"], batch["instances"])
        assert len(seen) == sum(len(d) for d in dets) == 4
        assert {("cup" if a is not None else None) for a in seen} == want
    assert meta.near_axis(1)[0] == 2 and meta.near_axis(5) is None          # 5 is scored as symmetric
    assert meta.verification_geometry(1, net.cfg.model)["axis"] is meta.near_axis(1)
