"""Session 22's cheaper object steps (the object CNN's stride-2 stage only for the graph's objects,
channels-last convolution weights, the ReLU's constant on the coefficients, and the SO(3)
nonlinearity on a 16 x 10 x 16 grid, ``sphere.act_grid_beta=10``) with the saved time spent on object
steps: ALL ADD-S / ADD(-S) AUC on the test split, pooled over the held-out renders s7, s8, s9, and
over all 784 instances, beside the profile's 1,000-step trainings of sessions 20-21 (README.md); then
the verified passes of both.

    PYTHONPATH=. .venv/bin/python results/trials/act-grid-s22/scores.py > results/trials/act-grid-s22/scores.csv
"""
import sys

sys.path.insert(0, "scripts")
from heldout import write_trials  # noqa: E402

H20, H21, H = "results/trials/heldout-s20", "results/trials/object-steps", "results/trials/act-grid-s22"
# (run, seed, object steps, variant, test-split table, folder holding s7, s8, s9, learning curve)
RUNS = [("ema_s0", 0, 1000, "profile (session 20)", "results/trials/readout-mean/demo_m70/table_ycb.csv",
         f"{H20}/ema_s0", f"{H21}/ema_s0/learning_curve.csv"),
        ("ema_s1", 1, 1000, "profile (session 20)", "results/trials/readout-mean/seed1_m70/table_ycb.csv",
         f"{H20}/ema_s1", f"{H21}/ema_s1/learning_curve.csv"),
        ("seed2", 2, 1000, "profile (session 20)", "results/trials/readout-mean/seed2_m70/table_ycb.csv",
         f"{H20}/seed2", f"{H21}/seed2/learning_curve.csv")]
for run, seed, steps in (("b10os1200_s0", 0, 1200), ("b10os1200_s1", 1, 1200), ("b10os1200_s2", 2, 1200),
                         ("b10os1300_s0", 0, 1300)):
    RUNS.append((run, seed, steps, f"session 22 code, sphere.act_grid_beta=10 train.object_steps={steps}",
                 f"{H}/{run}/test/table_ycb.csv", f"{H}/{run}", f"{H}/{run}/learning_curve.csv"))
# half the object phase's segmentation frames, the time spent on 1,400 object steps (seed 0; the
# training shared the cores with a test run for ~3 of its 13 minutes)
RUNS.append(("sf2os1400_s0", 0, 1400, "session 22 profile, train.object_seg_frames=2 train.object_steps=1400",
             f"{H}/sf2os1400_s0/test/table_ycb.csv", f"{H}/sf2os1400_s0", f"{H}/sf2os1400_s0/learning_curve.csv"))
# the verified pass (--set model.hypotheses=10 --set model.icp=true) of each
V20 = {"ema_s0": f"{H20}/verified/ema_s0/test/table_ycb.csv",
       "ema_s1": "results/trials/readout-mean/seed1_m70_ver/table_ycb.csv",
       "seed2": "results/trials/readout-mean/seed2_m70_ver/table_ycb.csv"}
RUNS += [(run, seed, 1000, "profile (session 20), verified", test, f"{H20}/verified/{run}", f"{H21}/{run}/learning_curve.csv")
         for (run, seed), test in zip((("ema_s0", 0), ("ema_s1", 1), ("seed2", 2)), V20.values())]
RUNS += [(f"b10os1200_s{s}", s, 1200, "session 22 code, sphere.act_grid_beta=10 train.object_steps=1200, verified",
          f"{H}/b10os1200_s{s}/verified/test/table_ycb.csv", f"{H}/b10os1200_s{s}/verified",
          f"{H}/b10os1200_s{s}/learning_curve.csv") for s in (0, 1, 2)]
write_trials(RUNS)
