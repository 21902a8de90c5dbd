#!/bin/bash
# Session 30's trial, one job at a time (from the repo root): per seed, the RGB-only training with the refiner fed
# the segmentation's own candidates half the time, then its default inference (rounds 2) on the test split and the
# held-out renders, then the masks' IoU.   results/trials/seg-inputs-s30/chain.sh SEED...
set -e
D=results/trials/seg-inputs-s30
for s in "$@"; do
  [ -f runs/rgb-seg-s$s/checkpoints/latest.pt ] && grep -q "^trained" runs/rgb-seg-s$s.train.log 2>/dev/null || \
    $D/train.sh rgb-seg-s$s $s --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5
  results/trials/refine-s29/arms.sh runs/rgb-seg-s$s r2
  echo "\$ PYTHONPATH=\$PWD .venv/bin/python results/trials/refine-s29/maskiou.py runs/rgb-seg-s$s synthetic-mini 2" >> $D/maskiou.log
  PYTHONPATH=$PWD .venv/bin/python results/trials/refine-s29/maskiou.py runs/rgb-seg-s$s synthetic-mini 2 >> $D/maskiou.log
done
