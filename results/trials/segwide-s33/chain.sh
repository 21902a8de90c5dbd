#!/bin/bash
# Session 33: the RGB-only recipe with a wider segmentation encoder (layer3 / layer4 96 / 160 channels instead of
# 64 / 96, the pyramid 128 instead of 96), trained, then the arms of sessions 30-32 (one refiner round; 10
# mask-verified hypotheses with the mesh, the test split only unless HELDOUT_K10=1) and the masks' kinds.
# Usage: results/trials/segwide-s33/chain.sh SEED...   (from the repo root; one training at a time)
set -e
for s in "$@"; do
  R=runs/rgb-wide-s$s
  t0=$(date +%s)
  OMP_NUM_THREADS=2 .venv/bin/sphpose train --data datasets/synthetic-mini --out $R --profile mini \
    --seed $s --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5 \
    --set seg.widths=16,32,96,160 --set seg.psp_channels=128 > $R.train.log 2>&1
  echo "rgb-wide-s$s train $(( $(date +%s) - t0 )) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
  results/trials/refine-s29/arms.sh $R r1
  PYTHONPATH=$PWD .venv/bin/python results/trials/sil-mesh-s31/maskkinds.py $R > $R.maskkinds.log 2>&1
  HELDOUT=${HELDOUT_K10:-0} results/trials/sil-mesh-s31/arms.sh $R mesh_k10_r1
done
