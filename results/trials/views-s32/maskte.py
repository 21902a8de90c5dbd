"""Which RGB-only translation failures the masks explain: per GT instance of the mini test split, its class's
detection (the inference rule, one refiner round) against its GT visible mask, joined with the instance's
errors from an arm's ``errors.csv`` (``sphpose eval``), and the translation errors split by mask quality.

    PYTHONPATH=$PWD .venv/bin/python results/trials/views-s32/maskte.py RUN ARM

A mask is ``good`` with recall and precision both >= 0.9, ``fair`` with both >= 0.7, else ``poor``.
"""
import csv
import sys

import numpy as np
import torch

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset, split_frames
from sphpose_cli.engine.infer import load_run
from sphpose_cli.model.instances import image_objects

torch.set_num_threads(1)
run, arm = sys.argv[1], sys.argv[2]
ds = BopDataset("datasets/synthetic-mini")
loaded = load_run(run)
net, cfg, meta = loaded.model, loaded.cfg, loaded.meta
cfg.model.mask_refine_rounds = 1
net.eval()
err = {(int(r["scene_id"]), int(r["im_id"]), int(r["obj_id"])): r
       for r in csv.DictReader(open(f"{run}/test/{arm}/errors.csv")) if r["found"] == "1"}
frames = split_frames(ds, ds.split_role("test"))
items = PoseDataset(ds, ds.split_role("test"), meta, cfg, train=False, frames=frames)
rows = []
with torch.no_grad():
    for i in range(len(items)):
        it = items[i]
        rgb, depth, K = it["rgb"][None], it["depth"][None], it["K"][None]
        d = depth if cfg.model.use_depth else None
        seg_out = net.segment(rgb, d)
        dets = {c: m for c, m, _ in image_objects(net, seg_out, rgb, d, K)[0]}
        _split, scene, im = it["frame"]
        for x in it["instances"]:
            c, g = int(x["cls"]), x["mask"].numpy().astype(bool)
            m = dets.get(c)
            e = err.get((int(scene), int(im), c))
            if m is None or e is None or not g.any():
                continue
            rows.append((c, (m & g).sum() / g.sum(), (m & g).sum() / max(m.sum(), 1), float(e["te_m"]),
                         float(e["re_deg"]), float(e["adds_m"]), g.sum()))
a = np.array(rows, float)
rec, prec, te, ad = a[:, 1], a[:, 2], a[:, 3], a[:, 5]
kinds = {"good": (rec >= .9) & (prec >= .9), "fair": (rec >= .7) & (prec >= .7) & ~((rec >= .9) & (prec >= .9))}
kinds["poor"] = ~(kinds["good"] | kinds["fair"])
print(f"{run} {arm}: {len(a)} instances joined")
print("masks  share  te_med_m  te>5cm  te>10cm  adds<2cm  adds>10cm")
for k, s in kinds.items():
    if s.any():
        print(f"{k:5s} {s.mean():6.2f} {np.median(te[s]):9.3f} {np.mean(te[s] > .05):7.2f} {np.mean(te[s] > .1):8.2f}"
              f" {np.mean(ad[s] < .02):9.2f} {np.mean(ad[s] > .1):10.2f}")
for k, s in (("poor: recall < 0.2", rec < .2), ("poor: recall 0.2-0.7", (rec >= .2) & (rec < .7)),
             ("poor: recall < 0.7", rec < .7), ("poor: precision < 0.7 (recall >= 0.7)", (prec < .7) & (rec >= .7))):
    print(f"{k}: share {s.mean():.2f}, te median {np.median(te[s]):.3f} m, te > 10 cm {np.mean(te[s] > .1):.2f}, "
          f"precision median {np.median(prec[s]):.2f}")
print(f"te > 10 cm: {int((te > .1).sum())} instances, of which poor masks {int(((te > .1) & kinds['poor']).sum())}")
