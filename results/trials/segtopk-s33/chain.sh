#!/bin/bash
# Session 33: the RGB-only recipe with hard-pixel mining in the segmentation's CE (loss.seg_topk), trained, then
# the arms of sessions 30-32 (one refiner round; 10 mask-verified hypotheses with the mesh), the masks' kinds.
# Usage: results/trials/segtopk-s33/chain.sh TOPK SEED...   (from the repo root; one training at a time)
set -e
K=$1; shift
TAG=rgb-top${K#0.}
for s in "$@"; do
  R=runs/$TAG-s$s
  t0=$(date +%s)
  OMP_NUM_THREADS=2 .venv/bin/sphpose train --data datasets/synthetic-mini --out $R --profile mini \
    --seed $s --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5 \
    --set loss.seg_topk=$K > $R.train.log 2>&1
  echo "$TAG-s$s train $(( $(date +%s) - t0 )) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
  results/trials/refine-s29/arms.sh $R r1
  results/trials/sil-mesh-s31/arms.sh $R mesh_k10_r1
  PYTHONPATH=$PWD .venv/bin/python results/trials/sil-mesh-s31/maskkinds.py $R > $R.maskkinds.log 2>&1
done
