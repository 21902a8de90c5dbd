"""Rotation-learning lab (issue #13): how fast the object CNN + rotation head learn on their own.

Caches the zoom-in crops of every mini training and test instance (GT masks), then trains only
the object CNN and the rotation head on batches of ``lab.bs`` crops, printing the median
symmetry-aware test error of the coarse rotation (overall and per object) every 30 s.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/rotation_lab.py sphere.norm=true lab.secs=300 lab.roll=1 lab.lr=4e-3

Arguments: config overrides (``key=value``, on top of the mini profile with
``model.crop_input=image model.refine=false loss.sym_target=canonical``) and ``lab.secs`` (time
budget), ``lab.bs`` (crops a step, 64), ``lab.lr`` (AdamW, constant, 2e-3), ``lab.roll`` (1: each
crop rolled about its centre by a uniform angle, the target with it). Needs
``datasets/synthetic-mini`` (``make demo`` renders it).
"""
import sys, time, math, json
import numpy as np, torch
torch.set_num_threads(2)
from sphpose_cli.config import load_config
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset, collate
from sphpose_cli.model.meta import DatasetMeta
from sphpose_cli.model.network import build_model
from sphpose_cli.model.crops import mask_boxes
from sphpose_cli.model.zoom import zoom_inputs
from sphpose_cli.model.heads import reference_depth
from sphpose_cli.geometry.torch_rotations import ray_rotation
from sphpose_cli.model.symmetry import SymmetryGroup, symmetric_angle, symmetric_targets

ov = [a for a in sys.argv[1:] if "=" in a and not a.startswith("lab.")]
lab = dict(a[4:].split("=") for a in sys.argv[1:] if a.startswith("lab."))
secs = float(lab.get("secs", 240)); bs = int(lab.get("bs", 64)); lr = float(lab.get("lr", 2e-3))
cfg = load_config("mini", overrides=["model.crop_input=image", "model.refine=false", "loss.sym_target=canonical",
                                     "train.object_steps=0"] + ov)
ds = BopDataset("datasets/synthetic-mini")
meta = DatasetMeta.from_dataset(ds)

def cache(split_role, train):
    pd = PoseDataset(ds, ds.split_role(split_role), meta, cfg, train=False)
    X, Rt, Rr, cls = [], [], [], []
    for i in range(len(pd)):
        it = pd[i]
        for inst in it["instances"]:
            m = inst["mask"].numpy()
            box = torch.tensor(mask_boxes([m], cfg.model.crop_margin), dtype=torch.float32)
            c = inst["cls"]; d = float(meta.diameters_m[meta.obj_of(c)])
            z = reference_depth(m, it["depth"][0].numpy(), d, float(box[0, 2]), float(it["K"][0, 0]), cfg.model.crop_margin)
            x = zoom_inputs(it["rgb"][None], it["depth"][None], torch.from_numpy(m)[None, None].float(), torch.tensor([0]),
                            box, cfg.model.zoom_size, torch.tensor([z]), torch.tensor([d]))
            X.append(x[0]); Rt.append(inst["R_m2c"]); Rr.append(ray_rotation(box[:, :2], it["K"][None])[0]); cls.append(c)
    return torch.stack(X), torch.stack(Rt), torch.stack(Rr), torch.tensor(cls)
t0 = time.time()
Xtr, Rtr, Rrtr, Ctr = cache("train", True)
Xte, Rte, Rrte, Cte = cache("test", False)
print(f"cached {len(Xtr)} train / {len(Xte)} test crops in {time.time()-t0:.0f}s", flush=True)
torch.manual_seed(0)
net = build_model(cfg, meta)
ids = meta.obj_ids
groups = [SymmetryGroup.from_bop(*meta.symmetries(i)) for i in ids]
params = list(net.zoom.parameters()) + list(net.rot_head.parameters())
opt = torch.optim.AdamW(params, lr=lr, weight_decay=1e-4)
def forward(x, cls):
    taps = net.zoom(x)
    crop = torch.cat([taps[0], torch.nn.functional.interpolate(x[:, 3:4], size=taps[0].shape[-2:], mode="area")], 1)
    return net.rot_head(crop)
def evaluate():
    net.eval(); errs = []
    with torch.no_grad():
        for s in range(0, len(Xte), 128):
            out = forward(Xte[s:s+128], Cte[s:s+128])
            R = Rrte[s:s+128] @ out["R"]
            for j in range(len(R)):
                ci = int(Cte[s+j]) - 1
                e = symmetric_angle(R[j:j+1].double(), Rte[s+j:s+j+1].double(), groups[ci] if meta.symmetric[ci] else SymmetryGroup.from_bop([], []))
                errs.append((ci, math.degrees(float(e[0]))))
    net.train()
    errs = np.array(errs)
    per = {meta.names[c][:6]: round(float(np.median(errs[errs[:, 0] == c, 1])), 0) for c in range(len(ids))}
    return float(np.median(errs[:, 1])), per
t0 = time.time(); step = 0; nxt = 0
rng = np.random.default_rng(0)
while True:
    el = time.time() - t0
    if el >= nxt:
        med, per = evaluate(); print(f"t={el:5.0f}s step {step:5d} median {med:5.1f} {per}", flush=True); nxt += 30
        if el > secs: break
    idx = torch.from_numpy(rng.choice(len(Xtr), bs, replace=False))
    x, R_gt, R_ray, cls = Xtr[idx], Rtr[idx], Rrtr[idx], Ctr[idx]
    ci = cls - 1
    if int(lab.get("roll", 0)):
        th = torch.from_numpy(rng.uniform(-math.pi, math.pi, bs)).float()
        c, s_ = torch.cos(th), torch.sin(th)
        # output pixel p samples input at Rot(-th) p (image rotated by +th about the crop centre)
        A = torch.zeros(bs, 2, 3); A[:, 0, 0] = c; A[:, 0, 1] = s_; A[:, 1, 0] = -s_; A[:, 1, 1] = c
        grid = torch.nn.functional.affine_grid(A, x.shape, align_corners=False)
        x = torch.nn.functional.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        Rz = torch.zeros(bs, 3, 3); Rz[:, 0, 0] = c; Rz[:, 0, 1] = -s_; Rz[:, 1, 0] = s_; Rz[:, 1, 1] = c; Rz[:, 2, 2] = 1
        R_gt = R_ray @ Rz @ R_ray.transpose(1, 2) @ R_gt
    R_tg, _, orbit = symmetric_targets(R_ray, R_gt, torch.zeros(bs, 3), ci, groups, None)
    out = forward(x, cls)
    loss = net.rot_head.loss(out, R_ray.transpose(1, 2) @ R_tg, None, cfg.loss.sph_soft_sigma_deg) if cfg.loss.sph_soft_sigma_deg > 0 else net.rot_head.loss(out, R_ray.transpose(1, 2) @ R_tg)
    opt.zero_grad(); loss.backward(); opt.step(); step += 1
    if step % 50 == 0: print(f"  step {step} loss {float(loss):.3f} ({(time.time()-t0)/step*1000:.0f} ms/step)", flush=True)
