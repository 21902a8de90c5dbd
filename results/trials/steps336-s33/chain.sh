#!/bin/bash
# Session 33: seeds 1 and 2 of session 32's 336-epoch-step RGB-only training (views-s32/train_steps336.sh), each
# followed by the arms of sessions 30-32: one refiner round, 10 mask-verified hypotheses with the mesh.
# Usage: results/trials/steps336-s33/chain.sh SEED...   (from the repo root; one training at a time)
set -e
for s in "$@"; do
  results/trials/views-s32/train_steps336.sh $s
  results/trials/refine-s29/arms.sh runs/rgb-s336-s$s r1
  results/trials/sil-mesh-s31/arms.sh runs/rgb-s336-s$s mesh_k10_r1
done
