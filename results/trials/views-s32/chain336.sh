#!/bin/bash
# results/trials/views-s32/chain336.sh : the 336-epoch-step training (seed 0) and its arms, one process at a time.
set -e
results/trials/views-s32/train_steps336.sh 0 >> results/trials/views-s32/train.log 2>&1
results/trials/refine-s29/arms.sh runs/rgb-s336-s0 r1
results/trials/sil-mesh-s31/arms.sh runs/rgb-s336-s0 mesh_k10_r1
