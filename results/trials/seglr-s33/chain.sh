#!/bin/bash
# Session 33: the RGB-only recipe with the segmentation (and every branch outside the object phase's) at twice the
# rate, the object branches at the recipe's: train.lr=8e-3 with train.object_phase_lr_scale=0.5 and
# train.object_lr_scale=0.5; then the pipeline with one refiner round (test split, held-out renders) and the masks' kinds.
# Usage: results/trials/seglr-s33/chain.sh SEED...   (from the repo root; one training at a time)
set -e
for s in "$@"; do
  R=runs/rgb-seglr-s$s
  t0=$(date +%s)
  OMP_NUM_THREADS=2 .venv/bin/sphpose train --data datasets/synthetic-mini --out $R --profile mini \
    --seed $s --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5 \
    --set train.lr=8e-3 --set train.object_phase_lr_scale=0.5 --set train.object_lr_scale=0.5 > $R.train.log 2>&1
  echo "rgb-seglr-s$s train $(( $(date +%s) - t0 )) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
  results/trials/refine-s29/arms.sh $R r1
  PYTHONPATH=$PWD .venv/bin/python results/trials/sil-mesh-s31/maskkinds.py $R > $R.maskkinds.log 2>&1
done
