#!/bin/bash
# the demo's verified pass (10 hypotheses + ICP) of runs/mini-sS, test split and held-out renders
cd /work/main
export PYTHONPATH=$PWD
D=datasets/synthetic-mini
for S in "$@"; do
  R=runs/mini-s$S; a=verified; out=$R/test/$a; mkdir -p $out
  if [ ! -f $out/table_ycb.csv ]; then
    /usr/bin/time -f "s$S $a test infer %e s" .venv/bin/sphpose infer --run $R --data $D --split test --out $out/predictions.csv --jobs 2 --set model.hypotheses=10 --set model.icp=true > $out/infer.log 2>&1
    tail -1 $out/infer.log
    .venv/bin/sphpose eval --data $D --predictions $out/predictions.csv --split test --table ycb --out $out --name "mini s$S $a" > $out/eval.log 2>&1
  fi
  grep '^ALL' $out/table_ycb.csv | cut -d, -f4-8 | sed "s/^/s$S $a test ALL: /"
  /usr/bin/time -f "s$S $a heldout %e s" .venv/bin/python scripts/heldout.py --run $R --tag $a --jobs 2 --set model.hypotheses=10 --set model.icp=true > $R.heldout_$a.log 2>&1
  tail -1 $R.heldout_$a.log; grep pooled $R/heldout/$a/heldout.csv | sed "s/^/s$S $a held: /"
done
echo "verified done $(date +%T)"
