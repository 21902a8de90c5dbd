"""Validation during training: which frames, and scoring them with the evaluator.

Frames: the dataset's ``val`` role when it has one; otherwise a fixed, seeded hold-out of the
training frames (``VAL_HOLDOUT`` of them, at most a fifth), removed from training — never the
test split, which the user's final table is computed on.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sphpose_cli.data.loader import Frame, split_frames
from sphpose_cli.errors import SphposeError

VAL_HOLDOUT = 24
VAL_SEED = 12345


def train_val_frames(ds, cfg) -> tuple[list[Frame], list[Frame]]:
    """(training frames, validation frames) of a dataset (see module docstring)."""
    train_splits = ds.split_role("train")
    if not train_splits:
        raise SphposeError(f"{ds.root}: no training split (expected a train* folder or dataset.json splits)")
    train = split_frames(ds, train_splits)
    if not train:
        raise SphposeError(f"{ds.root}: training split(s) {', '.join(train_splits)} hold no frames")
    val_splits = [s for s in ds.split_role("val") if s not in train_splits]
    val = split_frames(ds, val_splits) if val_splits else []
    if val or len(train) < 5:
        return train, val
    n = min(VAL_HOLDOUT, len(train) // 5)
    pick = set(np.random.default_rng(VAL_SEED).permutation(len(train))[:n].tolist())
    return [f for i, f in enumerate(train) if i not in pick], [f for i, f in enumerate(train) if i in pick]


def validate(model, ds, frames: list[Frame], meta, cfg, device, out_dir: Path) -> dict:
    """Predict ``frames``, score them with the evaluator into ``out_dir``; RNG states untouched.

    Returns:
        {"val_adds_auc": ALL ADD-S AUC (%), "val_add_s_auc": ALL ADD(-S) AUC (%), "val_frames": n}
    """
    import random

    import torch

    from sphpose_cli.engine.infer import predict_frames, score_predictions
    from sphpose_cli.data.loader import PoseDataset

    np_state, py_state = np.random.get_state(), random.getstate()
    was_training = model.training
    try:
        with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []):
            model.eval()
            dataset = PoseDataset(ds, [], meta, cfg, train=False, frames=frames)
            preds = predict_frames(model, dataset, device, oracle_masks=bool(cfg.model.oracle_masks))
            scores = score_predictions(ds, frames, preds, Path(out_dir))
    finally:
        np.random.set_state(np_state)
        random.setstate(py_state)
        model.train(was_training)
    return {"val_adds_auc": scores["adds_auc"], "val_add_s_auc": scores["add_s_auc"], "val_frames": len(frames)}
