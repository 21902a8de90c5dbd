"""VOCap AUC and 0.1 d accuracy against hand values and a literal port of the toolbox."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphpose_cli.ablation.metrics import Errors, accuracy_01d, compute_metric, load_errors, vocap_auc
from sphpose_cli.ablation.suites import Metric


def vocap_literal(d, max_d=0.1):
    """Literal port of YCB_Video_toolbox plot_accuracy_keyframe.m + VOCap.m."""
    d = np.sort(np.where(np.asarray(d, float) > max_d, np.inf, d))
    n = d.size
    acc = np.arange(1, n + 1) / n
    keep = np.isfinite(d)
    rec, prec = d[keep], acc[keep]
    if rec.size == 0:
        return 0.0
    mrec = np.concatenate([[0.0], rec, [max_d]])
    mpre = np.concatenate([[0.0], prec, [prec[-1]]])
    for i in range(1, mpre.size):           # VOCap.m: for i=2:numel(mpre), running max
        mpre[i] = max(mpre[i], mpre[i - 1])
    i = np.nonzero(mrec[1:] != mrec[:-1])[0] + 1
    return 100.0 * np.sum((mrec[i] - mrec[i - 1]) * mpre[i]) / max_d


def test_vocap_hand_values():
    assert vocap_auc(np.array([0.02, 0.04])) == pytest.approx(90.0)       # 1 - 10/2 * 0.02
    assert vocap_auc(np.array([0.0, 0.05, np.inf, 0.2])) == pytest.approx(50.0)
    assert vocap_auc(np.array([0.1])) == pytest.approx(100.0)             # inclusive limit
    assert vocap_auc(np.array([])) == 0.0
    assert vocap_auc(np.array([np.inf, 0.3])) == 0.0


def test_vocap_matches_the_toolbox(rng):
    for _ in range(20):
        d = rng.uniform(0, 0.15, size=rng.integers(1, 60))
        d[rng.random(d.size) < 0.1] = np.inf
        d[: d.size // 4] = np.round(d[: d.size // 4], 2)   # ties
        assert vocap_auc(d) == pytest.approx(vocap_literal(d), abs=1e-9)


def test_accuracy_is_strict():
    assert 0.1 * 0.5 == 0.05
    assert accuracy_01d(np.array([0.0499, 0.05, np.inf]), np.full(3, 0.5)) == pytest.approx(100 / 3)


def test_compute_metric_subsets_and_add_or_s():
    err = Errors(np.array([1, 2, 2, 3]), add_m=np.array([0.05, 0.09, 0.2, 0.02]),
                 adds_m=np.array([0.01, 0.001, 0.003, 0.02]))
    sym = {2}
    diam = {1: 0.2, 2: 0.05, 3: 0.1}
    v, n = compute_metric(Metric("x", "auc", "adds", "symmetric"), err, sym, diam)
    assert n == 2 and v == pytest.approx(100 * (1 - 10 / 2 * 0.001))
    v, n = compute_metric(Metric("x", "auc", "add_or_s", "all"), err, sym, diam)
    assert n == 4 and v == pytest.approx(vocap_auc(np.array([0.05, 0.001, 0.003, 0.02])))
    # add_or_s at 0.1 d: obj1 0.05 < 0.02? no; obj2 adds 0.001, 0.003 < 0.005 yes; obj3 0.02 < 0.01 no
    v, n = compute_metric(Metric("x", "acc01d", "add_or_s"), err, sym, diam)
    assert v == pytest.approx(50.0)
    assert compute_metric(Metric("x", "auc", "adds", "symmetric"), err, set(), diam) == (None, 0)
    with pytest.raises(ValueError, match="no diameter"):
        compute_metric(Metric("x", "acc01d", "add"), err, sym, {1: 0.1})


def test_load_errors_counts_misses_as_inf(tmp_path):
    p = tmp_path / "errors.csv"
    p.write_text("scene_id,im_id,obj_id,object,found,add_m,adds_m,re_deg,te_m\n"
                 "1,0,5,a,1,0.01,0.005,1,0.01\n1,1,5,a,0,,,,\n1,2,6,b,true,nan,0.02,1,1\n")
    e = load_errors(p)
    assert e.obj_id.tolist() == [5, 5, 6]
    assert e.add_m[0] == 0.01 and math.isinf(e.add_m[1]) and math.isinf(e.add_m[2])
    assert e.adds_m.tolist()[2] == 0.02


def test_load_errors_names_the_file(tmp_path):
    from sphpose_cli.errors import InputError

    with pytest.raises(InputError, match="errors.csv not found"):
        load_errors(tmp_path / "errors.csv")
    (tmp_path / "errors.csv").write_text("obj_id,found\n1,1\n")
    with pytest.raises(InputError, match="missing column"):
        load_errors(tmp_path / "errors.csv")
