"""The object stage's output (``PoseNet._objects``' dict) cut to its first objects: the graph stage runs on
the first ``model.max_graph_instances`` of a training step's objects only."""

from __future__ import annotations

import torch


def first_objects(out: dict, n: int, per_object_taps: bool) -> dict:
    """The object stage's per-object entries (tensors with a leading N, the rotation head's dict) cut to the first
    ``n`` objects; the taps too when they are per-object crops (else they cover whole images); other entries as
    they are."""
    res = {}
    for k, v in out.items():
        if k == "rot_out":
            res[k] = {a: (b[:n] if torch.is_tensor(b) else b) for a, b in v.items()}
        elif k == "taps":
            res[k] = [t[:n] for t in v] if per_object_taps else v
        elif torch.is_tensor(v):
            res[k] = v[:n]
        else:
            res[k] = v
    return res
