"""Suite metrics: percent, subsets, ADD(-S), the strict 0.1 d boundary, misses, read through eval."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphpose_cli.errors import InputError
from sphpose_cli.experiments.ablation.metrics import Errors, compute_metric, load_errors, paired_noise
from sphpose_cli.experiments.ablation.suites import Metric

ERR = Errors(np.array([1, 2, 2, 3]), add_m=np.array([0.05, 0.09, 0.2, 0.02]),
             adds_m=np.array([0.01, 0.001, 0.003, 0.02]))
SYM = {2}
DIAM = {1: 0.2, 2: 0.05, 3: 0.1}


def test_auc_is_percent_over_the_subset():
    # symmetric subset: ADD-S 0.001, 0.003 -> VOCap = 1 - (1/(0.1·2))·0.001 = 0.995 (the larger
    # distance is the last one, it does not enter the sum)
    v, n = compute_metric(Metric("x", "auc", "adds", "symmetric"), ERR, SYM, DIAM)
    assert n == 2 and v == pytest.approx(99.5)
    # add_or_s over all: 0.05 (ADD, obj 1), 0.001, 0.003 (ADD-S, obj 2), 0.02 (ADD, obj 3):
    # sorted 0.001, 0.003, 0.02, 0.05 -> 1 - (0.001 + 0.003 + 0.02) / (0.1·4) = 0.94
    v, n = compute_metric(Metric("x", "auc", "add_or_s", "all"), ERR, SYM, DIAM)
    assert n == 4 and v == pytest.approx(94.0)
    # plain ADD over all: 0.02, 0.05, 0.09 within 0.1 m, 0.2 beyond: 3/4 - (0.02 + 0.05)/(0.1·4)
    v, _ = compute_metric(Metric("x", "auc", "add", "all"), ERR, SYM, DIAM)
    assert v == pytest.approx(100 * (0.75 - 0.07 / 0.4))


def test_accuracy_at_a_tenth_of_the_diameter_is_strict():
    # add_or_s: obj1 0.05 < 0.02? no; obj2 ADD-S 0.001, 0.003 < 0.005 yes; obj3 0.02 < 0.01 no
    v, n = compute_metric(Metric("x", "acc01d", "add_or_s"), ERR, SYM, DIAM)
    assert v == pytest.approx(50.0) and n == 4
    # a distance exactly at 0.1 × diameter fails; the next float below passes
    thr = 0.1 * 0.5
    at = Errors(np.array([7, 7]), add_m=np.array([thr, np.nextafter(thr, 0.0)]), adds_m=np.zeros(2))
    v, _ = compute_metric(Metric("x", "acc01d", "add"), at, set(), {7: 0.5})
    assert v == pytest.approx(50.0)


def test_empty_subset_and_unknown_diameter():
    assert compute_metric(Metric("x", "auc", "adds", "symmetric"), ERR, set(), DIAM) == (None, 0)
    with pytest.raises(ValueError, match="no diameter"):
        compute_metric(Metric("x", "acc01d", "add"), ERR, SYM, {1: 0.1})


def test_errors_csv_is_read_by_the_evaluator_and_misses_stay_in_the_count(tmp_path):
    from sphpose_cli.eval.scoring import ErrorRow, write_errors_csv

    p = tmp_path / "errors.csv"
    write_errors_csv(p, [ErrorRow(1, 0, 5, "a", True, 0.01, 0.005, 1.0, 0.01),
                         ErrorRow(1, 1, 5, "a", False),
                         ErrorRow(1, 2, 6, "b", True, 0.03, 0.02, 1.0, 0.01)])
    e = load_errors(p)
    assert e.obj_id.tolist() == [5, 5, 6]
    assert e.add_m[0] == 0.01 and math.isinf(e.add_m[1]) and math.isinf(e.adds_m[1])
    # the miss is a failure in the denominator: 2 of 3 found -> AUC < 2/3
    v, n = compute_metric(Metric("x", "auc", "adds", "all"), e, set(), {})
    assert n == 3 and v == pytest.approx(100 * (2 / 3 - 0.005 / 0.3))


def test_a_bad_errors_file_names_the_file(tmp_path):
    with pytest.raises(InputError, match="errors.csv"):
        load_errors(tmp_path / "errors.csv")
    (tmp_path / "errors.csv").write_text("obj_id,found\n1,1\n")
    with pytest.raises(InputError, match="header must be"):
        load_errors(tmp_path / "errors.csv")


def _acc(frames, passed):
    """Errors whose ADD is 0 (passes 0.1 d) or 1 m (fails) per instance, in the given frames."""
    n = len(passed)
    return Errors(np.full(n, 1), add_m=np.where(np.array(passed), 0.0, 1.0), adds_m=np.zeros(n),
                  frame=np.array([(1, f) for f in frames]))


ACC = Metric("x", "acc01d", "add")


def test_paired_noise_is_zero_for_the_same_errors_and_none_for_other_instances():
    a = _acc([0, 1, 2], [True, False, True])
    assert paired_noise(ACC, a, a, set(), {1: 0.1}) == 0.0
    other = _acc([0, 2, 1], [True, False, True])         # the same frames in another order
    assert paired_noise(ACC, a, other, set(), {1: 0.1}) is None
    assert paired_noise(ACC, a, Errors(a.obj_id, a.add_m, a.adds_m), set(), {1: 0.1}) is None


def test_paired_noise_resamples_whole_frames():
    # two frames; a passes everywhere, b fails both instances of frame 0. A draw of 2 frames with
    # replacement holds frame 0 twice, once or never (1/4, 1/2, 1/4): the difference is 100, 50 or
    # 0 points, SD = sqrt(0.5 · 50²) = 35.36. Resampling the 4 instances one by one would give
    # 100 · Binomial(4, 1/2) / 4, SD 25.
    a = _acc([0, 0, 1, 1], [True] * 4)
    b = _acc([0, 0, 1, 1], [False, False, True, True])
    se = paired_noise(ACC, a, b, set(), {1: 0.1}, n_boot=8000)
    assert se == pytest.approx(math.sqrt(0.5) * 50, rel=0.04)
    assert paired_noise(ACC, a, b, set(), {1: 0.1}, n_boot=200, seed=3) == \
        paired_noise(ACC, a, b, set(), {1: 0.1}, n_boot=200, seed=3)
