"""scripts/heldout.py: pooling held-out splits with the evaluator's table (hand-computed AUCs,
ADD vs ADD-S by symmetry, misses), reading a scored split back, and bad input."""

import importlib.util
import math
from pathlib import Path

import pytest

from sphpose_cli.eval.scoring import ErrorRow, write_errors_csv
from sphpose_cli.eval.tables import ObjectSpec

_SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "heldout.py"
_SPEC = importlib.util.spec_from_file_location("heldout", _SCRIPT)
heldout = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(heldout)

BOWL, MUG, DRILL = (ObjectSpec(1, "bowl", True, math.nan), ObjectSpec(6, "mug", False, math.nan),
                    ObjectSpec(5, "drill", False, math.nan))


def _row(o: ObjectSpec, add: float, adds: float, im: int = 0) -> ErrorRow:
    found = math.isfinite(add)
    return ErrorRow(1, im, o.obj_id, o.name, found, add, adds, 10.0 if found else math.inf, 0.01 if found else math.inf)


def test_split_scores_by_hand():
    # VOCap (the toolbox's right Riemann sum) = m/n - sum_{j<m} d_(j) / (0.1 n) over the m sorted
    # distances <= 0.1 m: ADD-S 0.02, 0.05, miss -> 2/3 - 0.02/0.3 = 60 %
    rows = [_row(BOWL, 0.08, 0.02), _row(MUG, 0.05, 0.05, 1), _row(MUG, math.inf, math.inf, 2)]
    s = heldout.split_scores(rows, [BOWL, MUG])
    assert s["instances"] == 3
    assert s["adds"] == pytest.approx(60.0)
    # ADD(-S): the bowl's ADD-S (symmetric; its ADD 0.08 would give 2/3 - 0.05/0.3 = 50 %)
    assert s["add_s"] == pytest.approx(60.0)
    # the mug alone: 0.05 and a miss -> 1/2 - 0 = 50 %
    assert s["mug"] == pytest.approx(50.0)


def test_asymmetric_objects_use_add_and_pooling_concatenates():
    # ADD 0.03, 0.09 -> 1 - 0.03/0.2 = 85 %; ADD-S 0.01, 0.04 -> 1 - 0.01/0.2 = 95 %
    a, b = [_row(DRILL, 0.09, 0.01)], [_row(DRILL, 0.03, 0.04, 1)]
    s = heldout.split_scores(a + b, [DRILL, BOWL])
    assert s["adds"] == pytest.approx(95.0)
    assert s["add_s"] == pytest.approx(85.0)
    assert s["drill"] == pytest.approx(85.0)
    assert s["bowl"] != s["bowl"]  # no instance: NaN


def test_read_split_round_trip(tmp_path):
    rows = [_row(BOWL, math.inf, math.inf), _row(MUG, 0.03, 0.02, 1)]
    write_errors_csv(tmp_path / "errors.csv", rows)
    (tmp_path / "table_ycb.csv").write_text("object,obj_id,symmetric,instances,auc_adds\nbowl,1,1,1,0.0\n"
                                             "mug,6,0,1,0.0\nALL,,,2,0.0\nMEAN,,,2,0.0\n")
    back, objects = heldout.read_split(tmp_path)
    assert [(o.obj_id, o.name, o.symmetric) for o in objects] == [(1, "bowl", True), (6, "mug", False)]
    assert heldout.split_scores(back, objects) == pytest.approx(heldout.split_scores(rows, objects), nan_ok=True)
    assert heldout.split_scores(back, objects)["bowl"] == 0.0


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    for argv in (["--run", str(tmp_path)], ["--tag"], ["--bogus", "1"], []):
        with pytest.raises(SystemExit) as e:
            heldout.main(argv)
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("heldout: ") and err.count("\n") == 1


