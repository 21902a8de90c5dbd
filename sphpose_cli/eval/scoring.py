"""Score predictions against ground truth: one :class:`ErrorRow` per GT instance.

Matching (the YCB toolbox's ``evaluate_poses_keyframe.m``, generalised): a GT instance of object
``o`` in image ``(s, i)`` takes the highest-score prediction for ``(s, i, o)``; with none, every
error is ``inf`` and the instance still counts. When an image holds several GT instances of one
object (not the case in YCB-Video or LINEMOD), the one prediction is given to the instance it fits
best (smallest ADD(-S)); the others are missing.

``errors.csv`` columns are exactly :data:`ERROR_COLUMNS`; distances metres, angles degrees,
``found`` 1/0, ``inf`` for missing. Tables are always computed from this file.
"""

from __future__ import annotations

import csv
import io
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.errors import InputError
from sphpose_cli.eval.metrics import PointIndex, add_batch, adi_batch, re_deg, te
from sphpose_cli.eval.predictions import PosePrediction, best_per_key
from sphpose_cli.eval.targets import Targets
from sphpose_cli.utils.atomic import write_text
from sphpose_cli.utils.progress import Progress, or_null

ERROR_COLUMNS = ("scene_id", "im_id", "obj_id", "object", "found", "add_m", "adds_m", "re_deg", "te_m")


@dataclass
class ErrorRow:
    """Errors of one GT instance: add_m, adds_m, te_m metres; re_deg degrees; inf when not found."""

    scene_id: int
    im_id: int
    obj_id: int
    object: str
    found: bool
    add_m: float = math.inf
    adds_m: float = math.inf
    re_deg: float = math.inf
    te_m: float = math.inf


def gt_instances(ds: BopDataset, split: str, targets: Targets | None = None) -> list[tuple]:
    """GT instances to score: [(scene_id, im_id, obj_id, R_m2c (3, 3), t_m2c (3,) m)].

    Order: the targets' frame order when given, else scenes and images ascending; within an
    image, ``scene_gt.json`` order.
    """
    frames = targets.frames if targets is not None else ds.frames(split)
    out = []
    for scene, im in frames:
        for g in ds.scene_gt(split, scene).get(im, []):
            if targets is None or targets.wants(scene, im, g.obj_id):
                out.append((scene, im, g.obj_id, g.R_m2c, g.t_m2c))
    return out


def compute_errors(ds: BopDataset, preds: Iterable[PosePrediction], split: str = "test",
                   targets: Targets | None = None, backend: str = "auto",
                   threads: int | None = None, progress: Progress | None = None) -> list[ErrorRow]:
    """Errors of every GT instance of ``split`` (or of ``targets``), batched per object.

    Args:
        ds: the dataset (model points: ``models_eval/`` else ``models/``, metres).
        preds: predictions (metres); several per (scene, image, object): highest score wins.
        split: BOP split folder.
        targets: optional :class:`Targets` selection.
        backend: nearest-neighbour backend for ADD-S (:class:`PointIndex`).
        threads: ADD-S query threads (default: every core; the result does not depend on it).
        progress: :class:`~sphpose_cli.utils.progress.Progress`; stage ``score``, one unit per
            matched GT instance, advanced once per object.
    Returns:
        one :class:`ErrorRow` per GT instance, in :func:`gt_instances` order.
    """
    best = best_per_key(preds)
    inst = gt_instances(ds, split, targets)
    rows = [ErrorRow(s, i, o, ds.name(o) if o in ds.objects else f"obj_{o:06d}", False)
            for s, i, o, _, _ in inst]
    by_obj: dict[int, list[int]] = defaultdict(list)
    for k, (s, i, o, _, _) in enumerate(inst):
        if (s, i, o) in best:
            by_obj[o].append(k)
    bar = or_null(progress)
    bar.start(sum(map(len, by_obj.values())), "score")
    for o, ks in by_obj.items():
        pts = ds.model_points(o)
        R_g = np.stack([inst[k][3] for k in ks])
        t_g = np.stack([inst[k][4] for k in ks])
        P = [best[(inst[k][0], inst[k][1], o)] for k in ks]
        R_e = np.stack([p.R_m2c for p in P]).astype(np.float64)
        t_e = np.stack([p.t_m2c for p in P]).astype(np.float64)
        a = add_batch(R_e, t_e, R_g, t_g, pts)
        s_ = adi_batch(R_e, t_e, R_g, t_g, pts, PointIndex(pts, backend=backend, workers=threads))
        r, d = re_deg(R_e, R_g), te(t_e, t_g)
        for j, k in enumerate(ks):
            row = rows[k]
            row.found, row.add_m, row.adds_m, row.re_deg, row.te_m = True, *map(_finite_or_inf, (a[j], s_[j], r[j], d[j]))
        bar.advance(len(ks), status=rows[ks[0]].object)
    _resolve_duplicates(rows, set(ds.symmetric_obj_ids))
    return rows


