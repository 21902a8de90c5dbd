#!/bin/bash
# Session 33's one training with its arms, shared by segtopk-s33, segwide-s33 and seglr-s33's chain.sh: session 30's
# RGB-only recipe with the given keys, trained into runs/TAG-sSEED, then the pipeline with one refiner round (the test
# split and the held-out renders), the masks' kinds, and 10 mask-verified hypotheses with the mesh (K10: none | test
# | all: the test split only, or with the held-out renders too).
# Usage: results/trials/segtopk-s33/recipe_arms.sh TAG SEED K10 [--set KEY=VALUE ...]   (from the repo root)
set -e
TAG=$1 s=$2 K10=$3; shift 3
R=runs/$TAG-s$s
t0=$(date +%s)
OMP_NUM_THREADS=2 .venv/bin/sphpose train --data datasets/synthetic-mini --out $R --profile mini \
  --seed $s --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5 "$@" > $R.train.log 2>&1
echo "$TAG-s$s train $(( $(date +%s) - t0 )) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
results/trials/refine-s29/arms.sh $R r1
PYTHONPATH=$PWD .venv/bin/python results/trials/sil-mesh-s31/maskkinds.py $R > $R.maskkinds.log 2>&1
case $K10 in
  test) HELDOUT=0 results/trials/sil-mesh-s31/arms.sh $R mesh_k10_r1 ;;
  all) results/trials/sil-mesh-s31/arms.sh $R mesh_k10_r1 ;;
esac
