"""Rotation-learning lab (issue #13): how fast the object CNN + rotation head learn on their own.

Caches the zoom-in crops of every mini training and test instance (GT masks), then trains only
the object CNN and the rotation head on batches of ``lab.bs`` crops, printing the median
symmetry-aware test error of the coarse rotation (overall and per object) every 30 s.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/rotation_lab.py sphere.norm=true lab.secs=300 lab.roll=1 lab.lr=4e-3

Arguments: config overrides (``key=value``, on top of the mini profile with
``model.crop_input=image model.refine=false loss.sym_target=canonical``) and ``lab.secs`` (time
budget), ``lab.bs`` (crops a step, 64), ``lab.lr`` (AdamW, constant, 2e-3), ``lab.roll`` (1: each
crop rolled about its centre by a uniform angle, the target with it), ``lab.steps`` (> 0: a step
budget instead of the time budget) with ``lab.eval_every`` (> 0: evaluate every this many steps
instead of every 30 s; both make runs beside other work comparable), ``lab.canon`` (1: every
crop, training and test, then rolled so that its mask's major axis points along +x, the sign
chosen by the mask's third moment along it: a canonical in-plane angle). Threads:
``OMP_NUM_THREADS`` (default 2). Needs ``datasets/synthetic-mini`` (``make demo`` renders it).
"""
import math
import os
import sys
import time

import numpy as np, torch
torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "2")))
from sphpose_cli.config import load_config
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.object_phase import build_crop_cache, roll_about_ray
from sphpose_cli.geometry.torch_rotations import ray_rotation
from sphpose_cli.model.crops import crop_grid
from sphpose_cli.model.meta import DatasetMeta
from sphpose_cli.model.network import build_model
from sphpose_cli.model.symmetry import SymmetryGroup, symmetric_angle, symmetric_targets

ov = [a for a in sys.argv[1:] if "=" in a and not a.startswith("lab.")]
lab = dict(a[4:].split("=") for a in sys.argv[1:] if a.startswith("lab."))
secs = float(lab.get("secs", 240)); max_steps = int(lab.get("steps", 0)); eval_every = int(lab.get("eval_every", 0))
canon = int(lab.get("canon", 0)); bs = int(lab.get("bs", 64)); lr = float(lab.get("lr", 2e-3))
cfg = load_config("mini", overrides=["model.crop_input=image", "model.refine=false", "loss.sym_target=canonical",
                                     "train.object_steps=0"] + ov)
ds = BopDataset("datasets/synthetic-mini")
meta = DatasetMeta.from_dataset(ds)
torch.manual_seed(0)
net = build_model(cfg, meta)

t0 = time.time()
# the object phase's crop cache (GT masks, no augmentation) of each split
tr = build_crop_cache(net, PoseDataset(ds, ds.split_role("train"), meta, cfg, train=False))
te = build_crop_cache(net, PoseDataset(ds, ds.split_role("test"), meta, cfg, train=False))
R_ray_tr, R_ray_te = ray_rotation(tr.boxes[:, :2], tr.K), ray_rotation(te.boxes[:, :2], te.K)
print(f"cached {len(tr)} train / {len(te)} test crops in {time.time()-t0:.0f}s", flush=True)
ids = meta.obj_ids
groups = [SymmetryGroup.from_bop(*meta.symmetries(i)) for i in ids]
plain = SymmetryGroup.from_bop([], [])
params = list(net.zoom.parameters()) + list(net.rot_head.parameters())
opt = torch.optim.AdamW(params, lr=lr, weight_decay=1e-4)


def mask_axis(x):
    """(N,) roll angle (radians, x towards y) of each crop's mask major axis, its direction chosen
    so that the mask's third moment along it is positive (a full-turn canonical roll)."""
    m = x[:, 3].clamp(min=0)
    g = crop_grid(m.shape[-1], m)
    yy, xx = torch.meshgrid(g, g, indexing="ij")
    w = m / m.sum((1, 2), keepdim=True).clamp(min=1e-6)
    mx, my = (w * xx).sum((1, 2)), (w * yy).sum((1, 2))
    dx, dy = xx - mx[:, None, None], yy - my[:, None, None]
    mu20, mu02, mu11 = (w * dx * dx).sum((1, 2)), (w * dy * dy).sum((1, 2)), (w * dx * dy).sum((1, 2))
    phi = 0.5 * torch.atan2(2 * mu11, mu20 - mu02)
    proj = dx * torch.cos(phi)[:, None, None] + dy * torch.sin(phi)[:, None, None]
    skew = (w * proj ** 3).sum((1, 2))
    return torch.where(skew < 0, phi + math.pi, phi)


def canonical(x, R_ray, R, t):
    """Crops rolled so that their mask axis points along +x (and the pose with them)."""
    return roll_about_ray(x, R_ray, R, t, -mask_axis(x))


if canon:
    te.x, te.R, te.t = canonical(te.x, R_ray_te, te.R, te.t)


def forward(x):
    return net.rot_head(net.zoom_stage(x)[1])


def evaluate():
    net.eval(); errs = []
    with torch.no_grad():
        for s in range(0, len(te), 128):
            R = R_ray_te[s:s+128] @ forward(te.x[s:s+128])["R"]
            for j in range(len(R)):
                ci = int(te.cls[s+j]) - 1
                e = symmetric_angle(R[j:j+1].double(), te.R[s+j:s+j+1].double(), groups[ci] if meta.symmetric[ci] else plain)
                errs.append((ci, math.degrees(float(e[0]))))
    net.train()
    errs = np.array(errs)
    per = {meta.names[c][:6]: round(float(np.median(errs[errs[:, 0] == c, 1])), 0) for c in range(len(ids))}
    return float(np.median(errs[:, 1])), per


t0 = time.time(); step = 0; nxt = 0
rng = np.random.default_rng(0)
while True:
    el = time.time() - t0
    due = (step % eval_every == 0) if eval_every else el >= nxt
    if due:
        med, per = evaluate(); print(f"t={el:5.0f}s step {step:5d} median {med:5.1f} {per}", flush=True); nxt += 30
        if (el > secs and not max_steps) or (max_steps and step >= max_steps): break
    idx = torch.from_numpy(rng.choice(len(tr), bs, replace=False))
    x, R_gt, R_ray, ci = tr.x[idx], tr.R[idx], R_ray_tr[idx], tr.cls[idx] - 1
    if int(lab.get("roll", 0)):
        th = torch.from_numpy(rng.uniform(-math.pi, math.pi, bs)).float()
        x, R_gt, _ = roll_about_ray(x, R_ray, R_gt, tr.t[idx], th)
    if canon:
        x, R_gt, _ = canonical(x, R_ray, R_gt, tr.t[idx])
    R_tg, _, _ = symmetric_targets(R_ray, R_gt, torch.zeros(bs, 3), ci, groups, None)
    loss = net.rot_head.loss(forward(x), R_ray.transpose(1, 2) @ R_tg, None, cfg.loss.sph_soft_sigma_deg)
    opt.zero_grad(); loss.backward(); opt.step(); step += 1
    if step % 50 == 0: print(f"  step {step} loss {float(loss.detach()):.3f} ({(time.time()-t0)/step*1000:.0f} ms/step)", flush=True)
