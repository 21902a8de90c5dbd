"""How well a mask alone gives the translation at mini's 160 × 120: GT visible masks and GT rotations.

    PYTHONPATH=. .venv/bin/python results/trials/rgb-s25/silbound.py RUN OUT

For every test instance with a visible mask: ``prior/``, the size prior ``fx · d / side`` on the mask's box
(the baseline head's ``z_ref``) along the box centre's ray; ``sil_prior/``, that start fitted to the mask
by ``model/silhouette.py`` under the GT rotation. Writes ``OUT/<name>/predictions.csv`` for ``sphpose eval``
(RUN gives the crop margin and the models).
"""
import sys

import numpy as np

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.infer import load_run
from sphpose_cli.eval.predictions import PosePrediction, write_bop_csv
from sphpose_cli.model.crops import mask_boxes
from sphpose_cli.model.heads import reference_depth
from sphpose_cli.model.silhouette import silhouette_translation

run, out = sys.argv[1], sys.argv[2]
ds = BopDataset("datasets/synthetic-mini")
loaded = load_run(run)
cfg, meta = loaded.cfg, loaded.meta
items = PoseDataset(ds, ds.split_role("test"), meta, cfg, train=False)
preds: dict[str, list[PosePrediction]] = {"prior": [], "sil_prior": []}
for i in range(len(items)):
    it = items[i]
    K = it["K"].double().numpy()
    _, sid, im = it["frame"]
    for inst in it["instances"]:
        m = inst["mask"].numpy().astype(bool)
        if not m.any():
            continue
        obj, R = int(inst["obj_id"]), inst["R_m2c"].double().numpy()
        box = mask_boxes([m], cfg.model.crop_margin)[0]
        z0 = reference_depth(m, None, meta.diameters_m[obj], float(box[2]), K[0, 0], cfg.model.crop_margin)
        ray = np.linalg.solve(K, np.array([box[0], box[1], 1.0]))
        t0 = ray / ray[2] * z0
        t1, _ = silhouette_translation(m, K, meta.model_points[obj], R, t0)
        for name, t in (("prior", t0), ("sil_prior", t1)):
            preds[name].append(PosePrediction(int(sid), int(im), obj, 1.0, R, t))
for name, p in preds.items():
    write_bop_csv(f"{out}/{name}/predictions.csv", p)
print({k: len(v) for k, v in preds.items()})
