#!/bin/bash
# Session 29's trainings (from the repo root): one at a time on the 2 cores.
#   results/trials/refine-s29/train.sh NAME SEED [--set K=V ...]   -> runs/NAME, runs/NAME.train.log
set -e
NAME=$1; SEED=$2; shift 2
t0=$(date +%s)
.venv/bin/sphpose train --data datasets/synthetic-mini --out runs/$NAME --profile mini --seed $SEED "$@" > runs/$NAME.train.log 2>&1
echo "$NAME seed $SEED: $(( $(date +%s) - t0 )) s ($*)"
