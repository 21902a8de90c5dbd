"""Where an object-phase step of the mini recipe spends its time (docs/network.md, "Speed (CPU)").

Builds the mini network (seed 0, untrained), caches the crops of 100 training frames, then times
12 steps (after 3 warm-up steps) of: the crops' CNN and heads forward, + backward, loading 8
augmented segmentation frames, the segmentation forward and backward; then a ``torch.profiler``
table of 3 object forward/backward passes grouped by input shape.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/object_step_profile.py [section.key=value ...]

Needs ``datasets/synthetic-mini`` (``make demo`` renders it).
"""
import time, sys, torch, numpy as np
from sphpose_cli.config import load_config
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.model.meta import DatasetMeta
from sphpose_cli.model.network import build_model
from sphpose_cli.engine.object_phase import build_crop_cache, object_phase_losses, _seg_batches
from sphpose_cli.model.seg_loss import seg_loss
from sphpose_cli.engine.validate import train_val_frames
torch.set_num_threads(2)
cfg = load_config("mini", overrides=sys.argv[1:])
ds = BopDataset("datasets/synthetic-mini")
meta = DatasetMeta.from_dataset(ds)
torch.manual_seed(0)
model = build_model(cfg, meta)
tr, _ = train_val_frames(ds, cfg)
train_set = PoseDataset(ds, [], meta, cfg, train=True, frames=tr)
plain = PoseDataset(ds, [], meta, cfg, train=False, frames=tr[:100])
t0 = time.perf_counter(); cache = build_crop_cache(model, plain); print("cache 100 frames", time.perf_counter() - t0)
frames = _seg_batches(train_set, 8, 0)
opt = torch.optim.AdamW(model.parameters(), 1e-3)
rng = np.random.default_rng(0)
T = {"load": 0, "obj_fb": 0, "seg_f": 0, "seg_b": 0, "obj_f": 0}
for step in range(15):
    idx = torch.from_numpy(rng.choice(len(cache), 64, replace=False)); theta = torch.zeros(64)
    a = time.perf_counter(); out = object_phase_losses(model, cache, idx, theta); b = time.perf_counter()
    out["loss"].backward(); c = time.perf_counter()
    batch = next(frames); d = time.perf_counter()
    logits = model.segment(batch["rgb"], batch["depth"])["logits"]; l = seg_loss(logits, batch["label"], 1.0); e = time.perf_counter()
    l.backward(); f = time.perf_counter()
    opt.step(); opt.zero_grad()
    if step >= 3:
        T["obj_f"] += b - a; T["obj_fb"] += c - a; T["load"] += d - c; T["seg_f"] += e - d; T["seg_b"] += f - e
print({k: round(v / 12, 3) for k, v in T.items()})
from torch.profiler import profile, ProfilerActivity
with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
    for _ in range(3):
        out = object_phase_losses(model, cache, idx, theta); out["loss"].backward()
print(prof.key_averages(group_by_input_shape=True).table(sort_by="self_cpu_time_total", row_limit=14))
