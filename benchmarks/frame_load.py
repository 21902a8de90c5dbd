"""How long one augmented training frame of the mini recipe takes to load (decode, ground truth, rolls,
colour jitter), in this process on one thread: ms a frame over 100 frames after 5 warm-up ones.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/frame_load.py [frames]

Needs ``datasets/synthetic-mini`` (``make demo`` renders it). Compare two trees by running it in each in
turn, several times (docs/network.md, "Speed (CPU)").
"""
import sys
import time

import torch

from sphpose_cli.config import load_config
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset
from sphpose_cli.engine.validate import train_val_frames
from sphpose_cli.model.meta import DatasetMeta


def main(n: int) -> None:
    torch.set_num_threads(1)
    cfg = load_config("mini")
    ds = BopDataset("datasets/synthetic-mini")
    frames, _ = train_val_frames(ds, cfg)
    train_set = PoseDataset(ds, [], DatasetMeta.from_dataset(ds), cfg, train=True, frames=frames)
    for i in range(5):
        train_set[i]
    t0 = time.perf_counter()
    for i in range(n):
        train_set[i % len(train_set)]
    print(f"{(time.perf_counter() - t0) / n * 1000:.2f} ms a frame ({n} frames)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)
