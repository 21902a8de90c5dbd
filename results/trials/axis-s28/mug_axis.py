"""An object's rotation errors split into the tilt of one model axis and the rest (session 28).

    .venv/bin/python results/trials/axis-s28/mug_axis.py PREDICTIONS.csv [OBJ_ID [AXIS [DATASET]]]

OBJ_ID 6 = the mini mug (default), AXIS 2 = its body axis, the model's z (default); DATASET:
datasets/synthetic-mini (default) or a held-out render (datasets/synthetic-mini-s7 ...). For each predicted
instance with a GT pose: the error ``E = R_gtᵀ R`` (model frame), its angle, and the tilt of the axis
(``acos(e · E e)``); prints the medians and the shares: within 15° in all, axis within 15°, axis right but
more than 30° off in all (turned about the axis), axis upside down (tilt > 150°).
"""
import csv
import json
import os
import sys

import numpy as np


def main(argv):
    pred_csv = argv[0]
    obj = int(argv[1]) if len(argv) > 1 else 6
    axis = int(argv[2]) if len(argv) > 2 else 2
    ds = argv[3] if len(argv) > 3 else "datasets/synthetic-mini"
    gt = {}
    for scene in sorted(os.listdir(f"{ds}/test")):
        for im, lst in json.load(open(f"{ds}/test/{scene}/scene_gt.json")).items():
            for d in lst:
                if d["obj_id"] == obj:
                    gt[(int(scene), int(im))] = np.array(d["cam_R_m2c"], float).reshape(3, 3)
    e = np.eye(3)[axis]
    out = []
    for r in csv.DictReader(open(pred_csv)):
        key = (int(r["scene_id"]), int(r["im_id"]))
        if int(r["obj_id"]) != obj or key not in gt:
            continue
        E = gt[key].T @ np.array([float(x) for x in r["R"].split()]).reshape(3, 3)
        out.append((np.degrees(np.arccos(np.clip((np.trace(E) - 1) / 2, -1, 1))),
                    np.degrees(np.arccos(np.clip(e @ E @ e, -1, 1)))))
    a = np.array(out)
    print(f"n={len(a)} total median {np.median(a[:, 0]):.0f}  tilt median {np.median(a[:, 1]):.0f}")
    print(f"total<15: {np.mean(a[:, 0] < 15):.2f}  tilt<15: {np.mean(a[:, 1] < 15):.2f}  "
          f"tilt<15 & total>30: {np.mean((a[:, 1] < 15) & (a[:, 0] > 30)):.2f}  tilt>150: {np.mean(a[:, 1] > 150):.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