def test_with_test_split_weights_by_instances(tmp_path):
    # held out: one split of two mug instances, ADD 0.03 and 0.09 -> ADD(-S) 1 - 0.03/0.2 = 85 %,
    # ADD-S 0.01 and 0.04 -> 95 %; the test split's ALL row: 2 instances at 60 / 50 %
    rows = [_row(MUG, 0.09, 0.01), _row(MUG, 0.03, 0.04, 1)]
    (tmp_path / "s7").mkdir()
    write_errors_csv(tmp_path / "s7" / "errors.csv", rows)
    (tmp_path / "s7" / "table_ycb.csv").write_text("object,obj_id,symmetric,instances,auc_adds\nmug,6,0,2,0.0\n")
    test = tmp_path / "test_table.csv"
    # the columns read by name (ALL row: instances, auc_adds, auc_add_or_s), not by position
    test.write_text("object,auc_add_or_s,obj_id,auc_add,symmetric,instances,auc_adds\n"
                    "mug,50.0,6,45.0,0,2,60.0\nALL,50.0,,45.0,,2,60.0\n")
    w = heldout.with_test_split(test, tmp_path, seeds=(7,))
    assert (w["test_n"], w["heldout_n"], w["all_n"]) == (2, 2, 4)
    assert (w["test_adds"], w["test_add_s"]) == (60.0, 50.0)
    assert w["heldout_adds"] == pytest.approx(95.0) and w["heldout_add_s"] == pytest.approx(85.0)
    assert w["all_adds"] == pytest.approx(77.5) and w["all_add_s"] == pytest.approx(67.5)


def test_write_trials_rows_skip_unscored_runs_and_read_the_last_validation(tmp_path):
    import csv
    import io

    rows = [_row(MUG, 0.09, 0.01), _row(MUG, 0.03, 0.04, 1)]   # ADD(-S) 85 %, ADD-S 95 % (as above)
    for s in ("s7", "s8", "s9"):
        (tmp_path / "a" / s).mkdir(parents=True)
        write_errors_csv(tmp_path / "a" / s / "errors.csv", rows)
        (tmp_path / "a" / s / "table_ycb.csv").write_text("object,obj_id,symmetric,instances,auc_adds\nmug,6,0,2,0.0\n")
    (tmp_path / "b" / "s7").mkdir(parents=True)              # s8 / s9 not scored yet: no row
    test = tmp_path / "test_table.csv"
    test.write_text("object,obj_id,symmetric,instances,auc_adds,auc_add_or_s\nALL,,,2,60.0,50.0\n")
    curve = tmp_path / "curve.csv"
    curve.write_text("train_min,val_adds_auc,val_add_s_auc,rot_coarse_med_deg\n1.0,2,3,4\n12.345,70.5,60.25,33.333\n")
    out = io.StringIO()
    heldout.write_trials([("a", 0, 100, "x", test, tmp_path / "a", curve),
                          ("b", 1, 100, "x", test, tmp_path / "b", curve),
                          ("c", 2, 200, "y", test, tmp_path / "a", tmp_path / "none.csv")], out)
    got = list(csv.DictReader(io.StringIO(out.getvalue())))
    assert [r["run"] for r in got] == ["a", "c"]
    a, c = got
    assert (a["train_min"], a["val_adds"], a["val_add_s"], a["val_rot_coarse_deg"]) == ("12.35", "70.50", "60.25", "33.33")
    assert c["train_min"] == "" and c["object_steps"] == "200"
    # held out: the two instances three times; VOCap (YCB toolbox) over the sorted distances, each step
    # at the accuracy where it ends: ADD-S 0.01 x3, 0.04 x3 -> (0.01/6 + 0.03 * 4/6 + 0.06) / 0.1 = 81.67 %,
    # ADD 0.03 x3, 0.09 x3 -> (0.03/6 + 0.06 * 4/6 + 0.01) / 0.1 = 55 %; with the test split's 2 at 60 / 50:
    # (120 + 490) / 8 = 76.25, (100 + 330) / 8 = 53.75
    assert (a["all_n"], a["heldout_adds"], a["heldout_add_s"]) == ("8", "81.67", "55.00")
    assert (a["all_adds"], a["all_add_s"]) == ("76.25", "53.75")
