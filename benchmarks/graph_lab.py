"""Graph lab (issue #13, item 4): can the graph stage learn to refine the coarse pose at all?

Loads a trained run (``model.kp_anchor``), freezes everything but the graph stage (the GCN
decoder or the per-sample head, and the global context), optionally re-initialises it, and trains
it alone on the training split (GT masks, the loader's augmentation, ``lab.frames`` frames and at
most ``model.max_graph_instances`` objects a step, AdamW, constant ``lab.lr``) on its Chamfer and
keypoint losses. Every 120 s it prints, on the first 40 test frames with GT masks, the median
error of the centre keypoint under the anchor (the coarse pose) and under the graph's votes (cm),
and the same for all keypoints of the asymmetric objects (diameters) — as
``benchmarks/refine_check.py``. A graph that learns makes the votes beat the anchor.

Switches (``lab.*``):
- ``frame``: ``camera`` (the network's own inputs: vertex coordinates about their centroid in the
  camera frame) | ``coarse`` (vertex coordinates in the coarse pose's object frame,
  ``R_coarseᵀ (x − t_coarse)`` in diameters, and the keypoint residuals predicted in that frame
  and turned back by ``R_coarse``: DenseFusion's refiner's normalisation; here the anchor's
  translation is an input, in the camera frame it is not). The network's own option
  ``model.graph_frame=coarse`` (pass it as an override) adds these coordinates and the misfit
  to the model surface as extra channels instead of replacing the coordinates.
- ``pert_deg``, ``pert_m``: > 0: in training the anchor is the canonical GT pose perturbed by a
  rotation of |N(0, pert_deg)| about a random axis and N(0, pert_m) metres per axis (DeepIM-style
  refiner training), instead of the live coarse pose; evaluation always uses the coarse pose.
- ``fresh``: 1 re-initialises the graph stage (seed 1); 0 continues from the run's weights.
- ``no_taps``: 1 feeds the graph zeros for its CNN feature maps (its vertex inputs are then the
  geometric ones and the extras: does it overfit appearance?).
- ``one_batch``: 1 trains on four fixed test frames (a capacity check: can it fit them?).
- ``head``: ``kp`` (the keypoint residuals, the Chamfer and keypoint losses) | ``param`` (with
  ``model.target=parameter``: the graph's pooled parameter head gives one residual pose per
  object, ``R = R_coarse · R6D(identity + δ)``, ``t = t_coarse + R_coarse · δt · diameter``, trained
  on the point-matching loss; its composed pose's keypoints stand in for the votes).

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/graph_lab.py RUN data=datasets/synthetic-small \
        lab.secs=360 lab.frame=coarse lab.pert_deg=15 [lab.head=param model.target=parameter] [section.key=value ...]
"""
import sys
import time

import numpy as np
import torch
from scipy.spatial.transform import Rotation

import sphpose_cli.model.graph.gcn as gcn
import sphpose_cli.model.graph.point_head as point_head
import sphpose_cli.model.network as network
import sphpose_cli.model.object_losses as object_losses
from sphpose_cli.config import config_from_dict, config_to_dict, parse_override
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset, collate
from sphpose_cli.engine.infer import load_run
from sphpose_cli.geometry.torch_rotations import R_to_rot6d, rot6d_to_R
from sphpose_cli.model.graph.anchor_frame import anchor_pose
from sphpose_cli.model.network import build_model
from sphpose_cli.model.symmetry import symmetric_targets
from refine_check import capture_objects, instance_errors  # benchmarks/, the script's own folder

torch.set_num_threads(2)
GRAPH_PREFIXES = ("decoder.", "point_head.", "context.")


