"""The object phase of training (``train.object_steps``; ours, issue #13 item 5).

The paper trains its stages on top of an already trained segmentation network. Here the
per-object branches that read zoom-in crops (``model.crop_input=image``: the object CNN, the
rotation head and, when built, the baseline head) first learn alone, from a cache of the training
instances' crops taken with their ground-truth masks, before the whole network trains. A step
then costs the crops' CNN and heads only (no frame decoding, no segmentation, no graph): about
4× more instances per CPU second, which is what teaches the rotation head in minutes.

Augmentation: each crop is rolled about its own viewing ray by an angle uniform in
``±data.inplane_rot_deg`` (the image rotated about the crop centre; its ground truth by
``R_ray Rz R_rayᵀ``, exact for the allocentric rotation the head predicts); with
``data.crop_shift`` / ``data.crop_scale`` its box is first moved and resized
(:func:`~sphpose_cli.model.crops.jitter_crops`), the cached crop resampled to the new box
(zeros where it reaches past the cached one, as at the rolled corners).

Resumability: the phase is short and deterministic given ``train.seed``; a run killed during it
starts it again from the initial weights on ``--resume`` (the checkpoint written at its end has
``object_phase_done``), so a resumed run equals a straight one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from sphpose_cli.data.loader import EpochSampler, PoseDataset, make_loader
from sphpose_cli.engine.schedule import lr_factor
from sphpose_cli.geometry.torch_rotations import ray_rotation
from sphpose_cli.model.centre_field import crop_points
from sphpose_cli.model.crops import jitter_crops, object_geometry
from sphpose_cli.model.mask_refine import refiner_loss
from sphpose_cli.model.object_losses import object_losses, total_loss
from sphpose_cli.model.seg_loss import seg_losses
from sphpose_cli.utils.progress import Progress


@dataclass
class CropCache:
    """The training instances as zoom-in crops (N of them).

    x: (N, 6, Z, Z) float32 crops (``model/zoom.py``); boxes: (N, 3) pixels; K: (N, 3, 3);
    z_ref: (N,) metres; cls: (N,) long class index (1-based); R: (N, 3, 3), t: (N, 3) metres,
    the ground-truth ``R_m2c``, ``t_m2c``.
    """

    x: torch.Tensor
    boxes: torch.Tensor
    K: torch.Tensor
    z_ref: torch.Tensor
    cls: torch.Tensor
    R: torch.Tensor
    t: torch.Tensor

    def __len__(self) -> int:
        return int(self.cls.shape[0])


@torch.no_grad()
def build_crop_cache(model, dataset, progress: Progress | None = None) -> CropCache:
    """Crop every instance of ``dataset`` (a :class:`~sphpose_cli.data.loader.PoseDataset`
    without augmentation) with its GT mask, as the network's object stage does."""
    m = model.cfg.model
    use_depth = m.use_depth
    parts: dict[str, list] = {k: [] for k in ("x", "boxes", "K", "z_ref", "cls", "R", "t")}
    if progress is not None:
        progress.start(len(dataset), "crops")
    for i in range(len(dataset)):
        item = dataset[i]
        insts = [d for d in item["instances"] if bool(d["mask"].any())]
        if progress is not None:
            progress.advance(1)
        if not insts:
            continue
        objs = [dict(b=0, cls=int(d["cls"]), mask=d["mask"].numpy()) for d in insts]
        depth = item["depth"][:1].numpy() if use_depth else None
        geo = object_geometry(objs, item["K"].float()[None], depth, model.diam.cpu(), m.crop_margin, item["rgb"], True)
        x = model.object_crops(geo, item["rgb"][None], depth)
        boxes, K, z_ref, cls = geo["boxes"], geo["K"], geo["z_ref"], geo["cls"]
        for k, v in (("x", x), ("boxes", boxes), ("K", K), ("z_ref", z_ref),
                     ("cls", cls), ("R", torch.stack([d["R_m2c"] for d in insts]).float()),
                     ("t", torch.stack([d["t_m2c"] for d in insts]).float())):
            parts[k].append(v)
    return CropCache(**{k: torch.cat(v) for k, v in parts.items()})


