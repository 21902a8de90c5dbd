"""lab: rotation head + a dense model-coordinate head (aux loss), GT-mask crops of mini.
args: lab.w=<coord loss weight> lab.steps lab.eval_every lab.lr"""
import math, os, sys, time
import numpy as np, torch, torch.nn as nn, torch.nn.functional as F
torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "2")))
from sphpose_cli.config import load_config
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.object_phase import build_crop_cache, roll_about_ray, roll_vectors
from sphpose_cli.geometry.torch_rotations import ray_rotation
from sphpose_cli.model.centre_field import crop_points
from sphpose_cli.model.graph.fitting import kabsch
from sphpose_cli.model.meta import DatasetMeta
from sphpose_cli.model.network import build_model
from sphpose_cli.model.symmetry import SymmetryGroup, symmetric_angle, symmetric_targets
ov = [a for a in sys.argv[1:] if "=" in a and not a.startswith("lab.")]
lab = dict(a[4:].split("=") for a in sys.argv[1:] if a.startswith("lab."))
W = float(lab.get("w", 1.0)); steps = int(lab.get("steps", 1200)); ev = int(lab.get("eval_every", 300)); lr = float(lab.get("lr", 4e-3))
tap = int(lab.get("tap", 1)); bs = 64
cfg = load_config("mini", overrides=["model.refine=false", "train.object_steps=0"] + ov)
ds = BopDataset("datasets/synthetic-mini"); meta = DatasetMeta.from_dataset(ds)
torch.manual_seed(0); net = build_model(cfg, meta)
tr = build_crop_cache(net, PoseDataset(ds, ds.split_role("train"), meta, cfg, train=False))
for extra in filter(None, lab.get("extra", "").split(",")):   # more training views: other renders' train splits
    dx = BopDataset(extra); cx = build_crop_cache(net, PoseDataset(dx, dx.split_role("train"), meta, cfg, train=False))
    for k in ("x", "boxes", "K", "z_ref", "cls", "R", "t"):
        setattr(tr, k, torch.cat([getattr(tr, k), getattr(cx, k)]))
print(f"{len(tr)} training crops", flush=True)
te = build_crop_cache(net, PoseDataset(ds, ds.split_role("test"), meta, cfg, train=False))
diam = net.diam
def rays(c): return ray_rotation(c.boxes[:, :2], c.K)
Rr_tr, Rr_te = rays(tr), rays(te)
pts_tr, ok_tr = crop_points(tr.x, tr.boxes, tr.K, tr.z_ref, diam[tr.cls - 1], Rr_tr)
pts_te, ok_te = crop_points(te.x, te.boxes, te.K, te.z_ref, diam[te.cls - 1], Rr_te)
groups = [SymmetryGroup.from_bop(*meta.symmetries(i)) for i in meta.obj_ids]; plain = SymmetryGroup.from_bop([], [])
c_in = net.zoom.channels[tap]
head = nn.Sequential(nn.Conv2d(c_in, 32, 3, padding=1), nn.ReLU(), nn.Conv2d(32, 3, 1))
params = list(net.zoom.parameters()) + list(net.rot_head.parameters()) + list(head.parameters())
opt = torch.optim.AdamW(params, lr=lr, weight_decay=1e-4)
sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: min(1, (s + 1) / 60) * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(s, steps) / steps))))
def coords(taps, Z):
    return F.interpolate(head(taps[tap]), size=(Z, Z), mode="bilinear", align_corners=False)
def robust_fit(P, M, d):
    w = torch.ones(len(P), dtype=P.dtype)
    for it in range(4):
        R, t = (torch.from_numpy(a) for a in kabsch(M.numpy(), P.numpy(), w.numpy()))   # P = R M + t
        r = (P - (M @ R.T + t)).norm(dim=1)
        thr = max(float(r.median()) * 2.0, 0.01 * d)
        w = (r < thr).to(P.dtype) + 1e-6
    return R, t
def evaluate():
    net.eval(); head.eval(); E = {"head": [], "kabsch": [], "cerr": []}; cls = []
    with torch.no_grad():
        for s in range(0, len(te), 128):
            x = te.x[s:s+128]; taps, crop = net.zoom_stage(x)
            R_head = Rr_te[s:s+128] @ net.rot_head(crop)["R"]
            C = coords(taps, x.shape[-1])
            for j in range(len(x)):
                i = s + j; ci = int(te.cls[i]) - 1; g = groups[ci] if meta.symmetric[ci] else plain; d = float(diam[ci])
                Rg = te.R[i:i+1].double()
                E["head"].append(math.degrees(float(symmetric_angle(R_head[j:j+1].double(), Rg, g)[0])))
                ok = ok_te[i, 0] > 0.5
                if ok.sum() >= 6:
                    P = (Rr_te[i] @ pts_te[i][:, ok]).T.double(); M = (C[j][:, ok].T * d).double()
                    R, t = robust_fit(P, M, d)
                    E["kabsch"].append(math.degrees(float(symmetric_angle(R[None], Rg, g)[0])))
                else:
                    E["kabsch"].append(180.0)
                cls.append(ci)
    net.train(); head.train(); cls = np.array(cls)
    out = {}
    for k in ("head", "kabsch"):
        e = np.array(E[k]); out[k] = (round(float(np.median(e)), 1), [int(np.median(e[cls == c])) for c in range(len(meta.obj_ids))], round(float(np.mean(e < 15)), 2))
    return out
rng = np.random.default_rng(0); t0 = time.time()
for step in range(steps + 1):
    if step % ev == 0:
        print(f"t={time.time()-t0:5.0f}s step {step:5d} {evaluate()}", flush=True)
    if step == steps: break
    idx = torch.from_numpy(rng.choice(len(tr), bs, replace=False))
    Rr = Rr_tr[idx]; ci = tr.cls[idx] - 1
    th = torch.from_numpy(rng.uniform(-math.pi, math.pi, bs)).float()
    x = torch.cat([tr.x[idx], pts_tr[idx], ok_tr[idx]], 1)
    x, R_gt, t_gt = roll_about_ray(x, Rr, tr.R[idx], tr.t[idx], th)
    x, P, okk = x[:, :6], roll_vectors(x[:, 6:9], th), (x[:, 9:10] > 0.999).float()
    R_tg, t_tg, _ = symmetric_targets(Rr, R_gt, t_gt, ci, groups, None)
    taps, crop = net.zoom_stage(x)
    loss_sph = net.rot_head.loss(net.rot_head(crop), Rr.transpose(1, 2) @ R_tg, None, cfg.loss.sph_soft_sigma_deg)
    loss = loss_sph
    if W > 0:
        Pc = torch.einsum("nij,njhw->nihw", Rr, P)
        m = torch.einsum("nji,njhw->nihw", R_tg, Pc - t_tg[:, :, None, None]) / diam[ci][:, None, None, None]
        C = coords(taps, x.shape[-1])
        err = ((C - m).abs().sum(1, keepdim=True) * okk).flatten(1).sum(1); n = okk.flatten(1).sum(1)
        lc = (err[n > 0] / n[n > 0]).mean(); loss = loss + W * lc
    opt.zero_grad(); loss.backward(); opt.step(); sched.step()
    if step % 100 == 0: print(f"  step {step} sph {float(loss_sph):.3f} coord {float(lc) if W>0 else 0:.3f} ({(time.time()-t0)/(step+1)*1000:.0f} ms/step)", flush=True)
