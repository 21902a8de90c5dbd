#!/bin/bash
# Session 30's trainings (as session 29's) (from the repo root): one at a time on the 2 cores.
#   results/trials/seg-inputs-s30/train.sh NAME SEED [--set K=V ...]   -> runs/NAME, runs/NAME.train.log
set -e
NAME=$1; SEED=$2; shift 2
t0=$(date +%s)
.venv/bin/sphpose train --data datasets/synthetic-mini --out runs/$NAME --profile mini --seed $SEED "$@" > runs/$NAME.train.log 2>&1
echo "$NAME seed $SEED: $(( $(date +%s) - t0 )) s ($*)"
