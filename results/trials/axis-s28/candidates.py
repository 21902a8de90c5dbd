"""One frame's mask candidates as the class assignment sees them (session 28): each connected component of the
segmentation with its pixels, mean segmentation probabilities, class-head probabilities and overlap with the GT
masks; then the assignment (``model/instances.py::assign_classes``) and the GT masks' pixels.

    PYTHONPATH=$PWD .venv/bin/python results/trials/axis-s28/candidates.py DATASET SCENE IMAGE [RUN]

DATASET: a folder name under datasets/ (synthetic-mini-s7 ...); RUN: runs/mini-s0 by default.
"""
import sys, numpy as np, torch
from sphpose_cli.engine.infer import load_run
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset, collate
from sphpose_cli.model.masks import components_from_logits
from sphpose_cli.model.instances import assign_classes
torch.set_num_threads(1)
run = load_run(sys.argv[4] if len(sys.argv) > 4 else "runs/mini-s0")
net, meta = run.model, run.meta
ds_name, scene, im = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
ds = BopDataset(f"datasets/{ds_name}")
pd = PoseDataset(ds, [], meta, net.cfg, train=False, frames=[("test", scene, im)])
b = collate([pd[0]])
with torch.no_grad():
    seg = net.segment(b["rgb"], b["depth"])
    per = components_from_logits(seg["logits"], net.cfg.model.min_mask_px)
    lst = per[0]
    cands = [dict(b=0, cls=c, mask=m) for c, m, _ in lst]
    p_crop = net.class_probs(cands, b["rgb"], b["depth"][:, 0].numpy(), b["K"])
gt = {d["obj_id"]: d["mask"].numpy().astype(bool) for d in b["instances"][0]}
for k, (c, m, p) in enumerate(lst):
    ov = {o: round(float((m & g).sum()) / m.sum(), 2) for o, g in gt.items() if (m & g).any()}
    print(k, "seg cls", c, "px", int(m.sum()), "p_seg", np.round(p, 2), "p_crop", np.round(p_crop[k], 2), "overlap GT", ov)
sizes = np.array([int(m.sum()) for _, m, _ in lst])
print("assigned:", assign_classes(p_crop, np.stack([p for _, _, p in lst]), net.cfg.model.class_seg_weight, sizes))
print("GT px:", {o: int(g.sum()) for o, g in gt.items()})
