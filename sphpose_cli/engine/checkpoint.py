"""Checkpoints: model + optimizer + scheduler + scaler + RNG states + position, written atomically.

A checkpoint is one ``torch.save`` dict (format ``CKPT_FORMAT``)::

    {"format": 2, "model": state_dict, "optimizer": ..., "scheduler": ..., "scaler": ... | None,
     "epoch": e, "epoch_step": k, "global_step": s,   # the next step to run is step k of epoch e
     "rng": [per-rank {"torch", "numpy", "python", "cuda"}], "config": config dict,
     "meta": DatasetMeta.to_dict(), "profile": str, "dataset": {"root", "name", "obj_ids", "names"},
     "best_metric": float | None, "world_size": int}

``check_compatible`` turns a checkpoint that belongs to another dataset or profile into a
one-line :class:`SphposeError`.

A run folder is data, not code: the file holds only what ``torch.load(weights_only=True)``
accepts (tensors, plain containers, numbers, strings). On disk the RNG states are tensors and
``config``, ``meta`` and ``dataset`` are JSON strings (:func:`encode_state`); loading decodes them
back (:func:`decode_state`), so callers see the dict above. A file whose pickle needs anything
else (a class, a function, a numpy array) is refused in one line and nothing of it runs.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import torch

from sphpose_cli.errors import InputError, SphposeError
from sphpose_cli.utils.atomic import atomic_path

CKPT_FORMAT = 2
#: Entries stored as JSON text (plain data that callers read as dicts).
JSON_KEYS = ("config", "meta", "dataset")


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


def _encode_rng(st: dict) -> dict:
    """RNG states as tensors and numbers only (what ``weights_only=True`` loads)."""
    name, key, pos, has_gauss, cached = st["numpy"]
    version, internal, gauss_next = st["python"]
    out = {"torch": st["torch"],
           "numpy": {"bit_generator": str(name), "key": torch.from_numpy(np.asarray(key, dtype=np.int64)),
                     "pos": int(pos), "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
           "python": {"version": int(version), "internal": torch.tensor(list(internal), dtype=torch.int64),
                      "gauss_next": gauss_next}}
    if "cuda" in st:
        out["cuda"] = list(st["cuda"])
    return out


def _decode_rng(st: dict) -> dict:
    """Inverse of :func:`_encode_rng`: the states :func:`set_rng_state` takes."""
    n, p = st["numpy"], st["python"]
    out = {"torch": st["torch"],
           "numpy": (n["bit_generator"], n["key"].numpy().astype(np.uint32), int(n["pos"]), int(n["has_gauss"]),
                     float(n["cached_gaussian"])),
           "python": (int(p["version"]), tuple(int(x) for x in p["internal"].tolist()), p["gauss_next"])}
    if "cuda" in st:
        out["cuda"] = st["cuda"]
    return out


def encode_state(state: dict) -> dict:
    """A checkpoint dict as stored: RNG states as tensors, :data:`JSON_KEYS` as JSON text."""
    out = dict(state, format=CKPT_FORMAT)
    if "rng" in out:
        out["rng"] = [_encode_rng(r) for r in out["rng"]]
    for k in JSON_KEYS:
        if k in out:
            out[k] = json.dumps(out[k])
    return out


def decode_state(ck: dict) -> dict:
    """Inverse of :func:`encode_state`."""
    ck = dict(ck)
    if "rng" in ck:
        ck["rng"] = [_decode_rng(r) for r in ck["rng"]]
    for k in JSON_KEYS:
        if isinstance(ck.get(k), str):
            ck[k] = json.loads(ck[k])
    return ck


def save_checkpoint(path: str | Path, state: dict) -> None:
    """Atomically ``torch.save`` ``state`` (encoded by :func:`encode_state`) to ``path``."""
    state = encode_state(state)
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def load_checkpoint(path: str | Path) -> dict:
    """Load a checkpoint onto the CPU with ``weights_only=True`` (no code in the file runs).

    Missing or unreadable file, or one whose pickle needs more than tensors and plain data →
    :class:`InputError` (one line).
    """
    import pickle

    path = Path(path)
    if not path.is_file():
        raise InputError(path, "checkpoint not found")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        if "Unsupported global" in str(exc) or "Unsupported class" in str(exc):
            raise InputError(path, "refused: the checkpoint holds objects other than tensors and plain data "
                                   "(loading it could run code); only sphpose checkpoints of this version "
                                   "are read") from None
        raise InputError(path, "cannot read checkpoint (not a torch.save file, or corrupt)") from None
    except Exception as exc:  # torch raises many types for a corrupt file
        msg = str(exc).strip().splitlines()[0][:80] if str(exc).strip() else ""
        raise InputError(path, f"cannot read checkpoint ({type(exc).__name__}: {msg})") from None
    if not isinstance(ck, dict) or ck.get("format") != CKPT_FORMAT or "model" not in ck:
        raise InputError(path, f"not a sphpose checkpoint of format {CKPT_FORMAT} (missing format/model keys)")
    try:
        return decode_state(ck)
    except (KeyError, TypeError, ValueError, AttributeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"malformed sphpose checkpoint ({type(exc).__name__}: {exc})") from None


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
