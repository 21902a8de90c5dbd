#!/bin/bash
# Session 29's inference arms on one mini training: the test split and (HELDOUT=1, the default) the held-out
# renders s7-s9.   [HELDOUT=0] results/trials/refine-s29/arms.sh runs/NAME ARM...   (from the repo root)
set -e
RUN=$1; shift
declare -A ARMS=(
  [oracle]="--set model.oracle_masks=true"
  [r0]="--set model.mask_refine_rounds=0"
  [r1]="--set model.mask_refine_rounds=1"
  [r2]=""
  [r3]="--set model.mask_refine_rounds=3"
  [k10_r0]="--set model.hypotheses=10 --set model.mask_refine_rounds=0"
  [k10_r2]="--set model.hypotheses=10"
  [icp_r0]="--set model.icp=true --set model.mask_refine_rounds=0"
  [icp_r2]="--set model.icp=true"
  [verified_r0]="--set model.hypotheses=10 --set model.icp=true --set model.mask_refine_rounds=0"
  [verified_r2]="--set model.hypotheses=10 --set model.icp=true"
  # session 30 (seg-inputs-s30): one round with the other keys
  [k10_r1]="--set model.hypotheses=10 --set model.mask_refine_rounds=1"
  [icp_r1]="--set model.icp=true --set model.mask_refine_rounds=1"
  [verified_r1]="--set model.hypotheses=10 --set model.icp=true --set model.mask_refine_rounds=1"
)
for arm in "$@"; do
  P=$RUN/test/$arm; mkdir -p $P
  t0=$(date +%s.%N)
  .venv/bin/sphpose infer --run $RUN --data datasets/synthetic-mini --split test --out $P/predictions.csv --jobs 2 ${ARMS[$arm]} > $P/infer.log 2>&1
  echo "${RUN##*/} $arm test infer $(echo "$(date +%s.%N) - $t0" | bc) s"
  .venv/bin/sphpose eval --data datasets/synthetic-mini --predictions $P/predictions.csv --split test --table ycb --out $P > $P/eval.log 2>&1
  grep "^| ALL" $P/table_ycb.md
  [ "${HELDOUT:-1}" = 0 ] || PYTHONPATH=$PWD .venv/bin/python scripts/heldout.py --run $RUN --tag $arm --jobs 2 ${ARMS[$arm]} > $P/heldout.log 2>&1
done
