"""The baseline head's translation against the ground truth on every cached crop (issue #13).

For a trained run: each split's instances are cropped with their GT masks as in the object phase
(``build_crop_cache``), the head's translation decoded (``baseline_pose``), and the mean L1 error
per camera axis (x, y, z, in object diameters) and the median |t − t_gt| (cm) printed — for the
head (``net``) and for a head that outputs zero (``zero``: box centre, median depth), the floor
the head has to beat.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/translation_check.py RUN [DATASET]

DATASET defaults to ``datasets/synthetic-mini``.
"""
import sys

import torch

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.infer import load_run
from sphpose_cli.engine.object_phase import build_crop_cache
from sphpose_cli.model.heads import baseline_pose

torch.set_num_threads(2)
run = load_run(sys.argv[1])
ds = BopDataset(sys.argv[2] if len(sys.argv) > 2 else "datasets/synthetic-mini")
net, cfg = run.model, run.cfg
if net.baseline is None:
    sys.exit(f"{sys.argv[1]}: the run has no baseline head")
for split in ("train", "test"):
    cache = build_crop_cache(net, PoseDataset(ds, ds.split_role(split), run.meta, cfg, train=False))
    diam = net.diam[cache.cls - 1]
    zero = torch.zeros(len(cache), 9)
    zero[:, 0] = zero[:, 4] = 1.0
    _, t_zero = baseline_pose(zero, cache.boxes, cache.z_ref, cache.K)
    with torch.no_grad():
        net.eval()
        out = net.coarse_stage(net.zoom_stage(cache.x)[1], cache.boxes, cache.K, cache.cls, cache.z_ref)
    for name, t in (("zero", t_zero), ("net", out["base_t"])):
        e = ((t - cache.t).abs() / diam[:, None]).mean(0).tolist()
        med = float((t - cache.t).norm(dim=1).median()) * 100
        print(f"{split:5s} {name:4s} L1 x {e[0]:.3f} y {e[1]:.3f} z {e[2]:.3f} diameters; median |dt| {med:.2f} cm")
