"""The predicted masks of a run on the mini test split, per GT instance.

    PYTHONPATH=. .venv/bin/python results/trials/rgb-s25/maskdiag.py RUN

Median IoU of the detection (the network's inference rule) and of the class's whole argmax region, and the
quantiles of the detection box's side over the GT mask's, pooled and per class.
"""
import sys
import numpy as np, torch
torch.set_num_threads(1)
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.infer import load_run
from sphpose_cli.model.instances import image_objects
from sphpose_cli.model.crops import mask_boxes
run = sys.argv[1]
ds = BopDataset("datasets/synthetic-mini")
loaded = load_run(run); net, cfg = loaded.model, loaded.cfg; net.eval()
items = PoseDataset(ds, ds.split_role("test"), loaded.meta, cfg, train=False)
rows = []
with torch.no_grad():
    for i in range(len(items)):
        it = items[i]
        rgb, depth, K = it["rgb"][None], it["depth"][None], it["K"][None]
        d = depth if cfg.model.use_depth else None
        seg_out = net.segment(rgb, d)
        label = seg_out["logits"].argmax(1)[0].numpy()
        dets = {c: m for c, m, _ in image_objects(net, seg_out, rgb, d, K)[0]}
        for inst in it["instances"]:
            c, gt = int(inst["cls"]), inst["mask"].numpy().astype(bool)
            if not gt.any(): continue
            pm = dets.get(c)
            if pm is None or not pm.any():
                rows.append((c, 0, 0, np.nan, gt.sum())); continue
            iou = (gt & pm).sum() / (gt | pm).sum()
            reg = label == c
            iou_reg = (gt & reg).sum() / max((gt | reg).sum(), 1)
            sg, sp = mask_boxes([gt, pm], 0.0)[:, 2]
            rows.append((c, iou, iou_reg, sp / sg, gt.sum()))
a = np.array(rows, float)
print(run, len(a), "median IoU det", np.median(a[:, 1]).round(3), "class region", np.median(a[:, 2]).round(3))
r = a[:, 3]; r = r[np.isfinite(r)]
print("box side pred/GT quantiles 10/25/50/75/90:", np.round(np.quantile(r, [.1, .25, .5, .75, .9]), 2), "frac < 0.8:", np.mean(r < 0.8).round(2), "> 1.2:", np.mean(r > 1.2).round(2))
for c in range(1, 7):
    s = a[a[:, 0] == c]
    rr = s[:, 3][np.isfinite(s[:, 3])]
    print(f"  cls {c}: n {len(s)} IoU det {np.median(s[:,1]):.2f} region {np.median(s[:,2]):.2f} side ratio med {np.median(rr):.2f} <0.8 {np.mean(rr<0.8):.2f}")
