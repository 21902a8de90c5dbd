"""How well a mask alone gives the translation at mini's 160 × 120: GT visible masks and GT rotations.

    PYTHONPATH=. .venv/bin/python results/trials/rgb-s25/silbound.py RUN OUT

For every test instance with a visible mask: ``prior/``, the size prior ``fx · d / side`` on the mask's box
(the baseline head's ``z_ref``) along the box centre's ray; ``sil_prior/``, that start fitted to the mask
by ``model/silhouette.py`` under the GT rotation. Writes ``OUT/<name>/predictions.csv`` for ``sphpose eval``
(RUN gives the crop margin and the models).
"""
import sys, csv
import numpy as np, torch
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.infer import load_run
from sphpose_cli.model.silhouette import silhouette_translation
from sphpose_cli.model.crops import mask_boxes
from sphpose_cli.model.heads import reference_depth
run, out = sys.argv[1], sys.argv[2]
ds = BopDataset("datasets/synthetic-mini")
loaded = load_run(run); cfg, meta = loaded.cfg, loaded.meta
items = PoseDataset(ds, ds.split_role("test"), meta, cfg, train=False)

rows = {"sil_prior": [], "prior": []}
for i in range(len(items)):
    it = items[i]
    K = it["K"].double().numpy()
    _, sid, im = it["frame"]
    for inst in it["instances"]:
        m = inst["mask"].numpy().astype(bool)
        if m.sum() < 1: continue
        obj = int(inst["obj_id"]); R = inst["R_m2c"].double().numpy(); tg = inst["t_m2c"].double().numpy()
        diam = meta.diameters_m[obj]
        box = mask_boxes([m], cfg.model.crop_margin)[0]
        z0 = reference_depth(m, None, diam, float(box[2]), K[0, 0], cfg.model.crop_margin)
        ray = np.linalg.solve(K, np.array([box[0], box[1], 1.0]))
        t0 = ray / ray[2] * z0
        t1, _ = silhouette_translation(m, K, meta.model_points[obj], R, t0)
        for name, t in (("prior", t0), ("sil_prior", t1)):
            rows[name].append((sid, im, obj, 1.0, " ".join(map(str, R.reshape(-1))), " ".join(map(str, t * 1000)), 0.0))
import os
for name, r in rows.items():
    os.makedirs(f"{out}/{name}", exist_ok=True)
    with open(f"{out}/{name}/predictions.csv", "w", newline="") as f:
        w = csv.writer(f); w.writerow(["scene_id", "im_id", "obj_id", "score", "R", "t", "time"]); w.writerows(r)
print({k: len(v) for k, v in rows.items()})
