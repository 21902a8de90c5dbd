#!/bin/bash
# Session 31's inference arms: the silhouette drawn from the mesh (model.silhouette_raster=mesh) on session 30's
# RGB-only trainings (and, the last two, on session 27's RGB-D trainings), the test split and (HELDOUT=1, the default) the held-out renders s7-s9.
#   [HELDOUT=0] results/trials/sil-mesh-s31/arms.sh runs/NAME ARM...   (from the repo root)
# The points' arms of the same trainings (r1, k10_r1, oracle) are refine-s29/arms.sh's, run in session 30.
set -e
RUN=$1; shift
declare -A ARMS=(
  [mesh_r1]="--set model.silhouette_raster=mesh --set model.mask_refine_rounds=1"
  [mesh_k10_r1]="--set model.silhouette_raster=mesh --set model.hypotheses=10 --set model.mask_refine_rounds=1"
  [gt_r1]="--set model.oracle_masks=true --set model.mask_refine_rounds=1"
  [gt_mesh_r1]="--set model.oracle_masks=true --set model.silhouette_raster=mesh --set model.mask_refine_rounds=1"
  [gt_k10_r1]="--set model.oracle_masks=true --set model.hypotheses=10 --set model.mask_refine_rounds=1"
  [gt_mesh_k10_r1]="--set model.oracle_masks=true --set model.silhouette_raster=mesh --set model.hypotheses=10 --set model.mask_refine_rounds=1"
  # with depth, on session 27's trainings runs/mini-sS: session 28's mask shift (axis-s28/arms.sh's icp_ms15,
  # verified_ms15) with the mesh's silhouette
  [icp_ms15_mesh]="--set model.icp=true --set model.mask_shift=0.15 --set model.silhouette_raster=mesh"
  [verified_ms15_mesh]="--set model.hypotheses=10 --set model.icp=true --set model.mask_shift=0.15 --set model.silhouette_raster=mesh"
)
for arm in "$@"; do
  P=$RUN/test/$arm; mkdir -p $P
  t0=$(date +%s.%N)
  .venv/bin/sphpose infer --run $RUN --data datasets/synthetic-mini --split test --out $P/predictions.csv --jobs 2 ${ARMS[$arm]} > $P/infer.log 2>&1
  echo "${RUN##*/} $arm test infer $(echo "$(date +%s.%N) - $t0" | bc) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
  .venv/bin/sphpose eval --data datasets/synthetic-mini --predictions $P/predictions.csv --split test --table ycb --out $P > $P/eval.log 2>&1
  grep "^| ALL |" $P/table_ycb.md
  if [ "${HELDOUT:-1}" != 0 ]; then
    t0=$(date +%s.%N)
    PYTHONPATH=$PWD .venv/bin/python scripts/heldout.py --run $RUN --tag $arm --jobs 2 ${ARMS[$arm]} > $P/heldout.log 2>&1
    echo "${RUN##*/} $arm heldout $(echo "$(date +%s.%N) - $t0" | bc) s"; grep pooled $RUN/heldout/$arm/heldout.csv
  fi
done
