"""BOP results CSV: round trip, selection, and every bad-input case."""

from __future__ import annotations

import numpy as np
import pytest

from sphpose_cli.errors import InputError
from sphpose_cli.eval.predictions import PosePrediction, best_per_key, read_bop_csv, write_bop_csv
from sphpose_cli.geometry.rotations import random_rotations

FRAMES = [(48, 1), (48, 2), (49, 1)]
OBJS = [1, 2, 3]
GOOD_R = "1 0 0 0 1 0 0 0 1"


def test_round_trip_mm_to_metres(tmp_path, rng):
    Rs = random_rotations(3, rng)
    preds = [PosePrediction(48, 1, k + 1, 0.5 + k, Rs[k], rng.normal(size=3), 0.01 * k) for k in range(3)]
    path = tmp_path / "r.csv"
    write_bop_csv(path, preds)
    lines = path.read_text().splitlines()
    assert lines[0] == "scene_id,im_id,obj_id,score,R,t,time"
    t_mm = [float(x) for x in lines[1].split(",")[5].split()]
    np.testing.assert_allclose(t_mm, preds[0].t_m2c * 1000.0)  # mm in the file
    back = read_bop_csv(path, OBJS, FRAMES)
    for a, b in zip(preds, back):
        assert a.key == b.key and a.score == b.score and a.time_s == b.time_s
        np.testing.assert_allclose(b.t_m2c, a.t_m2c, atol=1e-15)
        np.testing.assert_allclose(b.R_m2c, a.R_m2c, atol=1e-12)


def test_header_optional_and_blank_lines(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text(f"48,1,1,1.0,{GOOD_R},0 0 1000,-1\n\n49,1,2,0.3,{GOOD_R},10 20 800,0.5\n")
    got = read_bop_csv(p, OBJS, FRAMES)
    assert [g.key for g in got] == [(48, 1, 1), (49, 1, 2)]
    np.testing.assert_allclose(got[1].t_m2c, [0.01, 0.02, 0.8])


def test_near_rotation_is_projected(tmp_path):
    R = np.eye(3) + 1e-4 * np.array([[0, 1, 0], [0, 0, 0], [0, 0, 0]])
    p = tmp_path / "r.csv"
    p.write_text(f"48,1,1,1.0,{' '.join(map(str, R.reshape(-1)))},0 0 1000,-1\n")
    R2 = read_bop_csv(p)[0].R_m2c
    np.testing.assert_allclose(R2 @ R2.T, np.eye(3), atol=1e-14)


def test_highest_score_wins():
    I, t = np.eye(3), np.zeros(3)
    preds = [PosePrediction(48, 1, 1, 0.2, I, t + 1), PosePrediction(48, 1, 1, 0.9, I, t + 2),
             PosePrediction(48, 1, 1, 0.9, I, t + 3), PosePrediction(48, 1, 2, 0.1, I, t)]
    best = best_per_key(preds)
    assert best[(48, 1, 1)].t_m2c[0] == 2  # highest score; ties keep the first
    assert len(best) == 2


BAD = {
    "fields": (f"48,1,1,1.0,{GOOD_R},0 0 1000", "expected 7 comma-separated fields"),
    "non_numeric": (f"48,1,1,high,{GOOD_R},0 0 1000,-1", "score is not numeric"),
    "non_int": (f"48,x,1,1.0,{GOOD_R},0 0 1000,-1", "im_id is not an integer"),
    "r_count": ("48,1,1,1.0,1 0 0 0 1 0 0 0,0 0 1000,-1", "R must be 9"),
    "not_rotation": ("48,1,1,1.0,1 0 0 0 1 0 0 0 -1,0 0 1000,-1", "R is not a rotation"),
    "scaled": ("48,1,1,1.0,2 0 0 0 2 0 0 0 2,0 0 1000,-1", "R is not a rotation"),
    "nan": (f"48,1,1,1.0,{GOOD_R},0 nan 1000,-1", "t has NaN or inf"),
    "inf_score": (f"48,1,1,inf,{GOOD_R},0 0 1000,-1", "score is NaN or inf"),
    "unknown_obj": (f"48,1,7,1.0,{GOOD_R},0 0 1000,-1", "unknown obj_id 7"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_lines_name_file_and_line(tmp_path, case):
    line, msg = BAD[case]
    p = tmp_path / "r.csv"
    p.write_text(f"scene_id,im_id,obj_id,score,R,t,time\n48,1,2,1.0,{GOOD_R},0 0 1000,-1\n{line}\n")
    with pytest.raises(InputError, match=msg) as exc:
        read_bop_csv(p, OBJS, FRAMES)
    assert exc.value.line == 3 and str(exc.value).startswith(f"{p}:3: ")


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_bop_csv(tmp_path / "nope.csv")
