"""compute_errors on the toy dataset: matching, missing instances, duplicates, targets, errors.csv."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sphpose_cli.errors import InputError
from sphpose_cli.eval.predictions import PosePrediction
from sphpose_cli.eval.scoring import ERROR_COLUMNS, compute_errors, read_errors_csv, write_errors_csv
from sphpose_cli.eval.targets import load_targets


def _gt_preds(ds, dz=0.0, skip=()):
    out = []
    for s, i in ds.frames("test"):
        for g in ds.scene_gt("test", s)[i]:
            if (s, i, g.obj_id) not in skip:
                out.append(PosePrediction(s, i, g.obj_id, 1.0, g.R_m2c, g.t_m2c + [0.0, 0.0, dz]))
    return out


def test_every_gt_instance_one_row_missing_is_inf(toy):
    rows = compute_errors(toy, _gt_preds(toy, dz=0.01, skip={(48, 2, 3)}), "test")
    assert len(rows) == 18
    miss = [r for r in rows if not r.found]
    assert [(r.scene_id, r.im_id, r.obj_id) for r in miss] == [(48, 2, 3)]
    assert all(math.isinf(getattr(miss[0], c)) for c in ("add_m", "adds_m", "re_deg", "te_m"))
    for r in rows:
        if r.found:  # a pure 1 cm shift along z: ADD = te = 1 cm, ADD-S <= ADD, rotation error 0
            assert r.add_m == pytest.approx(0.01, abs=1e-12) and r.te_m == pytest.approx(0.01, abs=1e-12)
            assert r.adds_m <= r.add_m + 1e-15 and r.re_deg < 1e-5
    assert rows[0].object == "toy_box"


def test_highest_score_prediction_is_scored(toy):
    preds = _gt_preds(toy)
    s, i = toy.frames("test")[0]
    g = toy.scene_gt("test", s)[i][0]
    preds.append(PosePrediction(s, i, g.obj_id, 0.5, g.R_m2c, g.t_m2c + 0.05))   # lower score: ignored
    rows = compute_errors(toy, preds, "test")
    assert rows[0].add_m == pytest.approx(0.0, abs=1e-12)
    preds.append(PosePrediction(s, i, g.obj_id, 2.0, g.R_m2c, g.t_m2c + [0.03, 0.0, 0.0]))
    assert compute_errors(toy, preds, "test")[0].te_m == pytest.approx(0.03)


def test_symmetric_cylinder_rotated_about_axis(toy):
    # obj 2 is a cylinder about z: turning it about its axis by a multiple of 360/24 keeps ADD-S ~ 0
    from scipy.spatial.transform import Rotation

    Rz = Rotation.from_euler("z", 15, degrees=True).as_matrix()
    preds = [PosePrediction(s, i, g.obj_id, 1.0, g.R_m2c @ Rz, g.t_m2c)
             for s, i in toy.frames("test") for g in toy.scene_gt("test", s)[i] if g.obj_id == 2]
    rows = [r for r in compute_errors(toy, preds, "test") if r.found]
    assert len(rows) == 6
    for r in rows:
        assert r.adds_m < 1e-9 and r.add_m > 0.005 and r.re_deg == pytest.approx(15.0)


def test_targets_restrict(toy, toy_root, tmp_path):
    kf = load_targets(toy_root / "keyframe.txt", set(toy.frames("test")))
    assert kf.kind == "keyframe" and kf.frames == [tuple(f) for f in toy.manifest.frame_lists["keyframe"]]
    p = tmp_path / "kf.txt"
    p.write_text("data/0049/000002\n0048/000001\n")
    sub = load_targets(p, set(toy.frames("test")))
    rows = compute_errors(toy, [], "test", sub)
    assert [(r.scene_id, r.im_id) for r in rows] == [(49, 2)] * 3 + [(48, 1)] * 3
    j = tmp_path / "test_targets_bop19.json"
    j.write_text(json.dumps([{"scene_id": 48, "im_id": 1, "obj_id": 2, "inst_count": 1},
                             {"scene_id": 49, "im_id": 3, "obj_id": 3, "inst_count": 1}]))
    bop = load_targets(j, set(toy.frames("test")), toy.obj_ids)
    rows = compute_errors(toy, _gt_preds(toy), "test", bop)
    assert [(r.scene_id, r.im_id, r.obj_id, r.found) for r in rows] == [(48, 1, 2, True), (49, 3, 3, True)]
    p.write_text("0048/000001\n0048/000099\n")
    with pytest.raises(InputError, match=r"kf\.txt:2: scene 48 image 99 is not in the dataset split"):
        load_targets(p, set(toy.frames("test")))
    p.write_text("0048-000001\n")
    with pytest.raises(InputError, match=r"kf\.txt:1: expected 'SSSS/FFFFFF'"):
        load_targets(p)


def test_errors_csv_round_trip_exact(toy, tmp_path, rng):
    preds = _gt_preds(toy, skip={(49, 1, 1)})
    for p in preds:
        p.t_m2c = p.t_m2c + rng.normal(size=3) * 0.01
    rows = compute_errors(toy, preds, "test")
    path = tmp_path / "errors.csv"
    write_errors_csv(path, rows)
    assert path.read_text().splitlines()[0] == ",".join(ERROR_COLUMNS)
    back = read_errors_csv(path, toy.obj_ids)
    assert back == rows  # repr floats round-trip exactly; inf stays inf
    path.write_text(",".join(ERROR_COLUMNS) + "\n48,1,1,toy_box,1,0.1,0.1,x,0.1\n")
    with pytest.raises(InputError, match=r"errors\.csv:2: non-numeric"):
        read_errors_csv(path)


def test_duplicate_instances_get_one_prediction(tmp_path, rng):
    from sphpose_cli.data.bop import BopDataset, CameraInfo, GtInstance, write_scene
    from tests.toy_bop import make_solids_bop

    root = make_solids_bop(tmp_path / "d", n_scenes=1, n_images=1)
    I = np.eye(3)
    write_scene(root / "test" / "000048", {1: [GtInstance(1, I, np.array([0, 0, 1.0])),
                                               GtInstance(1, I, np.array([0.2, 0, 1.0]))]},
                {1: CameraInfo(np.eye(3))})
    ds = BopDataset(root)
    rows = compute_errors(ds, [PosePrediction(48, 1, 1, 1.0, I, np.array([0.2, 0, 1.0]))], "test")
    assert [r.found for r in rows] == [False, True] and rows[1].add_m == 0.0
