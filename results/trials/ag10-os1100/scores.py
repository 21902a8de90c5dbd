"""Both passes of the act_grid 10 / 1,100-step trainings beside the profile's three seeds: ALL ADD-S /
ADD(-S) AUC on the test split, pooled over the held-out renders s7, s8, s9, and over all 784
instances (README.md). The profile's rows are session 20's folders (``../heldout-s20/``).

    PYTHONPATH=. .venv/bin/python results/trials/ag10-os1100/scores.py > results/trials/ag10-os1100/scores.csv
"""
import csv
import sys
from pathlib import Path

sys.path.insert(0, "scripts")
from heldout import with_test_split  # noqa: E402

H20 = "results/trials/heldout-s20"
H = "results/trials/ag10-os1100"
# (run, seed, variant, pass, test-split folder or table, held-out folder holding s7, s8, s9)
RUNS = [("ema_s0", 0, "profile", "pipeline", "results/trials/readout-mean/demo_m70/table_ycb.csv", f"{H20}/ema_s0"),
        ("ema_s1", 1, "profile", "pipeline", "results/trials/readout-mean/seed1_m70/table_ycb.csv", f"{H20}/ema_s1"),
        ("seed2", 2, "profile", "pipeline", "results/trials/readout-mean/seed2_m70/table_ycb.csv", f"{H20}/seed2"),
        ("ema_s0", 0, "profile", "verified", "results/trials/heldout-s20/verified/ema_s0/test/table_ycb.csv", f"{H20}/verified/ema_s0"),
        ("ema_s1", 1, "profile", "verified", "results/trials/readout-mean/seed1_m70_ver/table_ycb.csv",
         f"{H20}/verified/ema_s1"),
        ("seed2", 2, "profile", "verified", "results/trials/readout-mean/seed2_m70_ver/table_ycb.csv",
         f"{H20}/verified/seed2")]
for s in (0, 1, 2):
    for p, tag in (("pipeline", "default"), ("verified", "verified")):
        RUNS.append((f"ag10os1100_s{s}", s, "sphere.act_grid=10 train.object_steps=1100", p,
                     f"{H}/ag10os1100_s{s}/{tag}/test/table_ycb.csv", f"{H}/ag10os1100_s{s}/{tag}"))
out = csv.writer(sys.stdout)
KEYS = ("test_n", "test_adds", "test_add_s", "heldout_n", "heldout_adds", "heldout_add_s", "all_n", "all_adds", "all_add_s")
out.writerow(["run", "seed", "variant", "pass", *KEYS])
for run, seed, variant, pss, test, held in RUNS:
    w = with_test_split(Path(test), Path(held))
    out.writerow([run, seed, variant, pss] + [w[k] if k.endswith("_n") else f"{w[k]:.2f}" for k in KEYS])
