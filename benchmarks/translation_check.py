"""The baseline head's translation against the ground truth on every cached crop (issue #13).

For a trained run: each split's instances are cropped with their GT masks as in the object phase
(``build_crop_cache``), the head's translation decoded (``baseline_pose``), and the mean L1 error
per camera axis (x, y, z, in object diameters) and the median |t − t_gt| (cm) printed — for the
head (``net``) and for a head that outputs zero (``zero``: box centre, median depth), the floor
the head has to beat; with ``model.centre_field`` also the field's median vote (``field``; its
``t_m2c`` under the coarse rotation, so the model centre's offset enters through ``R_coarse``).

With ``fit=SECS`` it then trains the object CNN and the baseline head on the translation L1 alone
(unrolled training crops, 64 a step, Adam ``lr=``, default 1e-3) for SECS seconds, printing both
splits' per-axis errors every 30 s: whether the head can learn the centre's offset at all.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/translation_check.py RUN [data=DIR] [fit=150] [lr=1e-3]

``data`` defaults to ``datasets/synthetic-mini``. Needs a run with ``model.crop_input=image``.
"""
import sys
import time

import torch

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.infer import load_run
from sphpose_cli.engine.object_phase import build_crop_cache
from sphpose_cli.model.centre_field import field_outputs
from sphpose_cli.model.heads import baseline_pose

torch.set_num_threads(2)
args = dict(a.split("=", 1) for a in sys.argv[2:])
run = load_run(sys.argv[1])
ds = BopDataset(args.get("data", "datasets/synthetic-mini"))
net, cfg = run.model, run.cfg
if net.baseline is None or net.zoom is None:
    sys.exit(f"{sys.argv[1]}: the run has no baseline head over zoom-in crops")
caches = {s: build_crop_cache(net, PoseDataset(ds, ds.split_role(s), run.meta, cfg, train=False))
          for s in ("train", "test")}


def head_t(c, grad=False):
    with torch.set_grad_enabled(grad):
        return net.coarse_stage(net.zoom_stage(c.x)[1], c.boxes, c.K, c.cls, c.z_ref)["base_t"]


def field_t(c):
    """The centre field's translation (``model.centre_field``), or None without one."""
    if net.field is None:
        return None
    with torch.no_grad():
        taps, crop = net.zoom_stage(c.x)
        out = net.coarse_stage(crop, c.boxes, c.K, c.cls, c.z_ref)
        return field_outputs(net.field, taps[0], c.x, c.boxes, c.K, c.z_ref, net.diam[c.cls - 1], out["R_ray"],
                             out["R_coarse"], net.kp_model[c.cls - 1, -1], out["base_t"])["field_t"]


def axis_errors(c, t) -> list[float]:
    return ((t - c.t).abs() / net.diam[c.cls - 1][:, None]).mean(0).tolist()


net.eval()
for split, c in caches.items():
    zero = torch.zeros(len(c), 9)
    zero[:, 0] = zero[:, 4] = 1.0
    _, t_zero = baseline_pose(zero, c.boxes, c.z_ref, c.K)
    for name, t in (("zero", t_zero), ("net", head_t(c)), ("field", field_t(c))):
        if t is None:
            continue
        e = axis_errors(c, t)
        med = float((t - c.t).norm(dim=1).median()) * 100
        print(f"{split:5s} {name:4s} L1 x {e[0]:.3f} y {e[1]:.3f} z {e[2]:.3f} diameters; median |dt| {med:.2f} cm")
        if name == "net":  # per object: median |dt| and the signed error along the viewing ray (bias)
            ray = c.t / c.t.norm(dim=1, keepdim=True)
            along = ((t - c.t) * ray).sum(1) * 100
            for k in sorted(set(c.cls.tolist())):
                m = c.cls == k
                print(f"      obj {k}: n {int(m.sum()):4d} median |dt| {float((t - c.t)[m].norm(dim=1).median()) * 100:.2f} cm,"
                      f" along the ray median {float(along[m].median()):+.2f} cm")

secs = float(args.get("fit", 0))
if secs > 0:
    tr = caches["train"]
    opt = torch.optim.Adam(list(net.zoom.parameters()) + list(net.baseline.parameters()), lr=float(args.get("lr", 1e-3)))
    g = torch.Generator().manual_seed(0)
    t0, step, report = time.time(), 0, 0.0
    while True:
        el = time.time() - t0
        if el >= report or el >= secs:
            net.eval()
            e = {s: axis_errors(c, head_t(c)) for s, c in caches.items()}
            print(f"fit {el:4.0f}s step {step:4d}  " + "  ".join(
                f"{s} x {v[0]:.3f} y {v[1]:.3f} z {v[2]:.3f}" for s, v in e.items()), flush=True)
            report += 30
            if el >= secs:
                break
        net.train()
        idx = torch.randint(0, len(tr), (64,), generator=g)
        sub = type(tr)(**{k: getattr(tr, k)[idx] for k in ("x", "boxes", "K", "z_ref", "cls", "R", "t")})
        loss = ((head_t(sub, grad=True) - sub.t).abs().sum(-1) / net.diam[sub.cls - 1]).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
