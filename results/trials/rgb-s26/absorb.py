"""Would absorbing small segmentation fragments into the larger component they touch keep objects whole?

    PYTHONPATH=. .venv/bin/python results/trials/rgb-s26/absorb.py RUN [FRAC ...]

Per GT instance of the mini test split, the best IoU of a single candidate component (the network's
candidates: every class's argmax components) with its GT mask, before and after a merge rule: from the
smallest up, a component under FRAC of the largest component it touches (8-connected, after a 1-pixel
dilation) joins it. Also how often a merged component spans two GT instances (> 10 % of it on another).
"""
import sys
import numpy as np, torch
from scipy import ndimage
torch.set_num_threads(1)
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.infer import load_run
from sphpose_cli.model.masks import components_from_logits


def absorb(masks, frac):
    """masks: list of (H, W) bool, disjoint -> merged list."""
    masks = [m.copy() for m in masks]
    alive = [True] * len(masks)
    changed = True
    while changed:
        changed = False
        order = sorted((k for k in range(len(masks)) if alive[k]), key=lambda k: masks[k].sum())
        for k in order:
            dil = ndimage.binary_dilation(masks[k], np.ones((3, 3), bool))
            nb = [j for j in range(len(masks)) if alive[j] and j != k and (dil & masks[j]).any()]
            if not nb:
                continue
            j = max(nb, key=lambda j: masks[j].sum())
            if masks[k].sum() < frac * masks[j].sum():
                masks[j] |= masks[k]; alive[k] = False; changed = True
                break
    return [m for m, a in zip(masks, alive) if a]


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


run = sys.argv[1]
fracs = [float(x) for x in sys.argv[2:]] or [0.1, 0.25, 0.5]
ds = BopDataset("datasets/synthetic-mini")
loaded = load_run(run); net, cfg = loaded.model, loaded.cfg; net.eval()
items = PoseDataset(ds, ds.split_role("test"), loaded.meta, cfg, train=False)
res = {f: [] for f in [0.0] + fracs}
with torch.no_grad():
    for i in range(len(items)):
        it = items[i]
        seg_out = net.segment(it["rgb"][None], it["depth"][None] if cfg.model.use_depth else None)
        comps = [m for _, m, _ in components_from_logits(seg_out["logits"], cfg.model.min_mask_px)[0]]
        gts = [(int(x["cls"]), x["mask"].numpy().astype(bool)) for x in it["instances"]]
        gts = [(c, g) for c, g in gts if g.any()]
        for f in res:
            ms = absorb(comps, f) if f > 0 else comps
            for j, (c, g) in enumerate(gts):
                others = np.zeros_like(g)
                for jj, (_, g2) in enumerate(gts):
                    if jj != j:
                        others |= g2 & ~g
                best = max(ms, key=lambda m: iou(g, m), default=None)
                if best is None:
                    res[f].append((c, 0.0, 0.0)); continue
                res[f].append((c, iou(g, best), (best & others).sum() / best.sum()))
for f, r in res.items():
    a = np.array(r, float)
    per = " ".join(f"{c}:{np.median(a[a[:, 0] == c, 1]):.2f}" for c in range(1, 7))
    print(f"frac {f:.2f}: median best IoU {np.median(a[:, 1]):.3f}, IoU < 0.6 {np.mean(a[:, 1] < 0.6):.2f}, "
          f"on another object > 10 % {np.mean(a[:, 2] > 0.1):.2f}; per class {per}")
