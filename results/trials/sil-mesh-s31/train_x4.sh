#!/bin/bash
# The probe of session 31: session 30's RGB-only recipe (rgb-seg-s0) on 4x the training views at the same steps.
# datasets/synthetic-mini-x4: synthetic-mini's models and test split, train_pbr = the 8 scenes of synthetic-mini
# and of `sphpose prepare synthetic --profile mini --seed S --out datasets/synthetic-mini-sS` for S = 10, 11, 12
# (symlinked, renumbered 1-32; 1,600 frames), built by hand (the commands in README.md).
set -e
t0=$(date +%s)
OMP_NUM_THREADS=2 .venv/bin/sphpose train --data datasets/synthetic-mini-x4 --out runs/rgb-x4-s0 --profile mini --seed 0 \
  --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5 > runs/rgb-x4-s0.train.log 2>&1
echo "rgb-x4-s0 train $(( $(date +%s) - t0 )) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
