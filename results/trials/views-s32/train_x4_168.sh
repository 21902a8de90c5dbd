#!/bin/bash
# Session 32: separate the views from the epoch steps. Session 31's probe (../sil-mesh-s31/train_x4.sh) trained
# session 30's RGB-only recipe on 4x the training views and ran 693 epoch steps (the epochs scale with the frames);
# here the epochs are cut at mini's 168 steps (train.max_steps=168), so only the views differ from runs/rgb-seg-sS.
# Usage: results/trials/views-s32/train_x4_168.sh SEED...
set -e
for s in "$@"; do
  t0=$(date +%s)
  OMP_NUM_THREADS=2 .venv/bin/sphpose train --data datasets/synthetic-mini-x4 --out runs/rgb-x4m-s$s --profile mini \
    --seed $s --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5 \
    --set train.max_steps=168 > runs/rgb-x4m-s$s.train.log 2>&1
  echo "rgb-x4m-s$s train $(( $(date +%s) - t0 )) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
done
