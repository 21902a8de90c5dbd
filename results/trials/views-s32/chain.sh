#!/bin/bash
# results/trials/views-s32/chain.sh 0 1 2 : per seed, the training on 4x the views at mini's 168 epoch steps
# (train_x4_168.sh; skipped when its log says it finished), then the arms mesh_k10_r1 (sil-mesh-s31/arms.sh) and
# r1 (refine-s29/arms.sh), each on the test split and the held-out renders s7-s9; one process at a time.
set -e
D=results/trials/views-s32
for S in "$@"; do
  grep -q "^trained" runs/rgb-x4m-s$S.train.log 2>/dev/null || $D/train_x4_168.sh $S >> $D/train.log 2>&1
  results/trials/sil-mesh-s31/arms.sh runs/rgb-x4m-s$S mesh_k10_r1
  results/trials/refine-s29/arms.sh runs/rgb-x4m-s$S r1
done
