"""Segmentation lab (issue #13): how fast the segmentation CNN alone learns the mini objects.

Trains only ``model.seg`` on batches of ``lab.bs`` augmented training frames (the training
loader's colour jitter, depth noise and camera rolls), and every ``lab.every`` seconds prints
the test split's pixel IoU per class and the instance-level median IoU of the detections
(:func:`~sphpose_cli.model.masks.predicted_masks`, one per class) — the numbers that decide
how much of the pose branches' accuracy survives predicted masks.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/seg_lab.py lab.secs=240 lab.lr=4e-3

Arguments: config overrides (``key=value`` on top of the mini profile) and ``lab.secs`` (time
budget), ``lab.bs`` (frames a step, 8), ``lab.lr`` (AdamW, cosine over ``lab.secs``),
``lab.every`` (seconds between evaluations, 60). ``lab.run=RUN``: no training, the segmentation
of a trained run folder evaluated once (the same numbers). Needs ``datasets/synthetic-mini``.
"""
import math, sys, time
import numpy as np, torch
torch.set_num_threads(2)
from sphpose_cli.config import load_config
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import EpochSampler, PoseDataset, make_loader
from sphpose_cli.model.masks import predicted_masks
from sphpose_cli.model.meta import DatasetMeta
from sphpose_cli.model.network import build_model
from sphpose_cli.model.seg_loss import seg_loss

ov = [a for a in sys.argv[1:] if "=" in a and not a.startswith("lab.")]
lab = dict(a[4:].split("=") for a in sys.argv[1:] if a.startswith("lab."))
secs, bs = float(lab.get("secs", 240)), int(lab.get("bs", 8))
lr, every = float(lab.get("lr", 4e-3)), float(lab.get("every", 60))
ds = BopDataset("datasets/synthetic-mini")
if "run" in lab:
    from sphpose_cli.engine.infer import load_run
    loaded = load_run(lab["run"])
    cfg, meta, net = loaded.cfg, loaded.meta, loaded.model
else:
    cfg = load_config("mini", overrides=["train.object_steps=0"] + ov)
    meta = DatasetMeta.from_dataset(ds)
    torch.manual_seed(0)
    net = build_model(cfg, meta)
seg = net.seg
train_set = PoseDataset(ds, ds.split_role("train"), meta, cfg, train=True)
test = PoseDataset(ds, ds.split_role("test"), meta, cfg, train=False)
test_items = [test[i] for i in range(len(test))]
opt = torch.optim.AdamW(seg.parameters(), lr=lr, weight_decay=cfg.train.weight_decay)
nc = meta.num_classes


def evaluate():
    seg.eval(); conf = np.zeros((nc, nc), np.int64); ious = [[] for _ in range(nc)]
    with torch.no_grad():
        for s in range(0, len(test_items), 16):
            chunk = test_items[s:s + 16]
            x = torch.stack([it["rgb"] for it in chunk])
            logits = net.segment(x, torch.stack([it["depth"] for it in chunk]))["logits"]
            lab_ = logits.argmax(1).numpy()
            for b, it in enumerate(chunk):
                gt = it["label"].numpy()
                np.add.at(conf, (gt.ravel(), lab_[b].ravel()), 1)
                det = {c: m for c, m, _ in predicted_masks(logits[b:b + 1], cfg.model.min_mask_px)[0]}
                for inst in it["instances"]:
                    c, m = int(inst["cls"]), inst["mask"].numpy().astype(bool)
                    pm = det.get(c)
                    ious[c].append(0.0 if pm is None else (m & pm).sum() / max((m | pm).sum(), 1))
    seg.train()
    inter = np.diag(conf); union = conf.sum(0) + conf.sum(1) - inter
    return inter / np.maximum(union, 1), [float(np.median(v)) if v else float("nan") for v in ious], ious


def report(prefix, pix, inst, all_ious):
    allv = np.concatenate([v for v in all_ious[1:] if v])
    print(prefix + "  pixIoU " + " ".join(f"{v:.2f}" for v in pix) + "  instIoU med "
          + " ".join(f"{v:.2f}" for v in inst[1:]) + f"  all med {np.median(allv):.2f} <0.5 {np.mean(allv < 0.5):.2f}",
          flush=True)


if "run" in lab:
    report(f"run {lab['run']}", *evaluate())
    sys.exit(0)
t0, step, next_eval, epoch = time.time(), 0, every, 0
print(f"{len(train_set)} train frames, {len(test_items)} test frames; args {sys.argv[1:]}", flush=True)
done = False
while not done:
    sampler = EpochSampler(len(train_set), 0); sampler.set_epoch(epoch); epoch += 1
    for batch in make_loader(train_set, sampler, bs, 0, drop_last=True):
        el = time.time() - t0
        for g in opt.param_groups:
            g["lr"] = lr * 0.5 * (1 + math.cos(math.pi * min(el / secs, 1.0)))
        loss = seg_loss(net.segment(batch["rgb"], batch["depth"])["logits"], batch["label"], cfg.loss.seg_dice)
        opt.zero_grad(set_to_none=True); loss.backward(); opt.step(); step += 1
        if el >= next_eval or el >= secs:
            report(f"{el:5.0f}s step {step:5d} loss {float(loss.detach()):.3f}", *evaluate())
            next_eval += every
            if el >= secs:
                done = True
                break