def _finite_or_inf(x) -> float:
    x = float(x)
    return x if math.isfinite(x) else math.inf


def _resolve_duplicates(rows: list[ErrorRow], symmetric: set[int]) -> None:
    """Several GT instances of one object in one image: keep the prediction on the best fit."""
    groups: dict[tuple[int, int, int], list[ErrorRow]] = defaultdict(list)
    for r in rows:
        groups[(r.scene_id, r.im_id, r.obj_id)].append(r)
    for key, grp in groups.items():
        if len(grp) < 2 or not grp[0].found:
            continue
        err = [(r.adds_m if key[2] in symmetric else r.add_m) for r in grp]
        keep = int(np.argmin(err))
        for j, r in enumerate(grp):
            if j != keep:
                r.found, r.add_m, r.adds_m, r.re_deg, r.te_m = False, math.inf, math.inf, math.inf, math.inf


# --------------------------------------------------------------------------- errors.csv


def _fmt(x: float) -> str:
    return "inf" if math.isinf(x) else repr(float(x))


def errors_csv_text(rows: Iterable[ErrorRow]) -> str:
    """``errors.csv`` content: header :data:`ERROR_COLUMNS`, one line per row (round-trip floats)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(ERROR_COLUMNS)
    for r in rows:
        w.writerow([r.scene_id, r.im_id, r.obj_id, r.object, int(r.found),
                    _fmt(r.add_m), _fmt(r.adds_m), _fmt(r.re_deg), _fmt(r.te_m)])
    return buf.getvalue()


def write_errors_csv(path: str | Path, rows: Iterable[ErrorRow]) -> None:
    """Atomically write ``errors.csv``."""
    write_text(path, errors_csv_text(rows))


def read_errors_csv(path: str | Path, obj_ids: Iterable[int] | None = None) -> list[ErrorRow]:
    """Read ``errors.csv`` back (the header must be exactly :data:`ERROR_COLUMNS`).

    ``obj_ids``: when given, a row with another obj_id is an error. NaN is read as inf.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "errors file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read ({exc})") from None
    known = set(obj_ids) if obj_ids is not None else None
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None or tuple(h.strip() for h in header) != ERROR_COLUMNS:
        raise InputError(path, f"header must be {','.join(ERROR_COLUMNS)}", 1)
    rows = []
    for no, f in enumerate(reader, start=2):
        if not f:
            continue
        if len(f) != len(ERROR_COLUMNS):
            raise InputError(path, f"expected {len(ERROR_COLUMNS)} fields, got {len(f)}", no)
        try:
            s, i, o, found = int(f[0]), int(f[1]), int(f[2]), int(f[4])
            vals = [float(x) for x in f[5:]]
        except ValueError:
            raise InputError(path, "non-numeric field", no) from None
        if found not in (0, 1):
            raise InputError(path, f"found must be 0 or 1, got {found}", no)
        if known is not None and o not in known:
            raise InputError(path, f"unknown obj_id {o}", no)
        vals = [math.inf if math.isnan(v) else v for v in vals]
        rows.append(ErrorRow(s, i, o, f[3], bool(found), *vals))
    return rows
