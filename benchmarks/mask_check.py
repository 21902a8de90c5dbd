"""Which object each detection is (issue #13, ``model.crop_classify``): per GT instance, the mask IoU
of the trained run's detection of its class, under the network's own inference rule
(:func:`~sphpose_cli.model.instances.image_objects`: the paper's largest component per class, or
the class head's assignment; depth trimming as configured).

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/mask_check.py RUN [data=DIR] [split=test|val]
        [rule=paper] [model.class_seg_weight=W]

Prints the instances, their median IoU, the fraction under 0.5 and, of those, how many have most
of their GT pixels labelled as another object by the segmentation. ``split=val``: the run's
validation frames (held out of the training split, as ``sphpose train`` picks them);
``rule=paper``: the class head ignored (each class's largest component); ``model.*=v``:
inference-time keys. ``data`` defaults to ``datasets/synthetic-mini``.
"""
import sys

import numpy as np
import torch

torch.set_num_threads(2)
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.infer import load_run
from sphpose_cli.engine.validate import train_val_frames
from sphpose_cli.model.instances import image_objects


def main(argv: list[str]) -> None:
    run, opts = argv[0], dict(a.split("=", 1) for a in argv[1:] if "=" in a)
    ds = BopDataset(opts.pop("data", "datasets/synthetic-mini"))
    split, rule = opts.pop("split", "test"), opts.pop("rule", "")
    loaded = load_run(run, overrides=[f"{k}={v}" for k, v in opts.items()])
    net, cfg = loaded.model, loaded.cfg
    net.eval()
    if rule == "paper":
        net.classifier = None
    if split == "val":
        items = PoseDataset(ds, ds.split_role("train"), loaded.meta, cfg, train=False,
                            frames=train_val_frames(ds, cfg)[1])
    else:
        items = PoseDataset(ds, ds.split_role(split), loaded.meta, cfg, train=False)
    ious, other = [], []
    with torch.no_grad():
        for i in range(len(items)):
            it = items[i]
            rgb, depth, K = it["rgb"][None], it["depth"][None], it["K"][None]
            seg_out = net.segment(rgb, depth if cfg.model.use_depth else None)
            label = seg_out["logits"].argmax(1)[0].numpy()
            dets = {c: m for c, m, _ in image_objects(net, seg_out, rgb, depth if cfg.model.use_depth else None, K)[0]}
            for inst in it["instances"]:
                c, gt = int(inst["cls"]), inst["mask"].numpy().astype(bool)
                pm = dets.get(c)
                ious.append(0.0 if pm is None else (gt & pm).sum() / max((gt | pm).sum(), 1))
                votes = np.bincount(label[gt], minlength=loaded.meta.num_classes)
                other.append(int(np.argmax(votes)) not in (0, c))
    ious, other = np.array(ious), np.array(other)
    low = ious < 0.5
    print(f"{run} {ds.root.name}/{split} rule={rule or 'the run'} {opts}: {len(ious)} instances, "
          f"median IoU {np.median(ious):.3f}, < 0.5: {low.mean():.3f} ({low.sum()}; {int((low & other).sum())} "
          "mostly labelled as another object)")


if __name__ == "__main__":
    main(sys.argv[1:])
