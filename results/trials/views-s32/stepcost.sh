#!/bin/bash
# Session 32: the cost of an object step against its segmentation frames (train.object_seg_frames) and the
# training set (synthetic-mini vs the 4x views of synthetic-mini-x4), RGB-only recipe, 100 object steps and
# 10 epoch steps, idle cores. Usage: results/trials/views-s32/stepcost.sh DATA SEGFRAMES [more --set ...]
D=$1; F=$2; shift 2
out=/tmp/stepcost-$(basename $D)-$F; rm -rf $out
t0=$(date +%s.%N)
OMP_NUM_THREADS=2 .venv/bin/sphpose train --data datasets/$D --out $out --profile mini --seed 0 \
  --set model.mask_refiner=true --set model.use_depth=false --set loss.mask_from_seg=0.5 \
  --set train.object_steps=100 --set train.object_seg_frames=$F --set train.epochs=1 --set train.max_steps=10 \
  --set train.val_every=0 "$@" > $out.log 2>&1
echo "$D seg_frames=$F $* : $(tr '\r' '\n' < $out.log | grep -a '━' | grep -a 'objects\|train ' | tail -2 | tr -s ' ' | tr '\n' ' ') all $(echo "$(date +%s.%N) - $t0" | bc) s (load $(cut -d' ' -f1-3 /proc/loadavg))"
