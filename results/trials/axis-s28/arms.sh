#!/bin/bash
# Session 28's axis-turn arms on one mini training: the test split and the held-out renders s7-s9.
#   [HELDOUT=0] results/trials/axis-s28/arms.sh runs/mini-sS ARM...   (from the repo root; ARM names below;
#   HELDOUT=0: the test split only)
set -e
RUN=$1; shift
source "$(dirname "$0")/../twin-s27/arms.sh"     # session 27's arms: base, twin_noflip, twin, icp, icp_twin, verified
AX="--set model.hypothesis_axis_turns=8"
MS="--set model.mask_shift=0.15"
ARMS[twin_ax8]="${ARMS[twin]} $AX"
ARMS[icp_twin_ax8]="${ARMS[icp_twin]} $AX"
ARMS[verified_ax8]="${ARMS[verified]} $AX"
ARMS[icp_ms15]="${ARMS[icp]} $MS"
ARMS[icp_twin_ax8_ms15]="${ARMS[icp_twin]} $AX $MS"
ARMS[verified_ms15]="${ARMS[verified]} $MS"
ARMS[base_cc]="--set model.class_challenge=true"
ARMS[verified_all]="${ARMS[verified]} $AX $MS --set model.class_challenge=true"
for arm in "$@"; do
  P=$RUN/test/$arm; mkdir -p $P
  t0=$(date +%s.%N)
  .venv/bin/sphpose infer --run $RUN --data datasets/synthetic-mini --split test --out $P/predictions.csv --jobs 2 ${ARMS[$arm]} > $P/infer.log 2>&1
  echo "s${RUN##*-s} $arm test infer $(echo "$(date +%s.%N) - $t0" | bc) s"
  .venv/bin/sphpose eval --data datasets/synthetic-mini --predictions $P/predictions.csv --split test --table ycb --out $P > $P/eval.log 2>&1
  [ "${HELDOUT:-1}" = 0 ] || PYTHONPATH=$PWD .venv/bin/python scripts/heldout.py --run $RUN --tag $arm --jobs 2 ${ARMS[$arm]} > $P/heldout.log 2>&1
done
