"""Checkpoints: model + optimizer + scheduler + scaler + RNG states + position, written atomically.

A checkpoint is one ``torch.save`` dict (format ``CKPT_FORMAT``)::

    {"format": 1, "model": state_dict, "optimizer": ..., "scheduler": ..., "scaler": ... | None,
     "epoch": e, "epoch_step": k, "global_step": s,   # the next step to run is step k of epoch e
     "rng": [per-rank {"torch", "numpy", "python", "cuda"}], "config": config dict,
     "meta": DatasetMeta.to_dict(), "profile": str, "dataset": {"root", "name", "obj_ids", "names"},
     "best_metric": float | None, "world_size": int}

``check_compatible`` turns a checkpoint that belongs to another dataset or profile into a
one-line :class:`SphposeError`.
"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import torch

from sphpose_cli.errors import InputError, SphposeError
from sphpose_cli.utils.atomic import atomic_path

CKPT_FORMAT = 1


def rng_state() -> dict:
    """This process's RNG states (torch CPU, CUDA if initialised, numpy global, python)."""
    st = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        st["cuda"] = torch.cuda.get_rng_state_all()
    return st


def set_rng_state(st: dict) -> None:
    """Restore states saved by :func:`rng_state`."""
    torch.set_rng_state(st["torch"])
    np.random.set_state(st["numpy"])
    random.setstate(st["python"])
    if "cuda" in st and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(st["cuda"])


def save_checkpoint(path: str | Path, state: dict) -> None:
    """Atomically ``torch.save`` ``state`` (with ``format``) to ``path``."""
    state = dict(state, format=CKPT_FORMAT)
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def load_checkpoint(path: str | Path) -> dict:
    """Load a checkpoint onto the CPU; missing or unreadable → :class:`InputError`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "checkpoint not found")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many types for a corrupt file
        raise InputError(path, f"cannot read checkpoint ({type(exc).__name__}: {str(exc)[:80]})") from None
    if not isinstance(ck, dict) or ck.get("format") != CKPT_FORMAT or "model" not in ck:
        raise InputError(path, "not a sphpose checkpoint (missing format/model keys)")
    return ck


def dataset_signature(ds) -> dict:
    """What a checkpoint records of its dataset: root, name, object ids and names (dataset order)."""
    name = ds.manifest.name if getattr(ds, "manifest", None) and ds.manifest.name else ds.root.name
    return {"root": str(ds.root), "name": name, "obj_ids": [int(i) for i in ds.obj_ids],
            "names": [str(ds.name(i)) for i in ds.obj_ids]}


def check_compatible(ck: dict, path: str | Path, *, signature: dict | None = None,
                     profile: str | None = None) -> None:
    """Refuse a checkpoint trained on other objects or with another profile.

    Args:
        ck: a loaded checkpoint.
        path: its file (named in the message).
        signature: :func:`dataset_signature` of the dataset about to be used, or None.
        profile: the profile requested, or None (not checked).
    Raises:
        SphposeError: one line saying what differs.
    """
    theirs = ck.get("dataset", {})
    if signature is not None and [int(i) for i in theirs.get("obj_ids", [])] != signature["obj_ids"]:
        raise SphposeError(
            f"{path}: checkpoint was trained on dataset {theirs.get('name', '?')!r} with objects "
            f"{theirs.get('obj_ids')}, but {signature['name']!r} has objects {signature['obj_ids']}")
    if profile is not None and ck.get("profile") not in (None, profile):
        raise SphposeError(f"{path}: checkpoint uses profile {ck.get('profile')!r}, not {profile!r} "
                           f"(drop --profile or train a new run)")
