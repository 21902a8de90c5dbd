#!/bin/bash
# results/trials/sil-mesh-s31/chain_rgbd.sh : session 28's mask shift with the mesh's silhouette on session 27's
# RGB-D trainings (icp_ms15_mesh on seeds 0-2, verified_ms15_mesh on seeds 0 and 1, as session 28 ran them).
for S in 0 1 2; do results/trials/sil-mesh-s31/arms.sh runs/mini-s$S icp_ms15_mesh; done
for S in 0 1; do results/trials/sil-mesh-s31/arms.sh runs/mini-s$S verified_ms15_mesh; done
