"""The rotation head's validation metric: symmetry-aware geodesic error of R_coarse (median,
degrees) in validate(), metrics.jsonl and the epoch line."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from sphpose_cli.config import load_config
from sphpose_cli.data.bop import BopDataset, GtInstance
from sphpose_cli.engine.infer import FramePrediction
from sphpose_cli.engine.validate import coarse_rotation_errors, train_val_frames, validate
from sphpose_cli.geometry.rotations import angle_between, random_rotations
from sphpose_cli.model.network import Detection

from sphpose_cli.model import symmetry

from .conftest import ToyMeta, ToyPoseNet


def symmetric_angle(R, R_gt, discrete, continuous) -> float:
    """The one symmetry-aware angle (model/symmetry.py) for one numpy pair and BOP-style lists."""
    g = symmetry.SymmetryGroup.from_bop(discrete, continuous)
    R, R_gt = (torch.as_tensor(np.asarray(x, np.float64))[None] for x in (R, R_gt))
    return float(symmetry.symmetric_angle(R, R_gt, g)[0])


def _R(seq, *angles):
    return Rotation.from_euler(seq, angles).as_matrix()


FLIP_X = np.diag([1.0, -1.0, -1.0, 1.0])          # 180° about the model's x axis
Z_AXIS = [{"axis": np.array([0.0, 0.0, 2.0]), "offset": np.zeros(3)}]


def test_plain_angle_without_symmetries():
    R_gt, R = random_rotations(2, np.random.default_rng(0))
    assert symmetric_angle(R, R_gt, [], []) == pytest.approx(float(angle_between(R, R_gt)), abs=1e-12)


def test_discrete_symmetry_takes_the_nearest_member():
    R_gt = random_rotations(1, np.random.default_rng(1))[0]
    twin = R_gt @ FLIP_X[:3, :3]
    assert symmetric_angle(twin, R_gt, [FLIP_X], []) == pytest.approx(0.0, abs=1e-6)
    assert symmetric_angle(twin @ _R("z", 0.3), R_gt, [FLIP_X], []) == pytest.approx(0.3, abs=1e-9)
    assert symmetric_angle(twin, R_gt, [], []) == pytest.approx(math.pi, abs=1e-6)


def test_continuous_axis_closed_form_is_the_minimum_over_the_axis():
    rng = np.random.default_rng(2)
    R_gt = random_rotations(1, rng)[0]
    # off the axis by 0.2 rad about x, after any spin about the axis
    assert symmetric_angle(R_gt @ _R("z", 1.234) @ _R("x", 0.2), R_gt, [], Z_AXIS) == pytest.approx(0.2, abs=1e-9)
    theta = np.linspace(0, 2 * math.pi, 20001)
    spins = Rotation.from_euler("z", theta[:, None]).as_matrix()
    for R in random_rotations(5, rng):
        for disc in ([], [FLIP_X]):
            members = [R_gt @ S[:3, :3] @ spins for S in [np.eye(4)] + disc]
            brute = min(float(angle_between(R[None], m).min()) for m in members)
            assert symmetric_angle(R, R_gt, disc, Z_AXIS) == pytest.approx(brute, abs=1e-6)


def test_two_axes_mean_any_rotation_is_right():
    R_gt, R = random_rotations(2, np.random.default_rng(3))
    axes = Z_AXIS + [{"axis": np.array([1.0, 0, 0]), "offset": np.zeros(3)}]
    assert symmetric_angle(R, R_gt, [], axes) == 0.0


def _info(symmetric, disc=(), cont=()):
    return SimpleNamespace(symmetric=symmetric, symmetries_discrete=list(disc), symmetries_continuous=list(cont))


def test_errors_match_by_object_and_nearest_translation_and_use_flagged_symmetries():
    R1, R2 = random_rotations(2, np.random.default_rng(4))
    gt = {0: [GtInstance(1, R1, np.array([0.0, 0, 0.5])), GtInstance(1, R2, np.array([0.2, 0, 0.5])),
              GtInstance(2, R1, np.array([0.0, 0.1, 0.4]))]}
    ds = SimpleNamespace(scene_gt=lambda split, scene: gt,
                         objects={1: _info(False, [FLIP_X]), 2: _info(True, [FLIP_X])})
    det = lambda o, R, t: Detection(o, 1.0, np.eye(3), np.asarray(t), R, np.zeros((2, 2), bool))  # noqa: E731
    twin = R1 @ FLIP_X[:3, :3]
    preds = [FramePrediction(("val", 3, 0), [det(1, R2, [0.19, 0, 0.5]),      # nearest: the second
                                             det(1, twin, [0.01, 0, 0.5]),   # not flagged: plain
                                             det(2, twin, [0.0, 0.1, 0.4]),  # flagged: the flip is free
                                             det(7, R1, [0, 0, 0.5])], 0.1)]  # not in the GT: skipped
    err = coarse_rotation_errors(ds, preds)
    assert err.shape == (3,)
    np.testing.assert_allclose(err, [0.0, math.pi, 0.0], atol=1e-6)


def test_validate_logs_the_median_coarse_error(toy_data, tmp_path):
    ds = BopDataset(toy_data)
    cfg = load_config("mini", overrides=["model.oracle_masks=true"])
    meta = ToyMeta.from_dataset(ds)
    torch.manual_seed(0)
    net = ToyPoseNet(cfg, meta)                              # R_coarse = I for every detection
    _, frames = train_val_frames(ds, cfg)
    res = validate(net, ds, frames, meta, cfg, torch.device("cpu"), tmp_path / "val")
    assert {"val_adds_auc", "val_add_s_auc", "val_frames"} <= set(res)
    want = []
    for split, scene, im in frames:
        for g in ds.scene_gt(split, scene)[im]:
            o = ds.objects[g.obj_id]
            want.append(symmetric_angle(np.eye(3), g.R_m2c, o.symmetries_discrete if o.symmetric else [],
                                        o.symmetries_continuous if o.symmetric else []))
    assert res["rot_coarse_med_deg"] == pytest.approx(math.degrees(float(np.median(want))), abs=1e-9)
    # the frames in two forked processes (the trainer's default on a Linux CPU run): the same scores
    res2 = validate(net, ds, frames, meta, cfg, torch.device("cpu"), tmp_path / "val2", jobs=2)
    assert res2 == pytest.approx(res, abs=1e-9)
