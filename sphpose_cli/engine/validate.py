"""Validation during training: which frames, scoring them with the evaluator, and the rotation
head's own metric.

Frames: the dataset's ``val`` role when it has one; otherwise a fixed, seeded hold-out of the
training frames (``VAL_HOLDOUT`` of them, at most a fifth), removed from training — never the
test split, which the user's final table is computed on.

The head's metric (issue #13 item 3): the median over the validation detections of the
symmetry-aware geodesic error of ``R_coarse`` (:func:`coarse_rotation_errors`), degrees.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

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


def validate(model, ds, frames: list[Frame], meta, cfg, device, out_dir: Path, jobs: int = 1) -> dict:
    """Predict ``frames`` (in ``jobs`` processes on the CPU, ``engine.infer.predict_frames``), score
    them with the evaluator into ``out_dir``; RNG states untouched.

    Returns:
        {"val_adds_auc": ALL ADD-S AUC (%), "val_add_s_auc": ALL ADD(-S) AUC (%), "val_frames": n,
        "rot_coarse_med_deg": median symmetry-aware error of the coarse rotation, degrees (None
        without a detection that matches a GT instance)}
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
            preds = predict_frames(model, dataset, device, oracle_masks=bool(cfg.model.oracle_masks), jobs=jobs)
            scores = score_predictions(ds, frames, preds, Path(out_dir))
    finally:
        np.random.set_state(np_state)
        random.setstate(py_state)
        model.train(was_training)
    err = coarse_rotation_errors(ds, preds)
    return {"val_adds_auc": scores["adds_auc"], "val_add_s_auc": scores["add_s_auc"], "val_frames": len(frames),
            "rot_coarse_med_deg": float(np.degrees(np.median(err))) if len(err) else None}


def coarse_rotation_errors(ds, preds) -> np.ndarray:
    """Symmetry-aware geodesic error of each detection's ``R_coarse``, radians (n,) float64.

    Each detection (``engine.infer.FramePrediction``) is matched to the GT instance of its object
    in its frame whose translation is nearest its ``t_m2c``; detections of objects absent from
    the frame's GT are skipped. The error is :func:`sphpose_cli.model.symmetry.symmetric_angle`
    with the object's ``models_info`` symmetries for objects flagged symmetric (the ADD(-S) set),
    plain geodesic otherwise (also for flagged objects that list no symmetries).
    """
    from sphpose_cli.model.symmetry import SymmetryGroup, symmetric_angle

    groups: dict[int, SymmetryGroup] = {}
    out = []
    for fp in preds:
        split, scene, im = fp.frame
        gts = ds.scene_gt(split, int(scene)).get(int(im), [])
        for d in fp.detections:
            mine = [g for g in gts if g.obj_id == int(d.obj_id)]
            if not mine:
                continue
            g = min(mine, key=lambda g: float(np.linalg.norm(g.t_m2c - np.asarray(d.t_m2c))))
            oid = int(d.obj_id)
            if oid not in groups:
                info = ds.objects[oid]
                groups[oid] = SymmetryGroup.from_bop(info.symmetries_discrete if info.symmetric else [],
                                                     info.symmetries_continuous if info.symmetric else [])
            R = torch.as_tensor(np.asarray(d.R_coarse, np.float64))[None]
            out.append(float(symmetric_angle(R, torch.as_tensor(g.R_m2c, dtype=torch.float64)[None],
                                             groups[oid])[0]))
    return np.asarray(out, np.float64)
