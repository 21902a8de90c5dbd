"""Per-object median translation error of predictions CSVs, split into depth and image plane.

    PYTHONPATH=. .venv/bin/python results/trials/rgb-s25/terr.py datasets/synthetic-mini P1/predictions.csv [P2 ...]

Per object and pooled: median |Δz| (cm, and relative to the GT depth), the image-plane error at the
predicted depth (cm) and |Δt| (cm); the highest-scored prediction of each GT instance of the test split.
"""
import sys

import numpy as np

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.eval.predictions import best_per_key, read_bop_csv

ds = BopDataset(sys.argv[1])
split = ds.split_role("test")[0]
gt = {(sid, im, g.obj_id): g.t_m2c for sid in ds.scene_ids(split)
      for im, insts in ds.scene_gt(split, sid).items() for g in insts}
for path in sys.argv[2:]:
    per: dict[int, list] = {}
    for key, p in best_per_key(read_bop_csv(path)).items():
        if key in gt:
            t, g = p.t_m2c, gt[key]
            per.setdefault(key[2], []).append((abs(t[2] - g[2]), np.linalg.norm(t[:2] - g[:2] * t[2] / g[2]),
                                               np.linalg.norm(t - g), abs(t[2] - g[2]) / g[2]))
    print(path)
    rows = [(str(o), np.array(v)) for o, v in sorted(per.items())]
    for name, a in rows + [("ALL", np.concatenate([a for _, a in rows]))]:
        med = np.median(a, axis=0) * 100
        print(f"  obj {name:4s} n={len(a):3d} |dz| {med[0]:5.1f} cm ({med[3]:4.1f} %)  xy {med[1]:5.1f} cm  |dt| {med[2]:5.1f} cm")
