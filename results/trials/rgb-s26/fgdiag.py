"""How whole the RGB-only run's objects are in the foreground, per GT instance of the mini test split.

    PYTHONPATH=. .venv/bin/python results/trials/rgb-s26/fgdiag.py RUN

Per instance, IoU with the GT mask of: the detection (the network's inference rule), the union of the
class components that lie mostly inside the GT mask (any class: what a merge of label-swapped fragments
could reach at best), and the foreground's (argmax != background) connected component that overlaps it
most, with the share of that component lying on other GT instances (a merge of two touching objects).
"""
import sys
import numpy as np, torch
from scipy import ndimage
torch.set_num_threads(1)
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.infer import load_run
from sphpose_cli.model.instances import image_objects
from sphpose_cli.model.masks import components_from_logits


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


run = sys.argv[1]
ds = BopDataset("datasets/synthetic-mini")
loaded = load_run(run); net, cfg = loaded.model, loaded.cfg; net.eval()
items = PoseDataset(ds, ds.split_role("test"), loaded.meta, cfg, train=False)
rows = []
frags = []
with torch.no_grad():
    for i in range(len(items)):
        it = items[i]
        rgb, depth, K = it["rgb"][None], it["depth"][None], it["K"][None]
        d = depth if cfg.model.use_depth else None
        seg_out = net.segment(rgb, d)
        label = seg_out["logits"].argmax(1)[0].numpy()
        comps = components_from_logits(seg_out["logits"], cfg.model.min_mask_px)[0]
        dets = {c: m for c, m, _ in image_objects(net, seg_out, rgb, d, K)[0]}
        fg, _ = ndimage.label(label > 0)
        if comps:
            pc = net.class_probs([dict(b=0, cls=c, mask=m) for c, m, _ in comps], rgb, None, K)
        for k, (c, m, _) in enumerate(comps):
            for cg, g in ((int(x["cls"]), x["mask"].numpy().astype(bool)) for x in it["instances"]):
                if (m & g).sum() > 0.5 * m.sum():
                    frags.append((cg, c == cg, pc[k].argmax() + 1 == cg, m.sum() / max(g.sum(), 1)))
        gts = [(int(x["cls"]), x["mask"].numpy().astype(bool)) for x in it["instances"]]
        for j, (c, gt) in enumerate(gts):
            if not gt.any():
                continue
            others = np.zeros_like(gt)
            for jj, (_, g2) in enumerate(gts):
                if jj != j:
                    others |= g2 & ~gt
            pm = dets.get(c)
            det = iou(gt, pm) if pm is not None else 0.0
            union = np.zeros_like(gt)
            for _, m, _ in comps:
                if (m & gt).sum() > 0.5 * m.sum():
                    union |= m
            ids = np.bincount(fg[gt], minlength=fg.max() + 1); ids[0] = 0
            if ids.max() > 0:
                comp = fg == ids.argmax()
                fgi, other = iou(gt, comp), (comp & others).sum() / comp.sum()
            else:
                fgi, other = 0.0, 0.0
            n_frag = sum((m & gt).sum() > 0.5 * m.sum() for _, m, _ in comps)
            rows.append((c, det, iou(gt, union), fgi, other, n_frag))
a = np.array(rows, float)
print(run, len(a), "median IoU: detection %.3f, union of inside components %.3f, fg component %.3f" %
      tuple(np.median(a[:, k]) for k in (1, 2, 3)))
print("fg component on other objects > 10 %%: %.2f; instances in >= 2 components: %.2f" %
      (np.mean(a[:, 4] > 0.1), np.mean(a[:, 5] >= 2)))
print("detection IoU < 0.6: %.2f -> union %.2f, fg (clean, <10 %% others) %.2f" %
      (np.mean(a[:, 1] < 0.6), np.mean(a[:, 2] < 0.6), np.mean((a[:, 3] < 0.6) | (a[:, 4] > 0.1))))
for c in range(1, 7):
    s = a[a[:, 0] == c]
    print(f"  cls {c}: n {len(s)} det {np.median(s[:,1]):.2f} union {np.median(s[:,2]):.2f} fg {np.median(s[:,3]):.2f}"
          f" fg-merged {np.mean(s[:,4] > 0.1):.2f} frag>=2 {np.mean(s[:,5] >= 2):.2f}")
f = np.array(frags, float)
print("components inside a GT instance: %d; seg label right %.2f, crop class right %.2f; of the wrong-label ones the"
      " crop class right %.2f" % (len(f), f[:, 1].mean(), f[:, 2].mean(), f[f[:, 1] == 0, 2].mean()))
for c in range(1, 7):
    s = f[f[:, 0] == c]
    w = s[s[:, 1] == 0]
    print(f"  cls {c}: n {len(s)} seg right {s[:,1].mean():.2f} crop right {s[:,2].mean():.2f}, wrong-label n {len(w)}"
          f" crop right {w[:,2].mean() if len(w) else float('nan'):.2f} area/GT {np.median(w[:,3]) if len(w) else float('nan'):.2f}")
