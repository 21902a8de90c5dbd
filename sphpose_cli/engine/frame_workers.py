"""One frame through the network (``sphpose infer``), and a split's frames in worker processes
(``sphpose infer --jobs N``, CPU only).

The per-object stage after the networks (voting, fitting, ICP, the verification of rotation
hypotheses) is numpy on one core; a split's frames are independent (each ``predict`` call seeds
its own generator), so N processes of one thread each predict the same poses N-fold faster on N
cores. The workers are a :class:`torch.utils.data.DataLoader`'s (forked: the model is shared
copy-on-write, nothing is pickled but the detections; the loader sets one thread per worker),
which also keeps the frames in order.
"""

from __future__ import annotations

import time

import torch
from torch.utils.data import DataLoader, Dataset


class PredictedFrames(Dataset):
    """Item ``i``: frame ``i`` of a :class:`~sphpose_cli.data.loader.PoseDataset` through
    ``model.predict`` on ``device``, as ``(frame key, detections, seconds)``; seconds: the network
    alone (not the image reading), CUDA synchronised.

    Args:
        oracle_masks: pass the GT instances (the network then uses GT masks);
        use_depth: False feeds ``depth=None`` (the RGB-only path).
    """

    def __init__(self, model, dataset, device, oracle_masks: bool, use_depth: bool):
        self.model, self.dataset, self.device = model, dataset, device
        self.oracle_masks, self.use_depth = oracle_masks, use_depth

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, i: int):
        from sphpose_cli.data.loader import collate

        b, dev = collate([self.dataset[i]]), self.device
        depth = b["depth"].to(dev) if self.use_depth else None
        gt = b["instances"] if self.oracle_masks else None
        if dev.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        with torch.no_grad():
            dets = self.model.predict(b["rgb"].to(dev), depth, b["K"].to(dev), gt_instances=gt)[0]
        if dev.type == "cuda":
            torch.cuda.synchronize()
        return b["frame"][0], list(dets), time.perf_counter() - t0


def _as_is(item):
    return item


def in_workers(frames: PredictedFrames, jobs: int):
    """Yield ``frames``' items in order from ``jobs`` (≥ 2) forked worker processes of one thread
    each (the model on the CPU)."""
    yield from DataLoader(frames, batch_size=None, shuffle=False, num_workers=int(jobs), collate_fn=_as_is,
                          multiprocessing_context="fork")
