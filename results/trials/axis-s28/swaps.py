"""Frames where two detections of different classes sit on one object (session 28): the red foam brick (2) and the
red mug (6) of the held-out renders s7-s9, each detection matched to its nearest GT object by translation.

    .venv/bin/python results/trials/axis-s28/swaps.py runs/mini-s0/heldout/ARM [A B]

Prints per frame the objects A and B's detections land on (``2->6``: the brick's detection on the mug) and the GT
visible fractions of both; then the count.
"""
import csv
import json
import sys

import numpy as np


def main(argv):
    arm = argv[0]
    a, b = (int(argv[1]), int(argv[2])) if len(argv) > 2 else (2, 6)
    total = 0
    for s in (7, 8, 9):
        ds = f"datasets/synthetic-mini-s{s}"
        gt, vis = {}, {}
        for sc in ("000001", "000002"):
            info = json.load(open(f"{ds}/test/{sc}/scene_gt_info.json"))
            for im, lst in json.load(open(f"{ds}/test/{sc}/scene_gt.json")).items():
                k = (int(sc), int(im))
                gt[k] = [(d["obj_id"], np.array(d["cam_t_m2c"]) / 1000) for d in lst]
                vis[k] = {d["obj_id"]: i["visib_fract"] for d, i in zip(lst, info[im])}
        pred = {(int(r["scene_id"]), int(r["im_id"]), int(r["obj_id"])): np.array([float(x) for x in r["t"].split()]) / 1000
                for r in csv.DictReader(open(f"{arm}/s{s}/predictions.csv"))}
        for k, lst in gt.items():
            if a not in vis[k] or b not in vis[k]:
                continue
            lands = {}
            for o in (a, b):
                if k + (o,) in pred:
                    d = {g: np.linalg.norm(pred[k + (o,)] - tg) for g, tg in lst}
                    lands[o] = min(d, key=d.get)
            if any(o != g for o, g in lands.items()):
                total += 1
                print(s, k, [f"{o}->{g}" for o, g in lands.items()], "visib", {o: round(vis[k][o], 2) for o in (a, b)})
    print("frames with a detection on another object:", total)


if __name__ == "__main__":
    main(sys.argv[1:])
