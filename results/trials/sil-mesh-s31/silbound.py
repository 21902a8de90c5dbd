"""The translation a mask gives without depth, under GT masks and GT rotations: points vs mesh silhouettes.

    PYTHONPATH=. .venv/bin/python results/trials/sil-mesh-s31/silbound.py RUN OUT [DATA] [SPLIT]

For every test instance with a visible mask, the size prior's start (``fx · d / side`` along the mask box
centre's ray, session 25's ``rgb-s25/silbound.py``) fitted to the GT visible mask by ``model/silhouette.py``
under the GT rotation, four ways: ``pts_nofg`` (session 25's bound: the model's surface points, closed; no
foreground), ``pts_fg`` (the frame's other GT masks as the foreground, possible occluders), ``mesh_nofg`` /
``mesh_fg`` (the mesh's silhouette by the pixel-centre rule). Writes ``OUT/<name>/predictions.csv`` for
``sphpose eval`` and prints the seconds each fit took.
"""
import sys
import time

import numpy as np

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.infer import load_run
from sphpose_cli.eval.predictions import PosePrediction, write_bop_csv
from sphpose_cli.model.crops import mask_boxes
from sphpose_cli.model.heads import reference_depth
from sphpose_cli.model.silhouette import silhouette_translation

run, out = sys.argv[1], sys.argv[2]
data = sys.argv[3] if len(sys.argv) > 3 else "datasets/synthetic-mini"
split = sys.argv[4] if len(sys.argv) > 4 else "test"
ds = BopDataset(data)
loaded = load_run(run)
cfg, meta = loaded.cfg, loaded.meta
items = PoseDataset(ds, ds.split_role(split), meta, cfg, train=False)
names = ("pts_nofg", "pts_fg", "mesh_nofg", "mesh_fg")
preds: dict[str, list[PosePrediction]] = {k: [] for k in names}
secs = dict.fromkeys(names, 0.0)
for i in range(len(items)):
    it = items[i]
    K = it["K"].double().numpy()
    _, sid, im = it["frame"]
    masks = [inst["mask"].numpy().astype(bool) for inst in it["instances"]]
    fg = np.any(masks, 0) if masks else None
    for inst, m in zip(it["instances"], masks):
        if not m.any():
            continue
        obj, R = int(inst["obj_id"]), inst["R_m2c"].double().numpy()
        mesh = ds.model(obj)
        box = mask_boxes([m], cfg.model.crop_margin)[0]
        z0 = reference_depth(m, None, meta.diameters_m[obj], float(box[2]), K[0, 0], cfg.model.crop_margin)
        ray = np.linalg.solve(K, np.array([box[0], box[1], 1.0]))
        t0 = ray / ray[2] * z0
        for name in names:
            kw = {"faces": mesh.faces} if name.startswith("mesh") else {}
            pts = mesh.vertices if name.startswith("mesh") else meta.model_points[obj]
            c = time.perf_counter()
            t1, _ = silhouette_translation(m, K, pts, R, t0, fg=fg if name.endswith("_fg") else None, **kw)
            secs[name] += time.perf_counter() - c
            preds[name].append(PosePrediction(int(sid), int(im), obj, 1.0, R, t1))
for name, p in preds.items():
    write_bop_csv(f"{out}/{name}/predictions.csv", p)
print({k: (len(v), round(secs[k], 2)) for k, v in preds.items()})
