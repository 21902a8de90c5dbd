"""Frames predicted in worker processes (``sphpose infer --jobs N``, CPU only).

The per-object stage after the networks (voting, fitting, ICP, the verification of rotation
hypotheses) is numpy on one core; a split's frames are independent (each ``predict`` call seeds
its own generator), so N processes of one thread each predict the same poses N-fold faster on N
cores. The workers are a :class:`torch.utils.data.DataLoader`'s (forked: the model is shared
copy-on-write, nothing is pickled but the detections), which also keeps the frames in order.
"""

from __future__ import annotations

import time

import torch
from torch.utils.data import DataLoader, Dataset


class _PredictedFrames(Dataset):
    """Item ``i``: frame ``i`` of ``dataset`` through ``model.predict``, as
    ``(frame key, detections, seconds)``; seconds: the network alone, as :func:`predict_frames`."""

    def __init__(self, model, dataset, oracle_masks: bool, use_depth: bool):
        self.model, self.dataset = model, dataset
        self.oracle_masks, self.use_depth = oracle_masks, use_depth

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, i: int):
        from sphpose_cli.data.loader import collate

        b = collate([self.dataset[i]])
        depth = b["depth"] if self.use_depth else None
        gt = b["instances"] if self.oracle_masks else None
        t0 = time.perf_counter()
        with torch.no_grad():
            dets = self.model.predict(b["rgb"], depth, b["K"], gt_instances=gt)[0]
        return b["frame"][0], list(dets), time.perf_counter() - t0


def _one_thread(_worker_id: int) -> None:
    torch.set_num_threads(1)


def _as_is(item):
    return item


def predicted_frames(model, dataset, jobs: int, oracle_masks: bool, use_depth: bool):
    """Yield ``(frame key, detections, seconds)`` for every frame of ``dataset``, in order, from
    ``jobs`` (≥ 2) worker processes of one thread each. The model must be on the CPU."""
    loader = DataLoader(_PredictedFrames(model, dataset, oracle_masks, use_depth), batch_size=None,
                        shuffle=False, num_workers=int(jobs), worker_init_fn=_one_thread, collate_fn=_as_is,
                        multiprocessing_context="fork", prefetch_factor=2)
    yield from loader
