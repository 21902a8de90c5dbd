#!/bin/bash
# Session 33: the RGB-only recipe with the segmentation (and every branch outside the object phase's) at twice the
# rate, the object branches at the recipe's: train.lr=8e-3 with train.object_phase_lr_scale=0.5 and
# train.object_lr_scale=0.5; then the pipeline with one refiner round (test split, held-out renders) and the masks'
# kinds (../segtopk-s33/recipe_arms.sh).
# Usage: results/trials/seglr-s33/chain.sh SEED...   (from the repo root; one training at a time)
set -e
for s in "$@"; do
  results/trials/segtopk-s33/recipe_arms.sh rgb-seglr $s none \
    --set train.lr=8e-3 --set train.object_phase_lr_scale=0.5 --set train.object_lr_scale=0.5
done
