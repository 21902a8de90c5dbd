"""`sphpose train`: the training loop (single process or DDP), checkpoints, resume, validation.

:func:`run_train` is the library entry point; the CLI parses options into :class:`TrainOptions`
and passes a :class:`~sphpose_cli.utils.progress.Progress` (rank 0 reports): stage "train" of
``total_steps`` from the resumed step, an ``advance`` per step, a ``message`` per epoch; the
records go to ``metrics.jsonl``. Nothing is written before every input is checked; a run folder
this call created is removed when the run fails before its first checkpoint; --data is only read.

Bit-for-bit resume: the data order and augmentations are functions of (seed, epoch, index)
(:class:`~sphpose_cli.data.loader.EpochSampler`); the model's randomness comes from the global
RNGs, whose states (per rank) are saved with the optimizer, scheduler, AMP scaler and position.
A first Ctrl-C (SIGINT) finishes the running step, saves ``latest.pt`` and returns "interrupted".
"""

from __future__ import annotations

import gc
import math
import random
import sys
import time
from pathlib import Path

import numpy as np
import torch

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import EpochSampler, PoseDataset, make_loader
from sphpose_cli.engine import distributed as D
from sphpose_cli.engine.checkpoint import (check_compatible, dataset_signature, load_checkpoint, rng_state,
                                           save_checkpoint, set_rng_state)
from sphpose_cli.engine.logging import MetricsLog, TrainClock, plot_loss_curve, write_learning_curve
from sphpose_cli.engine.object_phase import param_groups
from sphpose_cli.engine.runconfig import (RESUMABLE_KEYS, Factory, batch_size_of, default_factory, diff_configs,
                                          workers_of)
from sphpose_cli.engine.schedule import lr_factor
from sphpose_cli.engine.timed_validation import TimedValidation
from sphpose_cli.engine.train_options import TrainOptions, TrainResult
from sphpose_cli.engine.validate import train_val_frames, validate
from sphpose_cli.errors import SphposeError
from sphpose_cli.eval.metrics import default_threads
from sphpose_cli.utils.atomic import check_output_dir, removed_on_error, write_json
from sphpose_cli.utils.progress import NO_PROGRESS, Progress, or_null
from sphpose_cli.utils.signals import StopFlag


def resolve_config(opts: TrainOptions, fx: Factory):
    """The config tree from the profile, ``--config`` file, ``--set`` overrides, --epochs/--seed."""
    overrides = list(opts.overrides)
    if opts.epochs is not None:
        overrides.append(f"train.epochs={opts.epochs}")
    if opts.max_steps is not None:
        overrides.append(f"train.max_steps={opts.max_steps}")
    if opts.seed is not None:
        overrides.append(f"train.seed={opts.seed}")
    return fx.load_config(opts.profile, opts.config_file, overrides)


def _to_device(batch: dict, device: torch.device) -> dict:
    if device.type == "cpu":
        return batch
    out = {k: (v.to(device, non_blocking=True) if torch.is_tensor(v) else v) for k, v in batch.items()}
    out["instances"] = [[{k: (v.to(device) if torch.is_tensor(v) else v) for k, v in inst.items()}
                         for inst in insts] for insts in batch["instances"]]
    return out


def run_train(opts: TrainOptions, progress: Progress | None = None, factory: Factory | None = None) -> TrainResult:
    """Train a model into ``opts.out`` (see the module docstring for files and progress).

    Raises:
        SphposeError: any bad input, before anything is written.
    """
    D.check_device(opts.device)
    check_output_dir(opts.out)
    fx = factory or default_factory()
    info = D.init_distributed(opts.device)
    trainer, clean = _Trainer(opts, fx, info, or_null(progress) if info.is_main else NO_PROGRESS), False
    try:
        result = trainer.run()
        clean = True
        return result
    finally:
        if info.enabled:  # the DDP reducer goes before its process group does
            trainer.ddp = None
            gc.collect()
        D.shutdown(info, clean=clean)