def roll_about_ray(x: torch.Tensor, R_ray: torch.Tensor, R: torch.Tensor, t: torch.Tensor, theta: torch.Tensor,
                   zoom: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Crops rolled about their viewing rays.

    Args:
        x: (N, C, Z, Z) crops; R_ray: (N, 3, 3) each (output) crop's ray rotation
            (``geometry.torch_rotations.ray_rotation``); R (N, 3, 3), t (N, 3): the GT pose;
            theta: (N,) radians. zoom: (N, 3) ``(o_u, o_v, s)`` or None: the output crop is the
            input's box moved by ``o`` (input crop coordinates) and scaled by ``s``.
    Returns:
        ``(x', R', t')``: the crops' content rotated by ``theta`` about their centre (x towards
        y, as :func:`sphpose_cli.data.inplane.roll_rotation`; zeros enter at the corners) and the
        pose moved by ``R_ray Rz(theta) R_rayᵀ``.
    """
    c, s = torch.cos(theta).to(x), torch.sin(theta).to(x)
    N = x.shape[0]
    A = x.new_zeros((N, 2, 3))            # output pixel p reads the input at s R2(-theta) p + o
    A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1] = c, s, -s, c
    if zoom is not None:
        A[:, :, :2] *= zoom[:, 2, None, None].to(x)
        A[:, :, 2] = zoom[:, :2].to(x)
    grid = F.affine_grid(A, list(x.shape), align_corners=False)
    x2 = F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    M = R_ray @ roll_matrix(theta, x) @ R_ray.transpose(1, 2)
    return x2, M @ R, (M @ t[:, :, None])[:, :, 0]


def roll_matrix(theta: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) ``Rz(theta)`` for theta (N,) radians (x towards y; ``like``'s dtype/device): the
    ray-frame rotation of :func:`roll_about_ray`."""
    c, s = torch.cos(theta).to(like), torch.sin(theta).to(like)
    Rz = like.new_zeros((theta.shape[0], 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    return Rz


def roll_vectors(v: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
    """Ray-frame vector maps v (N, 3, Z, Z) turned by :func:`roll_matrix` ``(theta)``."""
    return torch.einsum("nij,njhw->nihw", roll_matrix(theta, v), v)


def object_phase_losses(model, cache: CropCache, idx: torch.Tensor, theta: torch.Tensor,
                        jitter: torch.Tensor | None = None) -> dict:
    """The rotation-head and baseline losses (and the centre field's) of the cached instances
    ``idx`` rolled by ``theta`` (the network's own
    :func:`~sphpose_cli.model.object_losses.object_losses`: symmetry-aware targets, CE, point
    loss) and their weighted sum ``loss``. The field's depth points are taken from the unrolled
    crops and rolled with them (content and vectors), so its targets stay exact. ``jitter``:
    (N, 3) uniform in [0, 1) or None, the boxes' draw for :func:`jitter_crops` (``data.crop_*``)."""
    dev = next(model.parameters()).device
    boxes, K, cls, z_ref = (getattr(cache, k)[idx].to(dev) for k in ("boxes", "K", "cls", "z_ref"))
    zoom, cached = None, boxes
    if jitter is not None:
        size_prior = not model.cfg.model.use_depth           # z_ref follows the box (crops.follow_box)
        boxes, z_ref = jitter_crops(cached, z_ref, model.cfg.data, jitter.to(dev), size_prior)
        zoom = torch.cat([2 * (boxes[:, :2] - cached[:, :2]) / cached[:, 2:], boxes[:, 2:] / cached[:, 2:]], 1)
    R_ray = ray_rotation(boxes[:, :2], K)
    x = cache.x[idx].to(dev)
    n_x = x.shape[1]
    if model.field is not None:   # the crops' depth points and validity roll with them
        x = torch.cat([x, *crop_points(x, cached, K, z_ref, model.diam[cls - 1], R_ray)], 1)
    x, R, t = roll_about_ray(x, R_ray, cache.R[idx].to(dev), cache.t[idx].to(dev), theta.to(dev), zoom)
    x, extra = x[:, :n_x], x[:, n_x:]
    taps, crop = model.zoom_stage(x, 0)  # no graph here: no stride-2 map
    out = model.coarse_stage(crop, boxes, K, cls, z_ref)
    if model.field is not None:
        out.update(field=model.field(taps[0], x.shape[-1]), field_pts=roll_vectors(extra[:, :3], theta.to(dev)),
                   field_ok=(extra[:, 3:4] > 0.999).to(x.dtype))
    objs = [{"R": R[i], "t": t[i]} for i in range(len(idx))]
    res = object_losses(model, out, objs, None)
    return {"loss": total_loss(res, model.cfg.loss), **res}


def _seg_batches(train_set, n: int, seed: int, workers: int = 0):
    """Endless batches of ``n`` augmented training frames, epoch after epoch (seeded), loaded in
    ``workers`` processes (0: this one; the batches are the same either way)."""
    sampler = EpochSampler(len(train_set), seed)
    epoch = 0
    while True:
        sampler.set_epoch(epoch)
        yield from make_loader(train_set, sampler, n, workers, drop_last=True)
        epoch += 1


#: the network's modules the object phase trains (beside the segmentation with object_seg_frames)
OBJECT_BRANCHES = ("zoom", "rot_head", "baseline", "field", "classifier")


def param_groups(model, cfg) -> list[dict]:
    """The epochs' AdamW parameter groups: one at ``train.lr``; with an object phase and
    ``train.object_lr_scale`` ≠ 1, the object branches (:data:`OBJECT_BRANCHES`) in a second group
    at ``lr × object_lr_scale``. The phase ends its cosine at 5 % of ``lr``, so the epochs' warm-up
    to the full ``lr`` restarts the branches it has just trained (the small run's validation
    R_coarse: 26° at 30 training minutes, the phase's middle, 64° at 60, two epochs in)."""
    tc = cfg.train
    scale = float(tc.object_lr_scale)
    named = [(n, p) for n, p in model.named_parameters() if p.requires_grad]
    if not (int(tc.object_steps) and getattr(model, "has_object_phase", False)) or scale == 1.0:
        return [{"params": [p for _, p in named]}]
    obj = [p for n, p in named if n.split(".")[0] in OBJECT_BRANCHES]
    rest = [p for n, p in named if n.split(".")[0] not in OBJECT_BRANCHES]
    return [{"params": rest}, {"params": obj, "lr": float(tc.lr) * scale}]


def phase_param_groups(model, cfg, train_seg: tuple[str, ...] = ()) -> list[dict]:
    """The object phase's AdamW groups: the object branches (:data:`OBJECT_BRANCHES`) at ``train.lr ×
    train.object_phase_lr_scale``, then (with ``train_seg = ("seg",)``) the segmentation at ``lr``.

    No profile sets it: at 2 on mini, three seeds, a wash over 784 test and held-out instances (ALL
    ADD-S / ADD(-S) AUC −0.06 / +0.36; session 20, ``results/trials/heldout-s20/``)."""
    tc = cfg.train
    named = [(n, p) for n, p in model.named_parameters() if p.requires_grad]
    if float(tc.object_phase_lr_scale) == 1.0:  # one group, in the model's order (as before the key)
        return [{"params": [p for n, p in named if n.split(".")[0] in OBJECT_BRANCHES + train_seg]}]
    groups = [{"params": [p for n, p in named if n.split(".")[0] in OBJECT_BRANCHES],
               "lr": float(tc.lr) * float(tc.object_phase_lr_scale)}]
    if train_seg:
        groups.append({"params": [p for n, p in named if n.split(".")[0] in train_seg]})
    return groups


def run_object_phase(model, cache: CropCache, cfg, seed: int, progress: Progress | None = None,
                     log=None, train_set=None, hook=None, workers: int = 0) -> None:
    """``cfg.train.object_steps`` AdamW steps of the object branches on ``cache`` (in place).

    Batches of ``cfg.model.max_train_instances`` (64 when 0) instances drawn without replacement
    by a generator seeded with ``seed``; the learning rate ``train.lr`` (the object branches' ×
    ``train.object_phase_lr_scale``, :func:`phase_param_groups`) with a warm-up of 5 % and a cosine
    decay over the phase. With ``train.object_seg_frames`` > 0 and ``train_set`` (the
    augmented training frames), each step also trains the segmentation CNN on that many frames
    (its loss weighted ``loss.w_seg``; the mask refiner's too, ``model.mask_refiner``): the object phase
    then costs the segmentation little of the budget it needs. ``log`` (a
    :class:`~sphpose_cli.engine.logging.MetricsLog`) receives a ``{"event": "object_step", ...}`` record
    every ``train.log_every`` steps; ``hook(step)``, when given, runs after every step (the trainer's
    timed validation; it leaves the model in training mode). ``workers``: the segmentation frames' loader
    processes (:func:`_seg_batches`).
    """
    tc = cfg.train
    steps = int(tc.object_steps)
    n_seg = int(tc.object_seg_frames) if train_set is not None else 0
    # the segmentation frames also teach the mask refiner (model/mask_refine.py), when there is one
    train_seg = (("seg", "refiner") if getattr(model, "refiner", None) is not None else ("seg",)) if n_seg else ()
    mask_rng = np.random.default_rng([int(seed), 20262])
    params = [p for name, p in model.named_parameters()
              if name.split(".")[0] in OBJECT_BRANCHES + train_seg and p.requires_grad]  # the clip's order
    groups = phase_param_groups(model, cfg, train_seg)
    frames = _seg_batches(train_set, n_seg, seed, workers) if n_seg else None
    opt = torch.optim.AdamW(groups, lr=tc.lr, weight_decay=tc.weight_decay)
    warm = max(1, steps // 20)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, steps, warm, "cosine"))
    rng = np.random.default_rng([int(seed), 20261])
    bs = min(int(cfg.model.max_train_instances) or 64, len(cache))
    max_roll = math.radians(cfg.data.inplane_rot_deg)
    model.train()
    if progress is not None:
        progress.start(steps, "objects")
    for step in range(1, steps + 1):
        idx = torch.from_numpy(rng.choice(len(cache), bs, replace=False))
        theta = torch.from_numpy(rng.uniform(-max_roll, max_roll, bs)).float()
        jitter = torch.from_numpy(rng.random((bs, 3))).float() if cfg.data.jitters_crops else None
        out = object_phase_losses(model, cache, idx, theta, jitter)
        if frames is not None:
            batch = next(frames)
            dev = next(model.parameters()).device
            seg_out = model.segment(batch["rgb"].to(dev), batch["depth"].to(dev))
            seg = seg_losses(seg_out, batch, len(batch["rgb"]), cfg.loss)
            if "refiner" in train_seg:
                seg["loss_mask"] = refiner_loss(model, batch, mask_rng, seg_logits=seg_out["logits"])
            out.update(seg)
            out["loss"] = out["loss"] + total_loss(seg, cfg.loss)
        opt.zero_grad(set_to_none=True)
        out["loss"].backward()
        if tc.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(params, tc.grad_clip)
        opt.step()
        sched.step()
        if log is not None and (step % max(int(tc.log_every), 1) == 0 or step == steps):
            log.write({"event": "object_step", "object_step": step, "global_step": 0,
                       **{k: float(v.detach()) for k, v in out.items()}, "lr": opt.param_groups[0]["lr"]})
        if progress is not None:
            progress.advance(1, status=f"objects loss {float(out['loss'].detach()):.4f}")
        if hook is not None:
            hook(step)


def object_phase(model, ds, meta, cfg, train_set, progress: Progress | None = None, log=None,
                 hook=None, workers: int = 0) -> bool:
    """The whole phase for a trainer: cache the crops of ``train_set``'s frames (unaugmented),
    then :func:`run_object_phase` (segmentation frames from ``train_set`` itself; ``hook``, ``workers`` as there). False when
    interrupted (Ctrl-C; the model is then half-trained and the caller saves nothing)."""
    plain = PoseDataset(ds, [], meta, cfg, train=False, frames=train_set.frames)
    try:
        cache = build_crop_cache(model, plain, progress)
        run_object_phase(model, cache, cfg, int(cfg.train.seed), progress, log, train_set, hook, workers)
    except KeyboardInterrupt:
        return False
    return True
