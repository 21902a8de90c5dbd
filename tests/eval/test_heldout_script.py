"""scripts/heldout.py's pooling of held-out splits: hand-computed AUCs, symmetry and misses."""

import csv
import importlib.util
from pathlib import Path

import pytest

_SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "heldout.py"
_SPEC = importlib.util.spec_from_file_location("heldout", _SCRIPT)
heldout = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(heldout)


def _row(obj: str, add: str, adds: str) -> dict:
    return {"object": obj, "add_m": add, "adds_m": adds}


def test_pooled_scores_by_hand():
    # VOCap (the toolbox's right Riemann sum) = m/n - sum_{j<m} d_(j) / (0.1 n) over the m sorted
    # distances <= 0.1 m: ADD-S 0.02, 0.05, miss -> 2/3 - 0.02/0.3 = 60 %
    rows = [_row("bowl", "0.08", "0.02"), _row("mug", "0.05", "0.05"), _row("mug", "inf", "inf")]
    s = heldout.pooled_scores(rows, {"bowl": True, "mug": False}, ["bowl", "mug"])
    assert s["instances"] == 3
    assert s["adds"] == pytest.approx(60.0)
    # ADD(-S): the bowl's ADD-S (symmetric), the mug's ADD: the same distances here
    assert s["add_s"] == pytest.approx(60.0)
    # the mug alone: 0.05 and a miss -> 1/2 - 0 = 50 %
    assert s["mug"] == pytest.approx(50.0)


def test_asymmetric_objects_use_add():
    # ADD 0.03, 0.09 -> 1 - 0.03/0.2 = 85 %; ADD-S 0.01, 0.04 -> 1 - 0.01/0.2 = 95 %
    rows = [_row("drill", "0.09", "0.01"), _row("drill", "0.03", "0.04")]
    s = heldout.pooled_scores(rows, {"drill": False}, ["drill", "bowl"])
    assert s["adds"] == pytest.approx(95.0)
    assert s["add_s"] == pytest.approx(85.0)
    assert s["drill"] == pytest.approx(85.0)
    assert s["bowl"] != s["bowl"]  # no instance: NaN


def test_read_errors(tmp_path):
    with open(tmp_path / "errors.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scene_id", "im_id", "obj_id", "object", "found", "add_m", "adds_m", "re_deg", "te_m"])
        w.writerow([1, 0, 2, "bowl", 0, "inf", "inf", "inf", "inf"])
    (tmp_path / "table_ycb.csv").write_text("object,obj_id,symmetric,instances,auc_adds\nbowl,1,1,1,0.0\n"
                                             "mug,6,0,0,0.0\nALL,,,1,0.0\n")
    rows, sym = heldout.read_errors(tmp_path)
    assert sym == {"bowl": True, "mug": False}
    assert heldout.pooled_scores(rows, sym, ["bowl"])["adds"] == 0.0


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    for argv in (["--run", str(tmp_path)], ["--tag"], ["--bogus", "1"], []):
        with pytest.raises(SystemExit) as e:
            heldout.main(argv)
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("heldout: ") and err.count("\n") == 1
