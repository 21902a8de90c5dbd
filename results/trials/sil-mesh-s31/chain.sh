#!/bin/bash
# results/trials/sil-mesh-s31/chain.sh 0 1 2 : the arms on runs/rgb-seg-sS, one pass at a time.
for S in "$@"; do results/trials/sil-mesh-s31/arms.sh runs/rgb-seg-s$S mesh_k10_r1 mesh_r1; done
