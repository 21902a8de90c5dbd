"""YCB and LINEMOD tables from hand-made error rows; reported columns in the Markdown."""

from __future__ import annotations

import math

import pytest

from sphpose_cli.eval import report
from sphpose_cli.eval.scoring import ErrorRow
from sphpose_cli.eval.tables import LINEMOD_COLUMNS, YCB_COLUMNS, ObjectSpec, linemod_table, table_csv_text, ycb_table

INF = math.inf
OBJS = [ObjectSpec(1, "alpha", False, 0.2), ObjectSpec(2, "beta", True, 0.1), ObjectSpec(3, "gamma", False, 0.1)]


def _rows():
    # second ADD-S values are exactly the LINEMOD thresholds 0.1 * diameter as computed in float
    a = [(0.01, 0.005), (0.03, 0.1 * 0.2), (INF, INF)]
    b = [(0.05, 0.0), (0.07, 0.1 * 0.1)]
    return ([ErrorRow(48, k, 1, "alpha", not math.isinf(x), x, y) for k, (x, y) in enumerate(a)] +
            [ErrorRow(48, k, 2, "beta", True, x, y) for k, (x, y) in enumerate(b)])


def test_ycb_table_hand_values():
    t = {r["object"]: r for r in ycb_table(_rows(), OBJS)}
    assert list(t) == ["alpha", "beta", "gamma", "ALL", "MEAN"]
    a, b = t["alpha"], t["beta"]
    assert a["instances"] == 3 and a["symmetric"] is False
    assert a["auc_add"] == pytest.approx(100 * (2 / 3 - 10 / 3 * 0.01))
    assert a["auc_adds"] == pytest.approx(100 * (2 / 3 - 10 / 3 * 0.005))
    assert a["auc_add_or_s"] == a["auc_add"]                        # not symmetric: ADD
    assert a["acc_adds_2cm"] == pytest.approx(100 / 3)              # 0.02 is not < 2 cm
    assert b["auc_add"] == pytest.approx(75.0) and b["auc_add_or_s"] == b["auc_adds"] == pytest.approx(100.0)
    assert t["gamma"]["instances"] == 0 and math.isnan(t["gamma"]["auc_adds"])
    # ALL pools one curve over [0.01, 0.03, inf] (alpha, ADD) + [0.0, 0.01] (beta, ADD-S)
    assert t["ALL"]["instances"] == 5
    assert t["ALL"]["auc_add_or_s"] == pytest.approx(100 * (4 / 5 - 2 * (0.0 + 0.01 + 0.01)))
    assert t["MEAN"]["auc_add_or_s"] == pytest.approx((a["auc_add_or_s"] + b["auc_add_or_s"]) / 2)
    assert t["ALL"]["auc_add_or_s"] != pytest.approx(t["MEAN"]["auc_add_or_s"])


def test_linemod_table_strict_and_lost_detections_count():
    t = {r["object"]: r for r in linemod_table(_rows(), OBJS)}
    a, b = t["alpha"], t["beta"]
    assert a["acc_add_01d"] == pytest.approx(100 / 3)      # thr 0.02 m; the lost one fails, stays in n
    assert a["acc_adds_01d"] == pytest.approx(100 / 3)     # d == 0.1 d fails (strict)
    assert b["acc_add_01d"] == 0.0 and b["acc_adds_01d"] == pytest.approx(50.0)   # d == 0.1 d fails
    assert b["acc_add_or_s_01d"] == b["acc_adds_01d"]
    assert t["ALL"]["acc_add_or_s_01d"] == pytest.approx(40.0)                    # 2 of 5
    assert t["MEAN"]["acc_add_or_s_01d"] == pytest.approx((100 / 3 + 50) / 2)


def test_csv_columns_exact():
    text = table_csv_text(YCB_COLUMNS, ycb_table(_rows(), OBJS))
    assert text.splitlines()[0] == "object,obj_id,symmetric,instances,auc_adds,auc_add,auc_add_or_s,acc_adds_2cm"
    assert text.splitlines()[2].startswith("beta,2,1,2,100.000000")
    text = table_csv_text(LINEMOD_COLUMNS, linemod_table(_rows(), OBJS))
    assert text.splitlines()[0] == "object,obj_id,symmetric,instances,acc_add_01d,acc_adds_01d,acc_add_or_s_01d"
    assert text.splitlines()[-2].startswith("ALL,,,5,")


def test_reported_columns_by_name():
    rep = report.load_reported()["datasets"]["ycbv"]
    objs = [ObjectSpec(k + 1, n, n in rep["symmetric"], 0.2) for k, n in enumerate(rep["objects"])]
    rows = [ErrorRow(48, 1, 13, "024_bowl", True, 0.01, 0.01)]
    md = report.markdown("ycb", ycb_table(rows, objs), objs, "mine", "t")
    assert "| PoseCNN+ICP (reported) | DF (iterative) (reported) | PVN3D+ICP (reported) | Ours (depth) (reported) | mine |" in md
    assert "| 024_bowl* | 81.0 | 89.5 | 92.8 | 94.3 | 100.0 |" in md
    assert "| ALL (pooled) | 93.0 | 93.2 | 96.1 | 96.3 |" in md          # complete set: pooled averages
    assert "| ALL (pooled) | 85.4 | 86.1 | 92.3 | 92.7 |" in md          # ADD(-S) block
    part = objs[:3]
    md = report.markdown("ycb", ycb_table([], part), part, "mine", "t")
    assert "| ALL (pooled) | – | – | – | – |" in md                     # no average for a subset
    tex = report.latex("ycb", ycb_table(rows, objs), objs, "mine", "t")
    assert "\\begin{tabular}" in tex and "024\\_bowl*" in tex


def test_reported_linemod_alias_and_no_match():
    objs = [ObjectSpec(2, "cam", False, 0.17), ObjectSpec(10, "eggbox", True, 0.16)]
    md = report.markdown("linemod", linemod_table([], objs), objs, "mine", "t")
    assert "| cam | 94.4 | 99.6 | 99.6 | 93.5 | – |" in md
    md = report.markdown("ycb", ycb_table(_rows(), OBJS), OBJS, "mine", "t")
    assert "(reported)" not in md
