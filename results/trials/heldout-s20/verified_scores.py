"""The verified pass (10 hypotheses + ICP) of the profile's and the act_grid 10 / 1,200-step trainings:
test split, pooled held-out, all 784 (README.md, "The verified pass").

    PYTHONPATH=. .venv/bin/python results/trials/heldout-s20/verified_scores.py > results/trials/heldout-s20/verified_scores.csv
"""
import csv
import sys
from pathlib import Path

sys.path.insert(0, "scripts")
from heldout import with_test_split  # noqa: E402

H = "results/trials/heldout-s20/verified"
TESTS = {"ema_s0": "results/trials/heldout-s20/verified/ema_s0/test/table_ycb.csv",  # session 18-21 demo training, its verified pass (results/demo/ until session 22)
         "ema_s1": "results/trials/readout-mean/seed1_m70_ver/table_ycb.csv",
         "seed2": "results/trials/readout-mean/seed2_m70_ver/table_ycb.csv"}
out = csv.writer(sys.stdout)
out.writerow(["run", "test_adds", "test_add_s", "heldout_adds", "heldout_add_s", "all_adds", "all_add_s"])
for run in ("ema_s0", "ema_s1", "seed2", "ag10os1200_s0", "ag10os1200_s1", "ag10os1200_s2"):
    test = TESTS.get(run, f"{H}/{run}/test/table_ycb.csv")
    w = with_test_split(Path(test), Path(f"{H}/{run}"))
    out.writerow([run] + [f"{w[k]:.2f}" for k in ("test_adds", "test_add_s", "heldout_adds", "heldout_add_s", "all_adds",
                                                  "all_add_s")])
