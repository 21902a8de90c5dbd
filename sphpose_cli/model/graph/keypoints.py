"""Object keypoints (PVN3D's convention): K farthest-point-sampled model vertices + bbox centre.

Stored with the dataset's models as ``models/sphpose_keypoints.json`` in millimetres (the BOP
boundary), so that training and evaluation use the same points::

    {"unit": "mm", "num_fps": 8,
     "layout": "rows 0..K-1 farthest-point-sampled model vertices, row K the bbox centre",
     "objects": {"1": [[x, y, z], ...], ...}}
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sphpose_cli.errors import InputError
from sphpose_cli.utils.atomic import write_json

KEYPOINTS_FILE = "sphpose_keypoints.json"
_LAYOUT = "rows 0..K-1 farthest-point-sampled model vertices, row K the bbox centre"


def farthest_point_sampling(pts: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Greedy farthest-point sampling from a random (seeded) start vertex.

    Args:
        pts: (N, 3) points (any unit), N ≥ k.
        k: number of points to pick.
        rng: numpy Generator choosing the first point (PVN3D seeds it from the clock; we don't).
    Returns:
        (k,) int64 indices into ``pts``; each is the farthest from all earlier picks.
    """
    pts = np.asarray(pts, dtype=np.float64)
    if len(pts) < k:
        raise ValueError(f"farthest_point_sampling: {len(pts)} points < k={k}")
    idx = np.empty(k, dtype=np.int64)
    idx[0] = rng.integers(len(pts))
    d = np.linalg.norm(pts - pts[idx[0]], axis=1)
    for i in range(1, k):
        idx[i] = int(np.argmax(d))
        d = np.minimum(d, np.linalg.norm(pts - pts[idx[i]], axis=1))
    return idx


def bbox_centre(pts: np.ndarray) -> np.ndarray:
    """Centre of the axis-aligned bounding box of (N, 3) points, (3,)."""
    return 0.5 * (pts.min(axis=0) + pts.max(axis=0))


def object_keypoints(vertices_m: np.ndarray, num_fps: int = 8, seed: int = 0) -> np.ndarray:
    """An object's K + 1 keypoints: FPS model vertices, then the bbox centre.

    Args:
        vertices_m: (N, 3) model vertices, metres, model frame.
        num_fps: K (paper / PVN3D: 8).
        seed: FPS start seed; same seed and mesh → same keypoints.
    Returns:
        (K+1, 3) float64 metres, model frame.
    """
    idx = farthest_point_sampling(vertices_m, num_fps, np.random.default_rng(seed))
    return np.concatenate([np.asarray(vertices_m, np.float64)[idx], bbox_centre(vertices_m)[None]])


def save_keypoints(path: str | Path, keypoints_m: dict[int, np.ndarray]) -> None:
    """Write ``{obj_id: (K+1, 3) metres}`` to JSON in millimetres (atomic).

    Args:
        path: usually ``<dataset>/models/sphpose_keypoints.json``.
        keypoints_m: object id → (K+1, 3) metres, model frame; all with the same K.
    """
    sizes = {np.asarray(v).shape for v in keypoints_m.values()}
    if len(sizes) > 1 or any(len(s) != 2 or s[1] != 3 for s in sizes):
        raise ValueError(f"keypoints must all be (K+1, 3), got shapes {sizes}")
    num_fps = (sizes.pop()[0] - 1) if keypoints_m else 0
    objects = {str(int(k)): np.round(np.asarray(v, np.float64) * 1000.0, 6).tolist()
               for k, v in sorted(keypoints_m.items())}
    write_json(path, {"unit": "mm", "num_fps": num_fps, "layout": _LAYOUT, "objects": objects})


def load_keypoints(path: str | Path) -> dict[int, np.ndarray]:
    """Read ``models/sphpose_keypoints.json`` back.

    Returns:
        object id → (K+1, 3) float64 metres, model frame.
    Raises:
        InputError: missing file, bad JSON, wrong unit or shapes.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(path, "keypoints file not found (run `sphpose prepare` to create it)")
    except json.JSONDecodeError as e:
        raise InputError(path, f"invalid JSON: {e.msg}", line=e.lineno)
    if not isinstance(data, dict) or data.get("unit") != "mm" or "objects" not in data:
        raise InputError(path, "expected {'unit': 'mm', 'objects': {...}}")
    out = {}
    for key, rows in data["objects"].items():
        arr = np.asarray(rows, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] != int(data.get("num_fps", -2)) + 1:
            raise InputError(path, f"object {key}: keypoints must be (num_fps+1, 3), got {arr.shape}")
        out[int(key)] = arr / 1000.0
    return out
