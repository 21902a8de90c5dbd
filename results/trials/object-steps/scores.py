"""The pipeline (and two verified passes) of the object-phase learning curve (500 / 1,000 / 2,000 object steps, 7 epochs after)
and of a cheaper 2,000-step arm: ALL ADD-S / ADD(-S) AUC on the test split, pooled over the
held-out renders s7, s8, s9, and over all 784 instances, with each run's validation (README.md).
The 1,000-step rows are the profile's trainings, scored in session 20 (``../heldout-s20/``).

    PYTHONPATH=. .venv/bin/python results/trials/object-steps/scores.py > results/trials/object-steps/scores.csv
"""
import sys

sys.path.insert(0, "scripts")
from heldout import write_trials  # noqa: E402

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
RUNS += [("ema_s0", 0, 1000, "profile, verified", "results/trials/heldout-s20/verified/ema_s0/test/table_ycb.csv", f"{H20}/verified/ema_s0",
          f"{H}/ema_s0/learning_curve.csv"),
         ("os2000_s0", 0, 2000, "train.object_steps=2000, verified", f"{H}/os2000_s0/verified/test/table_ycb.csv",
          f"{H}/os2000_s0/verified", f"{H}/os2000_s0/learning_curve.csv")]
write_trials(RUNS)
