"""Error functions and the VOCap AUC against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sphpose_cli.eval import metrics as M


def _ring(n=36, r=0.05):
    a = np.arange(n) * 2 * np.pi / n
    return np.stack([r * np.cos(a), r * np.sin(a), np.zeros(n)], axis=1)


def _Rz(deg):
    return Rotation.from_euler("z", deg, degrees=True).as_matrix()


def test_symmetric_ring_adds_zero_add_chord():
    # A ring of 36 points turned by one step (10°) about its axis maps onto itself.
    pts, I, t = _ring(), np.eye(3), np.array([0.0, 0.0, 0.8])
    assert M.adi(_Rz(10), t, I, t, pts) == pytest.approx(0.0, abs=1e-12)
    chord = 2 * 0.05 * math.sin(math.radians(5))  # every point moves by the same chord
    assert M.add(_Rz(10), t, I, t, pts) == pytest.approx(chord, rel=1e-12)
    assert M.re_deg(_Rz(10), I) == pytest.approx(10.0)
    assert M.te(t, t) == 0.0


def test_pure_translation_and_rotation_errors():
    pts = np.random.default_rng(0).normal(size=(50, 3)) * 0.03
    I = np.eye(3)
    assert M.add(I, [0.0, 0.03, 0.04], I, [0.0, 0.0, 0.0], pts) == pytest.approx(0.05)
    assert M.te(np.array([0.0, 0.03, 0.04]), np.zeros(3)) == pytest.approx(0.05)
    Rx = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    assert M.re_deg(Rx, I) == pytest.approx(30.0)
    assert M.re_deg(I, I) == 0.0  # clip keeps acos defined at round-off


def test_adi_is_gt_to_estimate_and_matches_bruteforce(rng):
    pts = rng.normal(size=(300, 3)) * np.array([0.06, 0.03, 0.01])
    Rs = Rotation.random(8, random_state=1).as_matrix()
    Re = Rotation.from_rotvec(rng.normal(size=(8, 3)) * 0.3).as_matrix() @ Rs
    tg = rng.normal(size=(8, 3)) * 0.1 + [0, 0, 0.9]
    t_e = tg + rng.normal(size=(8, 3)) * 0.02
    for backend in ["scipy"] + (["pykdtree"] if M._PyKDTree is not None else []):
        idx = M.PointIndex(pts, backend=backend)
        got = M.adi_batch(Re, t_e, Rs, tg, pts, idx)
        ref = [M.adi_bruteforce(Re[k], t_e[k], Rs[k], tg[k], pts) for k in range(8)]
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    # the reverse direction (estimate -> GT, DenseFusion's LINEMOD code) is a different number
    rev = M.adi_bruteforce(Rs[0], tg[0], Re[0], t_e[0], pts)
    assert abs(rev - got[0]) > 1e-6
    np.testing.assert_allclose(M.add_batch(Re, t_e, Rs, tg, pts),
                               [M.add(Re[k], t_e[k], Rs[k], tg[k], pts) for k in range(8)], atol=1e-15)


def test_adi_never_exceeds_add(rng):
    pts = rng.normal(size=(200, 3)) * 0.05
    for k in range(5):
        Re, Rg = Rotation.random(2, random_state=k).as_matrix()
        t = rng.normal(size=3)
        assert M.adi(Re, t, Rg, t + 0.01, pts) <= M.add(Re, t, Rg, t + 0.01, pts) + 1e-15


def _closed_form(d, n):
    d = np.sort(d[d <= 0.1])
    m = len(d)
    return m / n - (10.0 / n) * d[: m - 1].sum() if m else 0.0


def test_vocap_closed_form(rng):
    for trial in range(20):
        n = int(rng.integers(1, 60))
        d = rng.uniform(0, 0.15, n)
        d[rng.random(n) < 0.2] = np.inf
        if n > 3:
            d[1] = d[2]  # a tie
            d[0] = 0.1   # exactly the threshold
        assert M.vocap_auc_fraction(d) == pytest.approx(_closed_form(d, n), abs=1e-12)


def test_vocap_hand_values():
    assert M.vocap_auc_fraction([0.02, 0.05, np.inf, 0.2]) == pytest.approx(0.5 - 2.5 * 0.02)   # 0.45
    assert M.vocap_auc_fraction([0.0, 0.0]) == pytest.approx(1.0)
    assert M.vocap_auc_fraction([]) == 0.0


def test_single_missing_instance_counts():
    assert M.vocap_auc_fraction([np.inf]) == 0.0
    assert M.vocap_auc_fraction([0.0, np.inf]) == pytest.approx(0.5)
    assert M.acc_below([0.0, np.inf], 0.02) == pytest.approx(0.5)


def test_threshold_edges():
    # AUC: exactly 0.1 m is inside (the toolbox sets only D > 0.1 to inf) ...
    assert M.vocap_auc_fraction([0.1]) == pytest.approx(1.0)
    assert M.vocap_auc_fraction([0.0, 0.1]) == pytest.approx(1.0)
    # ... the next float above is out
    assert M.vocap_auc_fraction([np.nextafter(0.1, 1.0)]) == 0.0
    # LINEMOD 0.1d: strict
    d = 0.1 * 0.17
    assert M.acc_below([d], d) == 0.0
    assert M.acc_below([np.nextafter(d, 0.0)], d) == 1.0
    assert M.acc_below([d], d, strict=False) == 1.0
    assert M.acc_below([0.02], 0.02) == 0.0  # DenseFusion's < 2 cm is strict


def test_nan_is_a_failure_not_nan():
    assert M.vocap_auc_fraction([np.nan, 0.0]) == pytest.approx(0.5)
    assert M.acc_below([np.nan, 0.0], 0.1) == pytest.approx(0.5)
    assert not math.isnan(M.vocap_auc_fraction([np.nan]))


def test_accuracy_curve_counts_failures():
    x, y = M.accuracy_curve([0.03, 0.01, np.inf, 0.5])
    np.testing.assert_allclose(x, [0.01, 0.03])
    np.testing.assert_allclose(y, [0.25, 0.5])
