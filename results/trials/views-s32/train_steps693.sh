#!/bin/bash
# Session 32: the other corner of views x epoch steps. Session 31's probe (rgb-x4-s0) had 4x the views AND 693
# epoch steps; train_x4_168.sh (rgb-x4m-sS) 4x the views at mini's 168 steps; this one mini's 400 frames at the
# probe's 693 epoch steps (29 epochs of 24 steps, cut at 693: train.max_steps, the LR schedule spanning them).
# Usage: results/trials/views-s32/train_steps693.sh SEED...
set -e
for s in "$@"; do
  t0=$(date +%s)
  OMP_NUM_THREADS=2 .venv/bin/sphpose train --data datasets/synthetic-mini --out runs/rgb-s693-s$s --profile mini \
    --seed $s --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5 \
    --set train.epochs=29 --set train.max_steps=693 > runs/rgb-s693-s$s.train.log 2>&1
  echo "rgb-s693-s$s train $(( $(date +%s) - t0 )) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
done
