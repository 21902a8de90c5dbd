"""Session 23's 48² zoom-in crops (``model.zoom_size=48``) with the saved time spent on 1,500 object
steps, beside session 22's profile (64² crops, 1,200 steps; ``../act-grid-s22/``): ALL ADD-S / ADD(-S)
AUC on the test split, pooled over the held-out renders s7, s8, s9, and over all 784 instances; then
the verified passes.

    PYTHONPATH=. .venv/bin/python results/trials/zoom48-s23/scores.py > results/trials/zoom48-s23/scores.csv
"""
import sys
from pathlib import Path

sys.path.insert(0, "scripts")
from heldout import write_trials  # noqa: E402

H22, H = "results/trials/act-grid-s22", "results/trials/zoom48-s23"
B22 = "session 22 profile (64² crops, 1,200 object steps)"
Z48 = "model.zoom_size=48 train.object_steps=1500"
# (run, seed, object steps, variant, test-split table, folder holding s7, s8, s9, learning curve)
RUNS = [(f"b10os1200_s{s}", s, 1200, B22, f"{H22}/b10os1200_s{s}/test/table_ycb.csv", f"{H22}/b10os1200_s{s}",
         f"{H22}/b10os1200_s{s}/learning_curve.csv") for s in (0, 1, 2)]
RUNS += [(f"z48os1500_s{s}", s, 1500, Z48, f"{H}/z48os1500_s{s}/test/table_ycb.csv", f"{H}/z48os1500_s{s}",
          f"{H}/z48os1500_s{s}/learning_curve.csv") for s in (0, 1, 2) if Path(f"{H}/z48os1500_s{s}").is_dir()]
# one head of an S2 and one SO(3) correlation (image2sphere's depth; the profile's four SO(3) layers) with
# the time spent on 1,750 object steps, and the profile without depth
for s, run, steps, variant in ((0, "so3c81_os1750_s0", 1750, "sphere.so3_channels=8,1 train.object_steps=1750"),
                               (1, "so3c81_os1750_s1", 1750, "sphere.so3_channels=8,1 train.object_steps=1750"),
                               (0, "rgb_z48_s0", 1500, "session 23 profile, model.use_depth=false")):
    RUNS.append((run, s, steps, variant, f"{H}/{run}/test/table_ycb.csv", f"{H}/{run}",
                 f"{H}/{run}/learning_curve.csv"))
# the verified pass (--set model.hypotheses=K --set model.icp=true; K = 10, the demo's, in verified/,
# K = 8 in verified_k8/) and the pipeline with the coarse rotation's readout radius at 50 or 90 degrees
# (rm50/, rm90/; the profile's 70) of each that has one
for run, seed, steps, variant, _, held, curve in list(RUNS):
    for sub, what in (("verified", "verified (K = 10)"), ("verified_k8", "verified (K = 8)"),
                      ("rm50", "sphere.readout_mean_deg=50"), ("rm90", "sphere.readout_mean_deg=90")):
        if Path(f"{held}/{sub}/heldout.csv").is_file():
            RUNS.append((run, seed, steps, f"{variant}, {what}", f"{held}/{sub}/test/table_ycb.csv",
                         f"{held}/{sub}", curve))
write_trials(RUNS)
