"""The pipeline (and two verified passes) of the object-phase learning curve (500 / 1,000 / 2,000 object steps, 7 epochs after)
and of a cheaper 2,000-step arm: ALL ADD-S / ADD(-S) AUC on the test split, pooled over the
held-out renders s7, s8, s9, and over all 784 instances, with each run's validation (README.md).
The 1,000-step rows are the profile's trainings, scored in session 20 (``../heldout-s20/``).

    PYTHONPATH=. .venv/bin/python results/trials/object-steps/scores.py > results/trials/object-steps/scores.csv
"""
import csv
import sys
from pathlib import Path

sys.path.insert(0, "scripts")
from heldout import with_test_split  # noqa: E402

H20 = "results/trials/heldout-s20"
H = "results/trials/object-steps"
# (run, seed, object steps, variant, test-split table, folder holding s7, s8, s9, learning curve)
RUNS = [("ema_s0", 0, 1000, "profile", "results/trials/readout-mean/demo_m70/table_ycb.csv", f"{H20}/ema_s0",
         f"{H}/ema_s0/learning_curve.csv"),
        ("ema_s1", 1, 1000, "profile", "results/trials/readout-mean/seed1_m70/table_ycb.csv", f"{H20}/ema_s1",
         f"{H}/ema_s1/learning_curve.csv"),
        ("seed2", 2, 1000, "profile", "results/trials/readout-mean/seed2_m70/table_ycb.csv", f"{H20}/seed2",
         f"{H}/seed2/learning_curve.csv")]
for run, seed, steps, variant in (("os500_s0", 0, 500, "train.object_steps=500"),
                                  ("os2000_s0", 0, 2000, "train.object_steps=2000"),
                                  ("os2000_s1", 1, 2000, "train.object_steps=2000"),
                                  ("os2000_s2", 2, 2000, "train.object_steps=2000"),
                                  ("os2000b32sf2_s0", 0, 2000, "train.object_steps=2000 model.max_train_instances=32 "
                                                               "train.object_seg_frames=2")):
    RUNS.append((run, seed, steps, variant, f"{H}/{run}/test/table_ycb.csv", f"{H}/{run}", f"{H}/{run}/learning_curve.csv"))
# the verified pass (--set model.hypotheses=10 --set model.icp=true) of seed 0's 1,000 and 2,000 steps
RUNS += [("ema_s0", 0, 1000, "profile, verified", "results/demo/verified/table_ycb.csv", f"{H20}/verified/ema_s0",
          f"{H}/ema_s0/learning_curve.csv"),
         ("os2000_s0", 0, 2000, "train.object_steps=2000, verified", f"{H}/os2000_s0/verified/test/table_ycb.csv",
          f"{H}/os2000_s0/verified", f"{H}/os2000_s0/learning_curve.csv")]
out = csv.writer(sys.stdout)
KEYS = ("test_adds", "test_add_s", "heldout_adds", "heldout_add_s", "all_n", "all_adds", "all_add_s")
out.writerow(["run", "seed", "object_steps", "variant", "train_min", "val_adds", "val_add_s", "val_rot_coarse_deg", *KEYS])
for run, seed, steps, variant, test, held, curve in RUNS:
    if not Path(f"{held}/s9/errors.csv").exists():
        continue
    w = with_test_split(Path(test), Path(held))
    v = list(csv.DictReader(open(curve)))[-1] if Path(curve).exists() else {}
    val = [f"{float(v[k]):.2f}" if k in v else "" for k in ("train_min", "val_adds_auc", "val_add_s_auc",
                                                            "rot_coarse_med_deg")]
    out.writerow([run, seed, steps, variant, *val] + [w[k] if k.endswith("_n") else f"{w[k]:.2f}" for k in KEYS])
