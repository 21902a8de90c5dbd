#!/bin/bash
# Session 33: the RGB-only recipe with a wider segmentation encoder (layer3 / layer4 96 / 160 channels instead of
# 64 / 96, the pyramid 128 instead of 96), trained, then the arms of sessions 30-32 (one refiner round; 10
# mask-verified hypotheses with the mesh, the test split only unless HELDOUT_K10=1) and the masks' kinds
# (../segtopk-s33/recipe_arms.sh).
# Usage: results/trials/segwide-s33/chain.sh SEED...   (from the repo root; one training at a time)
set -e
for s in "$@"; do
  results/trials/segtopk-s33/recipe_arms.sh rgb-wide $s $([ "${HELDOUT_K10:-0}" = 1 ] && echo all || echo test) \
    --set seg.widths=16,32,96,160 --set seg.psp_channels=128
done
