"""How whole the detections' masks are, per GT instance of a split, with the mask refiner's rounds 0, 1, 2, ...

    PYTHONPATH=$PWD .venv/bin/python results/trials/refine-s29/maskiou.py RUN [DATASET [ROUNDS ...]]

DATASET: a folder under datasets/ (synthetic-mini by default, its test split); ROUNDS: 0 1 2 by default.
Per instance the IoU of its class's detection (``instances.image_objects``, the network's inference rule) with
its GT visible mask (0 when missed); printed: the median, the mean, the share under 0.6, and per class the median.
"""
import sys

import numpy as np
import torch

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.infer import load_run
from sphpose_cli.model.instances import image_objects

torch.set_num_threads(2)
run = sys.argv[1]
name = sys.argv[2] if len(sys.argv) > 2 else "synthetic-mini"
rounds = [int(r) for r in sys.argv[3:]] or [0, 1, 2]
ds = BopDataset(f"datasets/{name}")
loaded = load_run(run)
net, cfg = loaded.model, loaded.cfg
net.eval()
items = PoseDataset(ds, ds.split_role("test"), loaded.meta, cfg, train=False)
rows = {r: [] for r in rounds}
with torch.no_grad():
    for i in range(len(items)):
        it = items[i]
        rgb, depth, K = it["rgb"][None], it["depth"][None], it["K"][None]
        d = depth if cfg.model.use_depth else None
        seg_out = net.segment(rgb, d)
        gts = [(int(x["cls"]), x["mask"].numpy().astype(bool)) for x in it["instances"]]
        for r in rounds:
            cfg.model.mask_refine_rounds = r
            dets = {c: m for c, m, _ in image_objects(net, seg_out, rgb, d, K)[0]}
            for c, g in gts:
                if g.any():
                    m = dets.get(c)
                    rows[r].append((c, 0.0 if m is None else (m & g).sum() / (m | g).sum()))
for r in rounds:
    a = np.array(rows[r])
    per = " ".join(f"{int(c)}:{np.median(a[a[:, 0] == c, 1]):.2f}" for c in np.unique(a[:, 0]))
    print(f"{run} {name} rounds {r}: n {len(a)} IoU median {np.median(a[:, 1]):.3f} mean {a[:, 1].mean():.3f}"
          f" <0.6 {np.mean(a[:, 1] < 0.6):.2f} | per class median {per}")
