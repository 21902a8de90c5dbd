"""The table of README.md: test-split and held-out scores of session 19/20 trainings, one CSV row each.

    PYTHONPATH=. .venv/bin/python results/trials/heldout-s20/scores.py > results/trials/heldout-s20/scores.csv
"""
import csv, sys
from pathlib import Path
sys.path.insert(0, 'scripts')
from heldout import read_split, split_scores, with_test_split
T = 'results/trials'
H = 'results/trials/heldout-s20'
# run, seed, variant, test-split table (ALL row)
RUNS = [
    ("ema_s0", 0, "profile", f"{T}/readout-mean/demo_m70/table_ycb.csv"),
    ("ema_s1", 1, "profile", f"{T}/readout-mean/seed1_m70/table_ycb.csv"),
    ("seed2", 2, "profile", f"{T}/readout-mean/seed2_m70/table_ycb.csv"),
    ("objlr8_s0", 0, "train.object_phase_lr_scale=2", f"{T}/object-phase-lr/objlr8_s0/table_ycb.csv"),
    ("objlr8_s1", 1, "train.object_phase_lr_scale=2", f"{H}/objlr8_s1/test/table_ycb.csv"),
    ("objlr8_s2", 2, "train.object_phase_lr_scale=2", f"{H}/objlr8_s2/test/table_ycb.csv"),
    ("ema_s0_ema0.99", 0, "EMA 0.99", f"{T}/ema/s0_ema0.99/table_ycb.csv"),
    ("ema_s1_ema0.99", 1, "EMA 0.99", f"{T}/ema/s1_ema0.99/table_ycb.csv"),
    ("os1200_s0", 0, "object_steps=1200 epochs=4", f"{T}/schedule-1200-4/os1200_s0/table_ycb.csv"),
    ("ag10_s0", 0, "sphere.act_grid=10", f"{T}/act-grid10/ag10_s0_m70/table_ycb.csv"),
]
for s in (0, 1, 2):
    RUNS.append((f"ag10os1200_s{s}", s, "sphere.act_grid=10 train.object_steps=1200", f"{H}/ag10os1200_s{s}/test/table_ycb.csv"))
out = csv.writer(sys.stdout)
out.writerow(["run", "seed", "variant", "test_n", "test_adds", "test_add_s", "heldout_n", "heldout_adds", "heldout_add_s",
              "s7_adds", "s8_adds", "s9_adds", "all_n", "all_adds", "all_add_s"])
for run, seed, variant, test in RUNS:
    if not Path(test).exists() or not Path(f"{H}/{run}/s9/errors.csv").exists():
        continue
    w = with_test_split(Path(test), Path(f"{H}/{run}"))
    per = [split_scores(*read_split(Path(f"{H}/{run}/s{s}")))["adds"] for s in (7, 8, 9)]
    out.writerow([run, seed, variant, w["test_n"], f"{w['test_adds']:.2f}", f"{w['test_add_s']:.2f}", w["heldout_n"],
                  f"{w['heldout_adds']:.2f}", f"{w['heldout_add_s']:.2f}", *[f"{v:.2f}" for v in per], w["all_n"],
                  f"{w['all_adds']:.2f}", f"{w['all_add_s']:.2f}"])
