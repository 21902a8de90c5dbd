"""How much translation information do the anchor-frame misfits hold? Translation-only ICP steps
from the anchor over the graph's in-mask level-0 vertices (GT masks, first 40 test frames), and
those vertices' distance to the model surface at the GT pose (how well they lie on it).
    OMP_NUM_THREADS=2 .venv/bin/python results/trials/graph-lab/analytic_t.py RUN DATA
"""
import sys
from pathlib import Path
import numpy as np, torch
sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "benchmarks"))  # refine_check
from refine_check import capture_objects
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset, collate
from sphpose_cli.engine.infer import load_run
from scipy.spatial import cKDTree
torch.set_num_threads(2)
run, data = sys.argv[1], sys.argv[2]
loaded = load_run(run, overrides=["model.oracle_masks=true"])
model, cfg, meta = loaded.model, loaded.cfg, loaded.meta
ds = BopDataset(data); test = PoseDataset(ds, ds.split_role("test"), meta, cfg, train=False)
seen = capture_objects(model)
rows = []
for i in range(40):
    b = collate([test[i]])
    model.predict(b["rgb"], b["depth"], b["K"], b["instances"])
    out, objs = seen["out"], seen["objs"]
    gts = {int(g["cls"]): g for g in b["instances"][0] if g["mask"].any()}
    for j, o in enumerate(objs):
        g, ci = gts[o["cls"]], o["cls"] - 1
        oid = meta.obj_of(o["cls"])
        c = model.kp_model[ci, -1].double().numpy()
        R = out["R_coarse"][j].double().numpy(); t = out.get("field_t", out["base_t"])[j].double().numpy()
        Rg, tg = g["R_m2c"].double().numpy(), g["t_m2c"].double().numpy()
        gr = out["graphs"][j]
        x = gr.vertices_xyz[gr.in_mask]
        surf = meta.model_points[oid].astype(np.float64); tree = cKDTree(surf)
        d_gt = np.median(tree.query((x - tg) @ Rg)[0])
        errs = [np.linalg.norm(R @ c + t - (Rg @ c + tg))]
        for it in range(5):
            p = (x - t) @ R
            _, idx = tree.query(p)
            d = p - surf[idx]
            t = t + R @ np.median(d, 0)
            errs.append(np.linalg.norm(R @ c + t - (Rg @ c + tg)))
        # the same, against the surface the current pose shows the camera (no back faces)
        tv, ev = out.get("field_t", out["base_t"])[j].double().numpy(), []
        Kc = b["K"][0].double().numpy()
        for it in range(5):
            vis = (meta.visible_points(oid, R, tv, Kc, 1500, np.random.default_rng(0)).astype(np.float64) - tv) @ R
            p = (x - tv) @ R
            _, idx = cKDTree(vis).query(p)
            tv = tv + R @ np.median(p - vis[idx], 0)
            ev.append(np.linalg.norm(R @ c + tv - (Rg @ c + tg)))
        # with the GT rotation: the translation info alone
        t2 = out.get("field_t", out["base_t"])[j].double().numpy(); e2 = []
        for it in range(5):
            p = (x - t2) @ Rg
            _, idx = tree.query(p); t2 = t2 + Rg @ np.median(p - surf[idx], 0)
        e2 = np.linalg.norm(Rg @ c + t2 - (Rg @ c + tg))
        rows.append([ci, meta.symmetric[ci]] + errs + [e2] + ev + [d_gt])
r = np.array(rows, float)
print("centre err cm, median: anchor, after 1..5 median-offset steps, [GT rotation, 5 steps], [visible surface only: 1..5 steps]")
for name, s in (("ALL", slice(None)), ("sym", r[:, 1] == 1), ("asym", r[:, 1] == 0)):
    print(name, np.round(np.median(r[s, 2:-1], 0) * 100, 2))
for ci in sorted(set(r[:, 0].astype(int))):
    print(f"{meta.names[ci][:12]:12s} in-mask vertices at the GT pose: median distance to the model "
          f"{np.median(r[r[:, 0] == ci, -1]) * 1000:.1f} mm")