def setup(argv):
    run = argv[0]
    opts = dict(a.split("=", 1) for a in argv[1:])
    lab = {k[4:]: v for k, v in opts.items() if k.startswith("lab.")}
    overrides = [f"{k}={v}" for k, v in opts.items() if "." in k and not k.startswith("lab.")]
    loaded = load_run(run)
    model, cfg = loaded.model, loaded.cfg
    if int(lab.get("fresh", 1)) or overrides:
        d = config_to_dict(cfg)
        for text in overrides:
            key, value = parse_override(text)
            sect, name = key.split(".")
            d[sect][name] = value
        cfg = config_from_dict(d)
        cfg.data.image_size = loaded.cfg.data.image_size
        torch.manual_seed(1)
        model = build_model(cfg, loaded.meta)
        kept = {k: v for k, v in loaded.model.state_dict().items() if not k.startswith(GRAPH_PREFIXES)}
        model.load_state_dict(kept if int(lab.get("fresh", 1)) else loaded.model.state_dict(), strict=False)
    return run, opts, lab, model, cfg, loaded.meta


def main(argv):
    run, opts, lab, model, cfg, meta = setup(argv)
    secs, lr, frames = float(lab.get("secs", 360)), float(lab.get("lr", 4e-3)), int(lab.get("frames", 4))
    frame, pert_deg, pert_m = lab.get("frame", "camera"), float(lab.get("pert_deg", 0)), float(lab.get("pert_m", 0.015))
    ds = BopDataset(opts.get("data", "datasets/synthetic-mini"))
    train = PoseDataset(ds, ds.split_role("train"), meta, cfg, train=True)
    test = PoseDataset(ds, ds.split_role("test"), meta, cfg, train=False)
    pose, prng = {}, np.random.default_rng(5)
    gt, coarse = capture_objects(model), model.coarse_stage

    def coarse_hook(*a, **k):
        out = coarse(*a, **k)
        objs = gt["objs"]
        if model.training and pert_deg > 0:
            R_gt = torch.stack([torch.as_tensor(o["R"]) for o in objs]).to(out["R_ray"])
            t_gt = torch.stack([torch.as_tensor(o["t"]) for o in objs]).to(out["R_ray"])
            R_tg, t_tg = R_gt, t_gt
            if model.sym_groups is not None:
                R_tg, t_tg, _ = symmetric_targets(out["R_ray"], R_gt, t_gt, out["cls"] - 1, model.sym_groups, None)
            n = len(objs)
            axis = prng.normal(size=(n, 3))
            axis /= np.linalg.norm(axis, axis=1, keepdims=True)
            angle = np.abs(prng.normal(0, np.radians(pert_deg), n))
            out["R_coarse"] = torch.as_tensor(Rotation.from_rotvec(axis * angle[:, None]).as_matrix()).to(R_tg) @ R_tg
            t_p = t_tg + torch.as_tensor(prng.normal(0, pert_m, (n, 3))).to(t_tg)
            out["base_t"] = t_p
            if "field_t" in out:
                out["field_t"] = t_p
        pose["R"], pose["t"] = anchor_pose(out)
        gt["cls"] = out["cls"] - 1
        return out

    model.coarse_stage = coarse_hook
    head_kind = lab.get("head", "kp")
    if head_kind == "param":
        with torch.no_grad():
            model.decoder.param_head[-1].weight.mul_(0.01)
            model.decoder.param_head[-1].bias.zero_()

        def compose(params, centre):
            n = params.shape[0]
            R_c, t_c = pose["R"][:n].to(params), pose["t"][:n].to(params)
            d = model.diam[gt["cls"][:n]].to(params)
            eye6 = R_to_rot6d(torch.eye(3, dtype=params.dtype)[None].expand(n, 3, 3))
            dR = rot6d_to_R(params[:, :6] + eye6)
            return R_c @ dR, t_c + (R_c @ params[:, 6:9, None])[..., 0] * d[:, None]
        object_losses.params_to_pose = compose
    if frame == "coarse":
        plain = gcn.vertex_inputs

        def coarse_inputs(maps, img_idx, image_hw, graphs, sph_feat=None, xyz_scale=None, boxes=None):
            h, xyz, centre = plain(maps, img_idx, image_hw, graphs, sph_feat, xyz_scale, boxes)
            n = xyz.shape[0]
            R, t = pose["R"][:n].to(xyz), pose["t"][:n].to(xyz)
            rel = torch.einsum("nji,nvj->nvi", R, xyz - t[:, None]) / xyz_scale.to(xyz)[:, None, None]
            return torch.cat([h[..., :-3], rel], 2), xyz, centre

        gcn.vertex_inputs = network.vertex_inputs = point_head.vertex_inputs = coarse_inputs
        head = model.decoder if model.decoder is not None else model.point_head
        head_forward = head.forward

        def turned(*a, **k):
            out = head_forward(*a, **k)
            n = out["kp_offsets"].shape[0]
            out["kp_offsets"] = torch.einsum("nij,nvkj->nvki", pose["R"][:n].to(out["kp_offsets"]), out["kp_offsets"])
            return out

        head.forward = turned

    if int(lab.get("no_taps", 0)):   # the CNN maps read as zeros: geometry (and extras) alone
        plain_sample = gcn.sample_feature_maps
        gcn.sample_feature_maps = lambda *a, **k: torch.zeros_like(plain_sample(*a, **k))
    for p in model.parameters():
        p.requires_grad_(False)
    params = [p for n, p in model.named_parameters() if n.startswith(GRAPH_PREFIXES)]
    for p in params:
        p.requires_grad_(True)
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=1e-4)
    held_out = [collate([test[i]]) for i in range(min(40, len(test)))]
    fixed = collate([test[i] for i in range(100, 100 + frames)]) if int(lab.get("one_batch", 0)) else None

    def evaluate():
        model.cfg.model.oracle_masks, rows = True, []
        for b in held_out:
            model.predict(b["rgb"], b["depth"], b["K"], b["instances"])
            out = gt["out"]
            if head_kind == "param":   # the composed pose's keypoints stand in for the votes
                h = out["heads"]
                R, t = compose(h["params"], h["centre"])
                kp = model.kp_model[gt["cls"]]
                kp_cam = kp @ R.transpose(1, 2) + t[:, None]
                d = model.diam[gt["cls"]]
                h = dict(h, vertices=torch.zeros_like(kp_cam), kp_offsets=(kp_cam / d[:, None, None])[:, None])
                out = dict(out, heads=h)
            rows += instance_errors(model, out, gt["objs"], b["instances"][0])
        model.cfg.model.oracle_masks = False
        r = np.array(rows)
        asym = np.array([not meta.symmetric[int(c)] for c in r[:, 0]])
        return (f"centre err anchor {np.median(r[:, 1]) * 100:.2f} cm votes {np.median(r[:, 2]) * 100:.2f} cm | "
                f"asym kp err anchor {np.median(r[asym, 3]):.3f} votes {np.median(r[asym, 4]):.3f} diam")

    def train_mode():
        model.train()
        for mod in (model.seg, model.zoom, model.rot_head, model.baseline, model.field):
            if mod is not None:
                mod.eval()

    cfg.train.seg_frames = 1
    rng, step, t0, last, hist = np.random.default_rng(0), 0, time.time(), 0.0, []
    print(f"graph params {sum(p.numel() for p in params)}; t=0 step 0 {evaluate()}", flush=True)
    train_mode()
    while True:
        batch = fixed if fixed is not None else collate(
            [train[int(i)] for i in rng.choice(len(train), frames, replace=False)])
        res = model(batch)
        loss = (res["loss_param"] if head_kind == "param"
                else cfg.loss.w_cd * res["loss_cd"] + cfg.loss.w_kp * res["loss_kp"])
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        hist.append((float(res["loss_kp"].detach()), float(res["loss_cd"].detach())))
        el = time.time() - t0
        if step % 100 == 0:
            h = np.mean(hist[-100:], axis=0)
            print(f"  step {step} kp {h[0]:.4f} cd {h[1]:.4f} ({el / step:.2f} s/step)", flush=True)
        if el >= last + 120 or el > secs:
            last = el
            print(f"t={el:.0f} step {step} {evaluate()}", flush=True)
            train_mode()
            if el > secs:
                break


if __name__ == "__main__":
    main(sys.argv[1:])
