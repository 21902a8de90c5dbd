#!/bin/bash
cd /work/main
export PYTHONPATH=$PWD
MINI=$1
while ! grep -q 'train s2' runs/mini-s2.train.log 2>/dev/null; do sleep 5; done
pkill -P $MINI; kill $MINI; sleep 1; pkill -f 'sphpose infer --run runs/mini-s2'; sleep 1
rm -rf runs/mini-s2/test/base
tail -1 runs/mini-s2.train.log
D=datasets/synthetic-mini; R=runs/mini-s2; S=2
source "$(dirname "$0")/arms.sh"
for a in base icp_twin icp twin verified twin_noflip; do
  out=$R/test/$a; mkdir -p $out
  /usr/bin/time -f "s$S $a test infer %e s" .venv/bin/sphpose infer --run $R --data $D --split test --out $out/predictions.csv --jobs 2 ${ARMS[$a]} > $out/infer.log 2>&1
  tail -1 $out/infer.log
  .venv/bin/sphpose eval --data $D --predictions $out/predictions.csv --split test --table ycb --out $out --name "mini s$S $a" > $out/eval.log 2>&1
  grep '^ALL' $out/table_ycb.csv | cut -d, -f4-8 | sed "s/^/s$S $a test ALL: /"
  [ $a = verified ] && continue
  /usr/bin/time -f "s$S $a heldout %e s" .venv/bin/python scripts/heldout.py --run $R --tag $a --jobs 2 ${ARMS[$a]} > $R.heldout_$a.log 2>&1
  tail -1 $R.heldout_$a.log; grep pooled $R/heldout/$a/heldout.csv | sed "s/^/s$S $a held: /"
done
echo "arms2 done $(date +%T)"
