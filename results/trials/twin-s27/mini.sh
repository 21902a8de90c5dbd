#!/bin/bash
# mini trainings, seeds 0 1 2, each followed by its inference arms on the test split and on the held-out renders
cd /work/main
export PYTHONPATH=$PWD
D=datasets/synthetic-mini
[ -d $D/test ] || { echo "render $(date +%T)"; .venv/bin/sphpose prepare synthetic --profile mini --out $D > /tmp/s27/render_mini.log 2>&1; }
source "$(dirname "$0")/arms.sh"
ORDER="base twin_noflip twin icp icp_twin"
for S in ${SEEDS:-0 1 2}; do
  R=runs/mini-s$S
  echo "== train seed $S $(date +%T)"
  /usr/bin/time -f "train s$S %e s" .venv/bin/sphpose train --data $D --out $R --profile mini --seed $S --resume > $R.train.log 2>&1
  tail -1 $R.train.log
  for a in $ORDER; do
    out=$R/test/$a; mkdir -p $out
    if [ ! -f $out/table_ycb.csv ]; then
      /usr/bin/time -f "s$S $a test infer %e s" .venv/bin/sphpose infer --run $R --data $D --split test --out $out/predictions.csv --jobs 2 ${ARMS[$a]} > $out/infer.log 2>&1
      tail -1 $out/infer.log
      .venv/bin/sphpose eval --data $D --predictions $out/predictions.csv --split test --table ycb --out $out --name "mini s$S $a" > $out/eval.log 2>&1
    fi
    grep '^ALL' $out/table_ycb.csv | cut -d, -f4-8 | sed "s/^/s$S $a test ALL: /"
    /usr/bin/time -f "s$S $a heldout %e s" .venv/bin/python scripts/heldout.py --run $R --tag $a --jobs 2 ${ARMS[$a]} > $R.heldout_$a.log 2>&1
    tail -1 $R.heldout_$a.log; grep pooled $R/heldout/$a/heldout.csv | sed "s/^/s$S $a held: /"
  done
done
echo "all done $(date +%T)"
