"""BOP file records and JSON: the three records every BOP file maps to, read and written in
BOP's own JSON style (bop_toolkit ``inout.save_json``).

Records hold **metres** (files hold mm; :mod:`sphpose_cli.data.bop` reads, :mod:`sphpose_cli.data.bop_write`
writes). Public names are re-exported by :mod:`sphpose_cli.data.bop`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sphpose_cli.errors import InputError
from sphpose_cli.utils.atomic import write_text

# --------------------------------------------------------------------------- records


@dataclass
class GtInstance:
    """One ground-truth object instance in an image.

    obj_id: BOP object id; R_m2c: (3, 3) float64; t_m2c: (3,) float64 metres, camera frame.
    """

    obj_id: int
    R_m2c: np.ndarray
    t_m2c: np.ndarray


@dataclass
class CameraInfo:
    """Per-image camera: K (3, 3) float64 pixels; depth_scale: mm per raw depth unit."""

    K: np.ndarray
    depth_scale: float = 1.0
    extra: dict = field(default_factory=dict)


@dataclass
class ObjectInfo:
    """An object of the dataset, metres inside.

    diameter_m: float; bbox_min_m, bbox_size_m: (3,); symmetries_discrete: list of (4, 4)
    float64 with t in metres; symmetries_continuous: list of {"axis": (3,), "offset": (3,) m};
    symmetric: whether ADD(-S) uses ADD-S for it.
    """

    obj_id: int
    name: str
    diameter_m: float
    bbox_min_m: np.ndarray
    bbox_size_m: np.ndarray
    symmetries_discrete: list = field(default_factory=list)
    symmetries_continuous: list = field(default_factory=list)
    symmetric: bool = False


# --------------------------------------------------------------------------- JSON


def load_json(path: str | Path):
    """Read JSON; a missing or malformed file is an :class:`InputError` naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise InputError(path, f"invalid JSON: {exc.msg}", line=exc.lineno) from None


def dumps_bop_json(obj: dict) -> str:
    """BOP's JSON style (bop_toolkit ``inout.save_json``): one line per key, keys numeric-sorted."""
    def key(k):
        return (0, int(k)) if str(k).lstrip("-").isdigit() else (1, str(k))

    items = sorted(obj.items(), key=lambda kv: key(kv[0]))
    lines = [f'  "{k}": {json.dumps(_plain(v), separators=(", ", ": "))}' for k, v in items]
    return "{\n" + ",\n".join(lines) + "\n}\n"


def save_bop_json(path: str | Path, obj: dict) -> None:
    """Atomically write ``obj`` in BOP's JSON style."""
    write_text(path, dumps_bop_json(obj))


def _plain(v):
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    return v