class _Trainer:
    def __init__(self, opts: TrainOptions, fx: Factory, info: D.DistInfo, progress: Progress):
        self.opts, self.fx, self.info, self.progress = opts, fx, info, progress
        self.out = Path(opts.out)
        self.ckpt_dir = self.out / "checkpoints"
        self.device = D.device_for(opts.device, info)

    # ---- setup
    def _setup(self) -> dict | None:
        opts, fx = self.opts, self.fx
        self.ds = BopDataset(opts.data)
        cfg = resolve_config(opts, fx)
        latest = self.ckpt_dir / "latest.pt"
        ck = None
        if latest.is_file() and not opts.resume:
            raise SphposeError(f"{self.out}: already holds a run (checkpoints/latest.pt); "
                               "pass --resume to continue it or choose another --out")
        if opts.resume and latest.is_file():
            ck = load_checkpoint(latest)
            check_compatible(ck, latest, profile=cfg.profile)
            old = fx.config_to_dict(fx.config_from_dict(ck["config"]))   # an older file's keys, as read today
            changed = [k for k in diff_configs(old, fx.config_to_dict(cfg)) if k not in RESUMABLE_KEYS]
            if changed:
                raise SphposeError(f"{latest}: --resume with a different config ({', '.join(changed[:4])}); "
                                   "resume with the run's options or train into another --out")
            self.meta = fx.meta_from_dict(ck["meta"])
            check_compatible(ck, latest, signature=dataset_signature(self.ds))
            if hasattr(self.meta, "with_meshes"):   # the models' meshes are the dataset's, never a checkpoint's
                self.meta.with_meshes(self.ds)
        else:
            self.meta = fx.make_meta(self.ds, cfg)
        self.cfg = cfg
        return ck

    def _build(self, ck: dict | None) -> None:
        cfg, info = self.cfg, self.info
        seed = int(cfg.train.seed)
        torch.manual_seed(seed)  # same initial weights on every rank
        model = self.fx.build_model(cfg, self.meta)
        if self.opts.backbone_weights is not None and ck is None:
            from sphpose_cli.model.segmentation import load_backbone_weights

            load_backbone_weights(model, self.opts.backbone_weights)
        model.to(self.device)
        self.model = model
        ids = [self.device.index] if self.device.type == "cuda" else None
        self.ddp = (torch.nn.parallel.DistributedDataParallel(model, device_ids=ids, find_unused_parameters=True)
                    if info.enabled else model)
        self.opt = torch.optim.AdamW(param_groups(model, cfg), lr=float(cfg.train.lr),
                                     weight_decay=float(getattr(cfg.train, "weight_decay", 0.0)))
        train_frames, self.val_frames = train_val_frames(self.ds, cfg)
        self.train_set = PoseDataset(self.ds, [], self.meta, cfg, train=True, frames=train_frames)
        self.sampler = EpochSampler(len(self.train_set), seed, True, info.rank, info.world_size)
        self.bs = batch_size_of(cfg)
        self.workers = workers_of(cfg, self.opts.workers)
        # validation predicts its frames in forked one-thread processes (the same poses) in a single-process
        # run on Linux; predict_frames forks only on the CPU
        forks = not info.enabled and sys.platform.startswith("linux")
        self.val_jobs = min(default_threads(), 4) if forks else 1
        self._plotted = -math.inf
        self.steps_per_epoch = math.ceil(self.sampler.per_rank() / self.bs)
        self.epochs = int(cfg.train.epochs)
        total = self.epochs * self.steps_per_epoch
        budget = int(getattr(cfg.train, "max_steps", 0) or 0)
        if budget > 0:
            total = min(total, budget)
        self.total = total
        warmup = min(int(getattr(cfg.train, "warmup_steps", 0) or max(total // 20, 1)), total)
        schedule = str(getattr(cfg.train, "scheduler", "cosine"))
        if schedule not in ("cosine", "constant"):
            raise SphposeError(f"train.scheduler must be cosine or constant, got {schedule!r}")
        self.sched = torch.optim.lr_scheduler.LambdaLR(self.opt, lambda s: lr_factor(s, total, warmup, schedule))
        self.use_amp = bool(getattr(cfg.train, "amp", False)) and self.device.type == "cuda"
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.use_amp)
        self.epoch, self.epoch_step, self.global_step, self.best = 0, 0, 0, None
        self.sums, self.count = {}, 0  # running loss sums of the current epoch (for its means)
        # time spent training (validation excluded), carried across resumes: the learning
        # curve's x axis. Wall seconds of the loop and CPU seconds of this process.
        self.clock = TrainClock()
        self.object_done = bool((ck or {}).get("object_phase_done", False))  # train.object_steps
        if ck is not None:
            model.load_state_dict(ck["model"])
            self.opt.load_state_dict(ck["optimizer"])
            self.sched.load_state_dict(ck["scheduler"])
            if ck.get("scaler") and self.use_amp:
                self.scaler.load_state_dict(ck["scaler"])
            self.epoch, self.epoch_step, self.global_step = ck["epoch"], ck["epoch_step"], ck["global_step"]
            self.best = ck.get("best_metric")
            self.sums, self.count = dict(ck.get("epoch_sums", {})), int(ck.get("epoch_count", 0))
            self.clock = TrainClock(float(ck.get("train_seconds", 0.0)), float(ck.get("train_cpu_seconds", 0.0)))
            rngs = ck["rng"]
            set_rng_state(rngs[info.rank] if len(rngs) == info.world_size else rngs[0])
        else:
            torch.manual_seed(seed + info.rank)
            np.random.seed(seed + info.rank)
            random.seed(seed + info.rank)
        self.log = MetricsLog(self.out / "metrics.jsonl", enabled=info.is_main)
        self.timed = TimedValidation(cfg.train.val_minutes, self.clock.wall_s / 60) \
            if self.opts.validate and self.val_frames and cfg.train.val_minutes else None
        if ck is not None:
            self.log.truncate_to(self.global_step)
        elif info.is_main and self.log.path.exists():
            self.log.path.unlink()

    def _write_config(self) -> None:
        if not self.info.is_main:
            return
        from sphpose_cli import __version__

        d = self.fx.config_to_dict(self.cfg)
        d.update(world_size=self.info.world_size, config_hash=self.fx.config_hash(self.cfg),
                 sphpose_version=__version__)
        write_json(self.out / "config.json", d)
        if getattr(self.meta, "keypoints", None):  # derived from the dataset: kept with the run
            from sphpose_cli.model.graph.keypoints import KEYPOINTS_FILE, save_keypoints

            save_keypoints(self.out / KEYPOINTS_FILE, self.meta.keypoints)
        write_json(self.out / "run.json", {
            "data": str(Path(self.opts.data).resolve()), "device": self.opts.device,
            "world_size": self.info.world_size, "dataset": dataset_signature(self.ds),
            "train_frames": len(self.train_set), "val_frames": len(self.val_frames),
            "resumed_at_step": self.global_step})

    # ---- checkpoints
    def _state(self, rng: list, epoch: int, epoch_step: int, global_step: int) -> dict:
        return {"model": self.model.state_dict(), "optimizer": self.opt.state_dict(),
                "scheduler": self.sched.state_dict(), "scaler": self.scaler.state_dict() if self.use_amp else None,
                "epoch": epoch, "epoch_step": epoch_step, "global_step": global_step, "rng": rng,
                "config": self.fx.config_to_dict(self.cfg), "meta": self.meta.to_dict(),
                "profile": self.cfg.profile, "dataset": dataset_signature(self.ds),
                "best_metric": self.best, "world_size": self.info.world_size,
                "epoch_sums": dict(self.sums), "epoch_count": self.count,
                "train_seconds": self.clock.wall_s, "train_cpu_seconds": self.clock.cpu_s,
                "object_phase_done": self.object_done}

    def _save(self, epoch: int, epoch_step: int, global_step: int, rng_now: dict | None = None,
              best: bool = False) -> None:
        self.clock.tick()
        rng = D.gather_objects(rng_now or rng_state(), self.info)
        if self.info.is_main:
            state = self._state(rng, epoch, epoch_step, global_step)
            save_checkpoint(self.ckpt_dir / "latest.pt", state)
            if best:
                save_checkpoint(self.ckpt_dir / "best.pt", state)
        D.barrier(self.info)

    # ---- the loop
    def run(self) -> TrainResult:
        ck = self._setup()
        self._build(ck)  # every input is checked by now: the run folder may be created
        status = "finished"
        with removed_on_error(self.out, keep=(self.ckpt_dir / "latest.pt").is_file, enabled=self.info.is_main):
            self._write_config()
            if not self._object_phase():
                return TrainResult("interrupted", 0, 0, self.out, world_size=self.info.world_size, is_main=self.info.is_main)
            self.progress.start(self.total, "train", done=self.global_step)
            with StopFlag() as flag:
                while self.epoch < self.epochs and self.global_step < self.total:
                    status = self._epoch(flag)
                    if status != "epoch_done":
                        break
                    status = "finished"
        return TrainResult(status, self.global_step, self.epoch, self.out, self.best,
                           world_size=self.info.world_size, is_main=self.info.is_main)

    def _object_phase(self) -> bool:
        """The object phase (``engine/object_phase.py``) when the run starts and the network has
        zoom-in branches, then a checkpoint marking it done; False when interrupted (nothing saved)."""
        from sphpose_cli.engine.object_phase import object_phase

        if not (self.cfg.train.object_steps and getattr(self.model, "has_object_phase", False)) \
                or self.object_done or self.global_step > 0:
            return True
        if not object_phase(self.model, self.ds, self.meta, self.cfg, self.train_set, self.progress, self.log,
                            hook=self._timed_validation, workers=self.workers):
            return False
        self.object_done = True
        self._save(0, 0, 0)
        return True

    def _timed_validation(self, object_step: int = 0) -> None:
        if self.timed is not None:
            self.timed.maybe_validate(self, object_step)

    def _should_stop(self, flag: StopFlag) -> bool:
        stop = flag.set or (self.opts.stop_after_steps is not None
                            and self.global_step >= self.opts.stop_after_steps)
        if self.info.enabled:  # every rank must stop at the same step
            t = torch.tensor([1.0 if stop else 0.0])
            torch.distributed.all_reduce(t, op=torch.distributed.ReduceOp.MAX)
            stop = bool(t.item())
        return stop

    def _epoch(self, flag: StopFlag) -> str:
        e, k0 = self.epoch, self.epoch_step
        self.sampler.set_epoch(e, skip=k0 * self.bs)
        loader = make_loader(self.train_set, self.sampler, self.bs, self.workers)
        self.ddp.train()
        if k0 == 0:
            self.sums, self.count = {}, 0
        k = k0
        t_last = time.perf_counter()
        log_every = max(int(getattr(self.cfg.train, "log_every", 10) or 10), 1)
        it = iter(loader)
        while True:
            rng_before, updating = rng_state(), False
            try:
                batch = next(it, None)
                if batch is None:
                    break
                batch = _to_device(batch, self.device)
                with torch.autocast(self.device.type, dtype=torch.float16, enabled=self.use_amp):
                    out = self.ddp(batch)
                loss = out["loss"]
                self.opt.zero_grad(set_to_none=True)
                finite = bool(torch.isfinite(loss.detach()))
                if self.info.enabled:
                    t = torch.tensor([0.0 if finite else 1.0])
                    torch.distributed.all_reduce(t)
                    finite = t.item() == 0
                if finite and loss.requires_grad:
                    self.scaler.scale(loss).backward()
                    clip = float(getattr(self.cfg.train, "grad_clip", 0.0) or 0.0)
                    self.scaler.unscale_(self.opt)
                    if clip > 0:
                        torch.nn.utils.clip_grad_norm_(self.model.parameters(), clip)
                    updating = True
                    self.scaler.step(self.opt)
                    self.scaler.update()
                updating = True
                self.sched.step()
                updating = False
            except KeyboardInterrupt:
                if not updating:  # nothing of this step was applied: save the position before it
                    self._save(e, k, self.global_step, rng_now=rng_before)
                self.epoch, self.epoch_step = e, k
                return "interrupted"
            k += 1
            self.global_step += 1
            now = time.perf_counter()
            scal = {n: float(v.detach()) for n, v in out.items() if n.startswith("loss") and torch.is_tensor(v)}
            scal = D.mean_over_ranks(scal, self.info)
            for n, v in scal.items():
                self.sums[n] = self.sums.get(n, 0.0) + v
            self.count += 1
            ev = {"event": "step", "epoch": e, "epoch_step": k, "global_step": self.global_step, **scal,
                  "lr": self.opt.param_groups[0]["lr"], "finite": finite,
                  "images_per_s": len(batch["frame"]) * self.info.world_size / max(now - t_last, 1e-9),
                  "world_size": self.info.world_size}
            t_last = now
            budget_done = self.global_step >= self.total
            if self.global_step % log_every == 0 or k == self.steps_per_epoch or budget_done:
                self.log.write(ev)
            try:
                self.progress.advance(1, status=f"epoch {e + 1} loss {ev['loss']:.4f} {ev['images_per_s']:.1f} img/s")
            except KeyboardInterrupt:
                self._save(e, k, self.global_step)
                self.epoch, self.epoch_step = e, k
                return "interrupted"
            self._timed_validation()
            if self._should_stop(flag):
                self._save(e, k, self.global_step)
                self.epoch, self.epoch_step = e, k
                return "interrupted" if flag.set else "stopped"
            if budget_done:  # train.max_steps reached: this epoch is the last
                break
        return self._end_epoch(e)

    def _end_epoch(self, e: int) -> str:
        means = {n: v / max(self.count, 1) for n, v in self.sums.items()}
        val_every = int(getattr(self.cfg.train, "val_every", 1) or 0)
        last = e + 1 == self.epochs or self.global_step >= self.total
        self.clock.tick()
        clock = {"train_min": self.clock.wall_s / 60, "train_cpu_min": self.clock.cpu_s / 60}
        metrics = {}
        if self.opts.validate and self.val_frames and (last or (val_every > 0 and (e + 1) % val_every == 0)):
            if self.info.is_main:
                metrics = validate(self.model, self.ds, self.val_frames, self.meta, self.cfg, self.device,
                                   self.out / "val" / f"epoch_{e + 1:03d}", jobs=self.val_jobs)
            metrics = D.broadcast_object(metrics, self.info)
        self.clock.mark()  # validation is not training time
        score = metrics.get("val_add_s_auc")  # best by ALL ADD(-S) AUC
        is_best = score is not None and (self.best is None or score > self.best)
        if is_best:
            self.best = score
        self.epoch, self.epoch_step = e + 1, 0
        ev = {"event": "epoch", "epoch": e + 1, "global_step": self.global_step, **means, **clock, **metrics,
              "best": is_best, "world_size": self.info.world_size}
        self.log.write(ev)
        self._save(e + 1, 0, self.global_step, best=is_best or (self.best is None and last))
        if self.info.is_main and (last or time.monotonic() - self._plotted > 60):   # ~1 s a plot
            plot_loss_curve(self.log.path, self.out / "loss_curve.png")
            self._plotted = time.monotonic()
            if metrics:
                write_learning_curve(self.log.path, self.out / "learning_curve.csv", self.out / "learning_curve.png")
        val = ""
        if ev.get("val_add_s_auc") is not None:
            val = f"  val ADD-S AUC {ev['val_adds_auc']:.1f}  ADD(-S) AUC {ev['val_add_s_auc']:.1f}"
            if ev.get("rot_coarse_med_deg") is not None:
                val += f"  R_coarse median {ev['rot_coarse_med_deg']:.1f}°"
            val += "  (best)" if is_best else ""
        self.progress.message(f"epoch {ev['epoch']}: loss {ev.get('loss', float('nan')):.4f}{val}")
        return "epoch_done"
