#!/bin/bash
# Session 32: a middle point of the epoch-step curve: mini's 400 frames, 14 epochs of 24 = 336 steps (2x the recipe's).
# Usage: results/trials/views-s32/train_steps336.sh SEED...
set -e
for s in "$@"; do
  t0=$(date +%s)
  OMP_NUM_THREADS=2 .venv/bin/sphpose train --data datasets/synthetic-mini --out runs/rgb-s336-s$s --profile mini \
    --seed $s --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5 \
    --set train.epochs=14 > runs/rgb-s336-s$s.train.log 2>&1
  echo "rgb-s336-s$s train $(( $(date +%s) - t0 )) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
done
