#!/bin/bash
# What ran after seed 0's held-out pass of rgb-s693-s0 (mesh_k10_r1; the x4 probe's held-out pass with K = 10,
# queued behind it, was stopped to leave the cores to this training): the budget-neutral reallocation and its arms.
#   results/trials/views-s32/chain_o750.sh   (from the repo root)
set -e
results/trials/views-s32/train_realloc.sh 0 >> results/trials/views-s32/train.log 2>&1
results/trials/refine-s29/arms.sh runs/rgb-o750-s0 r1
results/trials/sil-mesh-s31/arms.sh runs/rgb-o750-s0 mesh_k10_r1
