"""What is wrong with the RGB-only masks: per GT instance of the test split, its class's detection (the
inference rule, one refiner round) against its GT visible mask.

    PYTHONPATH=$PWD .venv/bin/python results/trials/sil-mesh-s31/maskkinds.py RUN [DATASET [ROLE [EVERY]]]

ROLE: the split role scored (``test`` by default; ``train``: the frames the network learnt on), every EVERY-th
frame of it (1 by default).

Per object: instances, missed (no detection of its class), median recall |m ∩ g| / |g| and precision
|m ∩ g| / |m|, the shares with recall < 0.7 and precision < 0.7, and where the GT pixels the detection
leaves go (median over instances of the shares of g \\ m: in another class's detection, in the segmentation's
foreground but no detection (pieces no class was given), background by the segmentation's argmax).
"""
import sys

import numpy as np
import torch

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset, split_frames
from sphpose_cli.engine.infer import load_run
from sphpose_cli.model.instances import image_objects

torch.set_num_threads(1)
run = sys.argv[1]
name = sys.argv[2] if len(sys.argv) > 2 else "synthetic-mini"
role = sys.argv[3] if len(sys.argv) > 3 else "test"
every = int(sys.argv[4]) if len(sys.argv) > 4 else 1
ds = BopDataset(f"datasets/{name}")
loaded = load_run(run)
net, cfg, meta = loaded.model, loaded.cfg, loaded.meta
cfg.model.mask_refine_rounds = 1
net.eval()
items = PoseDataset(ds, ds.split_role(role), meta, cfg, train=False,
                    frames=split_frames(ds, ds.split_role(role))[::every])
rows = []
with torch.no_grad():
    for i in range(len(items)):
        it = items[i]
        rgb, depth, K = it["rgb"][None], it["depth"][None], it["K"][None]
        d = depth if cfg.model.use_depth else None
        seg_out = net.segment(rgb, d)
        dets = {c: m for c, m, _ in image_objects(net, seg_out, rgb, d, K)[0]}
        seg_fg = (seg_out["logits"][0].argmax(0) != 0).numpy()
        for x in it["instances"]:
            c, g = int(x["cls"]), x["mask"].numpy().astype(bool)
            if not g.any():
                continue
            m = dets.get(c)
            if m is None:
                rows.append((c, 1, np.nan, np.nan, np.nan, np.nan, np.nan))
                continue
            rest = g & ~m
            other = np.any([mm for cc, mm in dets.items() if cc != c], 0) if len(dets) > 1 else np.zeros_like(g)
            n_rest = max(rest.sum(), 1)
            rows.append((c, 0, (m & g).sum() / g.sum(), (m & g).sum() / m.sum(),
                         (rest & other).sum() / n_rest, (rest & ~other & seg_fg).sum() / n_rest,
                         (rest & ~other & ~seg_fg).sum() / n_rest))
a = np.array(rows, float)
print(f"{run} {name} {role} (every {every}): {len(a)} instances, missed {int(a[:, 1].sum())}")
print("object       n  missed  recall  precision  recall<0.7  precision<0.7  rest:other  rest:unassigned  rest:background")
for c in np.unique(a[:, 0]).astype(int):
    b = a[a[:, 0] == c]
    f = b[b[:, 1] == 0]
    print(f"{meta.names[c - 1]:11s} {len(b):3d} {int(b[:, 1].sum()):5d} {np.median(f[:, 2]):7.2f} {np.median(f[:, 3]):9.2f}"
          f" {np.mean(f[:, 2] < 0.7):10.2f} {np.mean(f[:, 3] < 0.7):13.2f} {np.median(f[:, 4]):10.2f} {np.median(f[:, 5]):15.2f}"
          f" {np.median(f[:, 6]):15.2f}")
f = a[a[:, 1] == 0]
print(f"{'ALL':11s} {len(a):3d} {int(a[:, 1].sum()):5d} {np.median(f[:, 2]):7.2f} {np.median(f[:, 3]):9.2f}"
      f" {np.mean(f[:, 2] < 0.7):10.2f} {np.mean(f[:, 3] < 0.7):13.2f} {np.median(f[:, 4]):10.2f} {np.median(f[:, 5]):15.2f}"
          f" {np.median(f[:, 6]):15.2f}")
