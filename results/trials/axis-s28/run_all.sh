#!/bin/bash
# What session 28 ran, in order, on session 27's trainings runs/mini-s{0,1,2} (results/trials/twin-s27/mini.sh).
# Seed 0's arms (twin_ax8 icp_twin_ax8 verified_ax8 icp_ms15 icp_twin_ax8_ms15 verified_ms15) were run first by
# hand with the same commands as arms.sh; the rest by this script. Then summary.py.
cd "$(dirname "$0")/../../.."
T=results/trials/axis-s28
$T/arms.sh runs/mini-s1 twin_ax8 icp_twin_ax8 verified_ax8 >> $T/arms_s1.log 2>&1
$T/arms.sh runs/mini-s2 twin_ax8 icp_twin_ax8 >> $T/arms_s2.log 2>&1
HELDOUT=0 $T/arms.sh runs/mini-s2 verified_ax8 >> $T/arms_s2.log 2>&1
for S in 1 2; do $T/arms.sh runs/mini-s$S icp_ms15 icp_twin_ax8_ms15 >> $T/arms_ms_s$S.log 2>&1; done
$T/arms.sh runs/mini-s1 verified_ms15 >> $T/arms_ms_s1.log 2>&1
# the class challenge (run by hand for each seed, the same commands): the paper's pipeline with the key
for S in 0 1 2; do $T/arms.sh runs/mini-s$S base_cc >> $T/arms_cc.log 2>&1; done
for S in 0 1; do $T/arms.sh runs/mini-s$S verified_all >> $T/arms_all.log 2>&1; done
PYTHONPATH=$PWD .venv/bin/python $T/summary.py runs/mini-s{0,1,2} $T/*.log results/trials/twin-s27/*.log > $T/summary.csv
