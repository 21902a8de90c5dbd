"""Training images/s and inference ms per frame, split by stage, at the mini and small profiles (CPU).

Data: ``datasets/synthetic-<profile>`` when prepared, else a few frames rendered for the bench
into ``datasets/_bench/`` (git-ignored). The network is freshly initialised (speed does not depend on the
weights, except through how many objects are detected), so inference uses the ground-truth
masks (``oracle_masks``): every object of the frame goes through every stage, as with a trained
network. Goal (issue #7): ``small`` inference under 1 s per frame on 2 cores.

Run: ``python benchmarks/bench_pipeline.py [mini] [small] [--train-steps N] [--frames N]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._common import write_result  # noqa: E402


def _arg(name: str, default: int) -> int:
    return int(sys.argv[sys.argv.index(name) + 1]) if name in sys.argv else default


def dataset_for(profile: str) -> Path:
    """The prepared synthetic set of this profile, else a small rendered stand-in (cached)."""
    full = ROOT / "datasets" / f"synthetic-{profile}"
    if (full / "dataset.json").is_file():
        return full
    from sphpose_cli.data.synthetic.prepare import prepare_synthetic

    out = ROOT / "datasets" / "_bench" / f"synthetic-{profile}"
    prepare_synthetic(out, profile=profile, limit_frames=6, limit_scenes=2)
    return out


def bench_profile(profile: str, train_steps: int, frames: int) -> dict:
    import numpy as np
    import torch

    from sphpose_cli.config import load_config
    from sphpose_cli.data.bop import BopDataset
    from sphpose_cli.data.loader import EpochSampler, PoseDataset, collate, make_loader
    from sphpose_cli.model.meta import DatasetMeta
    from sphpose_cli.model.network import STAGES, build_model

    data = dataset_for(profile)
    ds = BopDataset(data)
    cfg = load_config(profile)
    meta = DatasetMeta.from_dataset(ds, num_keypoints=cfg.graph.num_keypoints)
    torch.manual_seed(0)
    t0 = time.perf_counter()
    model = build_model(cfg, meta)
    t_build = time.perf_counter() - t0
    # ---- training throughput (loader in the main process: the network's cost alone)
    train = PoseDataset(ds, ds.split_role("train"), meta, cfg, train=True)
    sampler = EpochSampler(len(train), seed=0)
    bs = cfg.train.batch_size
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.train.lr)
    model.train()
    times = []

    def batches():  # as many epochs as the timed steps need
        for epoch in range(10 ** 6):
            sampler.set_epoch(epoch)
            yield from make_loader(train, sampler, bs, 0)

    for i, batch in enumerate(batches()):
        if i > train_steps:
            break
        t0 = time.perf_counter()
        loss = model(batch)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i > 0:  # the first step includes one-off set-up
            times.append((time.perf_counter() - t0, len(batch["frame"])))
    imgs_s = sum(n for _, n in times) / sum(t for t, _ in times)
    # ---- inference per frame, per stage
    test = PoseDataset(ds, ds.split_role("test"), meta, cfg, train=False)
    cfg.model.oracle_masks = True
    model.eval()
    per_stage = {s: [] for s in STAGES}
    totals, n_obj = [], []
    for i in range(min(frames + 1, len(test))):
        b = collate([test[i]])
        t0 = time.perf_counter()
        dets = model.predict(b["rgb"], b["depth"], b["K"], gt_instances=b["instances"])[0]
        dt = time.perf_counter() - t0
        if i == 0:
            continue
        totals.append(dt)
        n_obj.append(len(dets))
        for s in STAGES:
            vals = [d.timings.get(s, 0.0) for d in dets]
            per_stage[s].append((vals[0] if s == "segmentation" and vals else sum(vals)))
    W, H = meta.image_size
    row = {"profile": profile, "image": f"{W}x{H}", "build_s": t_build, "train_batch": bs,
           "train_img_per_s": imgs_s, "infer_ms_per_frame": 1000 * float(np.mean(totals)),
           "objects_per_frame": float(np.mean(n_obj))}
    for s in STAGES:
        row[f"{s}_ms"] = 1000 * float(np.mean(per_stage[s])) if per_stage[s] else 0.0
    return row


def main() -> None:
    import torch

    profiles = [p for p in ("mini", "small") if p in sys.argv] or ["mini", "small"]
    steps, frames = _arg("--train-steps", 3), _arg("--frames", 5)
    rows = [bench_profile(p, steps, frames) for p in profiles]
    write_result("pipeline", "python benchmarks/bench_pipeline.py " + " ".join(sys.argv[1:]), rows,
                 notes=f"torch threads {torch.get_num_threads()}; training: {steps} timed steps after one "
                       f"warm-up (forward + backward + AdamW, main-process loading); inference: mean of "
                       f"{frames} test frames after one warm-up, GT masks, stage times from Detection.timings "
                       "(segmentation per image, the other stages summed over the frame's objects). "
                       "Goal: small inference < 1000 ms per frame on 2 cores.")


if __name__ == "__main__":
    main()
