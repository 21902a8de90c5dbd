#!/bin/bash
# Session 33: the RGB-only recipe with hard-pixel mining in the segmentation's CE (loss.seg_topk), trained, then
# the arms of sessions 30-32 (one refiner round; 10 mask-verified hypotheses with the mesh), the masks' kinds
# (recipe_arms.sh; run in session 33 from an inline copy of it, the masks' kinds last; its arms stopped after the first).
# Usage: results/trials/segtopk-s33/chain.sh TOPK SEED...   (from the repo root; one training at a time)
set -e
K=$1; shift
for s in "$@"; do
  results/trials/segtopk-s33/recipe_arms.sh rgb-top${K#0.} $s all --set loss.seg_topk=$K
done
