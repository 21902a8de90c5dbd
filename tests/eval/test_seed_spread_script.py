"""scripts/seed_spread.py: a training's validation marks, several seeds pooled per mark (hand-computed
means and ranges, a mark one run did not reach), test tables side by side, the files it writes, bad input."""

import csv
import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import pytest

_SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "seed_spread.py"
_SPEC = importlib.util.spec_from_file_location("seed_spread", _SCRIPT)
seed_spread = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(seed_spread)

COLS = ("train_min", "train_cpu_min", "epoch", "global_step", "val_adds_auc", "val_add_s_auc", "rot_coarse_med_deg")


def _curve(*rows) -> list[dict]:
    """learning_curve.csv rows as the reader gives them: (train_min, adds, add_s, rot) -> strings."""
    return [dict(zip(COLS, (str(t), "", "0", "0", str(a), str(s), "" if r is None else str(r)))) for t, a, s, r in rows]


A = _curve((5.013, 60.0, 50.0, 80.0), (15.02, 70.0, 60.0, 40.0), (47.3, 75.0, 65.0, 30.0), (123.3, 86.0, 81.0, 9.0))
B = _curve((5.004, 62.0, 48.0, 90.0), (15.01, 74.0, 64.0, None), (118.0, 88.0, 79.0, 11.0))


def test_marks_round_to_the_minute_and_skip_epochs_between_them():
    m = seed_spread.curve_marks(A)
    # 47.3 min is a validated epoch (0.3 min from the minute), keyed by its number
    assert list(m) == ["5 min", "15 min", "epoch 0", "end"]
    assert m["end"] == {"train_min": 123.3, "adds": 86.0, "add_s": 81.0, "rot_deg": 9.0}
    assert math.isnan(seed_spread.curve_marks(B)["15 min"]["rot_deg"])


def test_pool_curves_by_hand():
    rows = {r["mark"]: r for r in seed_spread.pool_curves({"s0": A, "s1": B})}
    assert list(rows) == ["5 min", "15 min", "epoch 0", "end"]
    assert rows["5 min"]["n"] == 2 and rows["epoch 0"]["n"] == 1
    assert rows["5 min"]["adds_mean"] == pytest.approx(61.0)
    assert (rows["5 min"]["adds_min"], rows["5 min"]["adds_max"]) == (60.0, 62.0)
    assert rows["5 min"]["add_s_mean"] == pytest.approx(49.0)
    # B's rotation at 15 min is empty: the mean is A's alone
    assert rows["15 min"]["rot_deg_mean"] == pytest.approx(40.0)
    assert rows["end"]["train_min_mean"] == pytest.approx((123.3 + 118.0) / 2)
    assert (rows["end"]["add_s_min"], rows["end"]["add_s_max"]) == (79.0, 81.0)


def test_a_mark_one_run_did_not_reach_counts_only_the_others():
    C = _curve((5.01, 64.0, 52.0, 70.0), (30.02, 80.0, 70.0, 20.0), (60.0, 84.0, 75.0, 12.0))
    rows = {r["mark"]: r for r in seed_spread.pool_curves({"a": A, "c": C})}
    # ordered by their mean training minutes: A's epoch at 47.3 after C's 30-minute mark
    assert list(rows) == ["5 min", "15 min", "30 min", "epoch 0", "end"]
    assert rows["15 min"]["n"] == 1 and rows["30 min"]["n"] == 1
    assert rows["30 min"]["adds_mean"] == 80.0
    # C's last row (60 min) is its end, pooled with A's 123.3-minute end
    assert rows["end"]["adds_mean"] == pytest.approx(85.0)


def _table(bowl, mug, all_):
    return [{"object": "bowl", "instances": "3", "auc_adds": str(bowl[0]), "auc_add_or_s": str(bowl[1])},
            {"object": "mug", "instances": "2", "auc_adds": str(mug[0]), "auc_add_or_s": str(mug[1])},
            {"object": "ALL", "instances": "5", "auc_adds": str(all_[0]), "auc_add_or_s": str(all_[1])},
            {"object": "MEAN", "instances": "5", "auc_adds": "0", "auc_add_or_s": "0"}]


def test_pool_tables_by_hand():
    rows = seed_spread.pool_tables({"s0": _table((90, 90), (80, 50), (86, 74)),
                                    "s1": _table((94, 94), (84, 58), (90, 80))})
    assert [r["object"] for r in rows] == ["bowl", "mug", "ALL"]  # MEAN dropped, ALL last
    mug = rows[1]
    assert (mug["s0_add_s"], mug["s1_add_s"]) == (50.0, 58.0)
    assert mug["add_s_mean"] == pytest.approx(54.0) and mug["add_s_range"] == pytest.approx(8.0)
    assert rows[2]["adds_mean"] == pytest.approx(88.0) and rows[2]["instances"] == 5


def _write(folder: Path, rows: list[dict]) -> None:
    folder.mkdir(parents=True)
    with open(folder / "learning_curve.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLS)
        w.writeheader()
        w.writerows(rows)


def test_cli_writes_the_curve_files_and_skips_the_table_without_tables(tmp_path):
    _write(tmp_path / "a", A)
    _write(tmp_path / "b", B)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, str(_SCRIPT), "--out", str(out), "--run", f"s0={tmp_path / 'a'}",
                        "--run", f"s1={tmp_path / 'b'}"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["seeds_curve.csv", "seeds_curve.md", "seeds_curve.png"]
    back = list(csv.DictReader(open(out / "seeds_curve.csv")))
    assert [b["mark"] for b in back] == ["5 min", "15 min", "epoch 0", "end"] and back[0]["adds_mean"] == "61.00"
    assert "| 5 min | 2 |" in (out / "seeds_curve.md").read_text()


@pytest.mark.parametrize("args, says", [
    (["--out", "X", "--run", "a=MISSING"], "at least two"),
    (["--out", "X", "--run", "a=MISSING", "--run", "b=MISSING"], "MISSING: neither learning_curve.csv nor table_ycb"),
    (["--out", "X", "--run", "a=M", "--run", "a=N"], "a new NAME"),
    (["--bogus", "1"], "usage"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, says):
    r = subprocess.run([sys.executable, str(_SCRIPT), *args], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert says in r.stderr and len(r.stderr.strip().splitlines()) == 1


def _write_table(folder: Path, rows: list[dict]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "table_ycb.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["object", "instances", "auc_adds", "auc_add_or_s"])
        w.writeheader()
        w.writerows(rows)


def test_cli_with_tables_alone_writes_the_table_files(tmp_path):
    _write_table(tmp_path / "a", _table((90, 90), (80, 50), (86, 74)))
    _write_table(tmp_path / "b", _table((94, 94), (84, 58), (90, 80)))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, str(_SCRIPT), "--out", str(out), "--run", f"s0={tmp_path / 'a'}",
                        "--run", f"s1={tmp_path / 'b'}"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["seeds_table.csv", "seeds_table.md"]
    md = (out / "seeds_table.md").read_text()
    assert "| mug | 2 | 80.0 / 50.0 | 84.0 / 58.0 | 82.0 / 54.0 | 4.0 / 8.0 |" in md
