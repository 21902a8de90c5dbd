"""Where an object-phase step of a CPU profile spends its time (docs/network.md, "Speed (CPU)").

Builds the profile's network (``--profile``, mini unless told; seed 0, untrained), caches the
crops of 100 training frames, then times 12 steps (after 3 warm-up steps) of: the crops' CNN and
heads forward, + backward, loading ``train.object_seg_frames`` augmented segmentation frames, the segmentation forward and backward
(``model.max_train_instances`` crops a step, as ``engine/object_phase.py``); then a
``torch.profiler`` table of 3 object forward/backward passes grouped by input shape.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/object_step_profile.py [--profile small] [--timed N] \
        [--no-profile] [section.key=value ...]

``--timed N`` times N steps instead of 12; ``--no-profile`` skips the profiler's table (to compare
two trees, run it in each in turn, several times: this machine's speed drifts by ±15 % in minutes).

Needs ``datasets/synthetic-<profile>`` (``make demo`` renders the mini one, ``make small`` the small one).
"""
import argparse
import sys
import time

import numpy as np
import torch
from torch.profiler import ProfilerActivity, profile

from sphpose_cli.config import load_config
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.object_phase import _seg_batches, build_crop_cache, object_phase_losses
from sphpose_cli.engine.validate import train_val_frames
from sphpose_cli.model.meta import DatasetMeta
from sphpose_cli.model.network import build_model
from sphpose_cli.model.seg_loss import seg_loss

WARMUP, TIMED = 3, 12


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description="time object-phase steps of a CPU profile's recipe")
    parser.add_argument("--profile", choices=("mini", "small"), default="mini", help="the profile and its dataset")
    parser.add_argument("--timed", type=int, default=TIMED, help="steps timed after the warm-up")
    parser.add_argument("--no-profile", action="store_true", help="skip the torch.profiler table")
    args, overrides = parser.parse_known_args(argv)
    timed, show_profile = args.timed, not args.no_profile
    torch.set_num_threads(2)
    cfg = load_config(args.profile, overrides=overrides)
    ds = BopDataset(f"datasets/synthetic-{args.profile}")
    meta = DatasetMeta.from_dataset(ds)
    torch.manual_seed(0)
    model = build_model(cfg, meta)
    frames, _ = train_val_frames(ds, cfg)
    train_set = PoseDataset(ds, [], meta, cfg, train=True, frames=frames)
    t0 = time.perf_counter()
    cache = build_crop_cache(model, PoseDataset(ds, [], meta, cfg, train=False, frames=frames[:100]))
    print(f"crops of 100 frames cached in {time.perf_counter() - t0:.1f} s")
    seg_frames = _seg_batches(train_set, int(cfg.train.object_seg_frames) or 8, 0)
    bs = min(int(cfg.model.max_train_instances) or 64, len(cache))
    opt = torch.optim.AdamW(model.parameters(), 1e-3)
    rng = np.random.default_rng(0)
    spent = dict.fromkeys(("objects_forward", "objects_forward_backward", "load_frames", "seg_forward",
                           "seg_backward"), 0.0)
    for step in range(WARMUP + timed):
        idx, theta = torch.from_numpy(rng.choice(len(cache), bs, replace=False)), torch.zeros(bs)
        t = [time.perf_counter()]
        out = object_phase_losses(model, cache, idx, theta)
        t.append(time.perf_counter())
        out["loss"].backward()
        t.append(time.perf_counter())
        batch = next(seg_frames)
        t.append(time.perf_counter())
        loss = seg_loss(model.segment(batch["rgb"], batch["depth"])["logits"], batch["label"], cfg.loss.seg_dice)
        t.append(time.perf_counter())
        loss.backward()
        t.append(time.perf_counter())
        opt.step()
        opt.zero_grad()
        if step >= WARMUP:
            for key, dt in zip(spent, (t[1] - t[0], t[2] - t[0], t[3] - t[2], t[4] - t[3], t[5] - t[4])):
                spent[key] += dt
    print("seconds a step: " + ", ".join(f"{k} {v / timed:.3f}" for k, v in spent.items()))
    if not show_profile:
        return
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        for _ in range(3):
            object_phase_losses(model, cache, idx, theta)["loss"].backward()
    print(prof.key_averages(group_by_input_shape=True).table(sort_by="self_cpu_time_total", row_limit=14))


if __name__ == "__main__":
    main(sys.argv[1:])
