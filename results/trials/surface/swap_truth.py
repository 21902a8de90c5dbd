"""How much of a pipeline's score its rotation or its translation holds back: the predictions with
the GT translation (``t``) or the GT rotation (``R``) put in, the other kept, written as a BOP CSV.

    PYTHONPATH=. .venv/bin/python results/trials/surface/swap_truth.py PRED.csv OUT.csv t|R [DATA]
    .venv/bin/sphpose eval --data DATA --predictions OUT.csv --split test --table ycb --out DIR

Session 14, the demo's training with ``model.t_align=surface``: the true translation 82.2 / 65.0, the
true rotation 79.2 / 72.7 ALL ADD-S / ADD(-S) AUC (the pipeline itself 76.8 / 60.6). Rows the GT has
no instance for (a class not in the frame) are kept as predicted.
"""
import csv
import sys
from pathlib import Path

import numpy as np

from sphpose_cli.data.bop import BopDataset


def main(pred: str, out: str, what: str, data: str = "datasets/synthetic-mini") -> None:
    ds = BopDataset(data)
    rows = list(csv.DictReader(open(pred)))
    gts = {}
    for sc in sorted({int(r["scene_id"]) for r in rows}):
        for im, lst in ds.scene_gt("test", sc).items():
            for g in lst:
                gts[(sc, int(im), g.obj_id)] = g
    for r in rows:
        g = gts.get((int(r["scene_id"]), int(r["im_id"]), int(r["obj_id"])))
        if g is None:
            continue
        if what == "t":                                     # BOP CSV: millimetres
            r["t"] = " ".join(repr(float(x)) for x in np.asarray(g.t_m2c) * 1000.0)
        elif what == "R":
            r["R"] = " ".join(repr(float(x)) for x in np.asarray(g.R_m2c).ravel())
        else:
            raise SystemExit(f"what must be t or R, not {what!r}")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main(*sys.argv[1:])
