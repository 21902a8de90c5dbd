#!/bin/bash
# Session 32: the same minutes, spent on the epochs instead of the object phase. train_steps693.sh showed the
# RGB-only recipe underfits in epoch steps (168 -> 693: +5.3 ALL ADD-S over 784, seed 0) at ~1.8x the time;
# here half the object steps (750 of 1,500) pay for ~280 more epoch steps (450 of them: 19 epochs of 24, cut at 450),
# about the recipe's minutes on this machine (object step ~0.66 s, epoch step ~1.6 s, measured in train_steps693).
# Usage: results/trials/views-s32/train_realloc.sh SEED...
set -e
for s in "$@"; do
  t0=$(date +%s)
  OMP_NUM_THREADS=2 .venv/bin/sphpose train --data datasets/synthetic-mini --out runs/rgb-o750-s$s --profile mini \
    --seed $s --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5 \
    --set train.object_steps=750 --set train.epochs=19 --set train.max_steps=450 > runs/rgb-o750-s$s.train.log 2>&1
  echo "rgb-o750-s$s train $(( $(date +%s) - t0 )) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
done
