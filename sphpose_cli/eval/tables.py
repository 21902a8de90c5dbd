"""The YCB-Video and LINEMOD tables, computed from error rows (``errors.csv``).

YCB (``table_ycb.csv``, percent): per object the toolbox's VOCap AUC (0.1 m, inclusive) of
ADD-S, ADD and ADD(-S) (ADD-S for the dataset's symmetric set, ADD otherwise; PVN3D's
``cal_auc``), and DenseFusion's ADD-S < 2 cm (strict). ``ALL`` pools every instance into one
curve (PoseCNN's convention, the one papers report); ``MEAN`` is the mean of the per-object values
(objects with instances only).

LINEMOD (``table_linemod.csv``, percent): a pose passes if its distance is < 0.1 × the object's
diameter (strict); a lost detection is a failure and stays in the count. ``ALL`` = Σpass/Σcount,
``MEAN`` = mean of the per-object rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.eval.metrics import AUC_MAX_M, acc_below, vocap_auc_fraction
from sphpose_cli.eval.scoring import ErrorRow

YCB_COLUMNS = ("object", "obj_id", "symmetric", "instances", "auc_adds", "auc_add", "auc_add_or_s", "acc_adds_2cm")
LINEMOD_COLUMNS = ("object", "obj_id", "symmetric", "instances", "acc_add_01d", "acc_adds_01d", "acc_add_or_s_01d")
ADDS_2CM_M = 0.02
LINEMOD_FRACTION = 0.1


@dataclass
class ObjectSpec:
    """What a table needs of an object: id, name, ADD(-S) symmetry, diameter (metres)."""

    obj_id: int
    name: str
    symmetric: bool
    diameter_m: float


def object_specs(ds: BopDataset) -> list[ObjectSpec]:
    """The dataset's objects in dataset order."""
    return [ObjectSpec(o.obj_id, o.name, o.symmetric, o.diameter_m) for o in ds.objects.values()]


def error_arrays(rows: Sequence[ErrorRow]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """obj_id (N,) int64, add_m (N,) and adds_m (N,) float64 metres (inf = miss) of ``rows``."""
    obj = np.array([r.obj_id for r in rows], dtype=np.int64)
    add = np.array([r.add_m for r in rows], dtype=np.float64)
    adds = np.array([r.adds_m for r in rows], dtype=np.float64)
    return obj, add, adds


def _pct(x: float) -> float:
    return 100.0 * x


def ycb_table(rows: Sequence[ErrorRow], objects: Sequence[ObjectSpec]) -> list[dict]:
    """Rows of ``table_ycb.csv`` (values in percent; NaN for an object with no instance)."""
    obj, add, adds = error_arrays(rows)
    sym = {o.obj_id for o in objects if o.symmetric}
    add_or_s = np.where(np.isin(obj, list(sym)), adds, add)
    out = []
    for o in objects:
        m = obj == o.obj_id
        n = int(m.sum())
        vals = ([_pct(vocap_auc_fraction(adds[m], AUC_MAX_M)), _pct(vocap_auc_fraction(add[m], AUC_MAX_M)),
                 _pct(vocap_auc_fraction(add_or_s[m], AUC_MAX_M)), _pct(acc_below(adds[m], ADDS_2CM_M))]
                if n else [math.nan] * 4)
        out.append(dict(zip(YCB_COLUMNS, [o.name, o.obj_id, o.symmetric, n, *vals])))
    keep = np.isin(obj, [o.obj_id for o in objects])
    out.append(dict(zip(YCB_COLUMNS, ["ALL", "", "", int(keep.sum()),
                                      _pct(vocap_auc_fraction(adds[keep])), _pct(vocap_auc_fraction(add[keep])),
                                      _pct(vocap_auc_fraction(add_or_s[keep])), _pct(acc_below(adds[keep], ADDS_2CM_M))])))
    out.append(_mean_row(out[:-1], YCB_COLUMNS, int(keep.sum())))
    return out


def linemod_table(rows: Sequence[ErrorRow], objects: Sequence[ObjectSpec]) -> list[dict]:
    """Rows of ``table_linemod.csv`` (percent; pass iff distance < 0.1·diameter, strict)."""
    obj, add, adds = error_arrays(rows)
    diam = {o.obj_id: o.diameter_m for o in objects}
    sym = {o.obj_id for o in objects if o.symmetric}
    keep = np.isin(obj, list(diam))
    thr = np.array([LINEMOD_FRACTION * diam.get(int(i), 0.0) for i in obj])
    add_or_s = np.where(np.isin(obj, list(sym)), adds, add)
    out = []
    for o in objects:
        m = obj == o.obj_id
        n = int(m.sum())
        vals = ([_pct(acc_below(add[m], thr[m])), _pct(acc_below(adds[m], thr[m])),
                 _pct(acc_below(add_or_s[m], thr[m]))] if n else [math.nan] * 3)
        out.append(dict(zip(LINEMOD_COLUMNS, [o.name, o.obj_id, o.symmetric, n, *vals])))
    out.append(dict(zip(LINEMOD_COLUMNS, ["ALL", "", "", int(keep.sum()),
                                          _pct(acc_below(add[keep], thr[keep])), _pct(acc_below(adds[keep], thr[keep])),
                                          _pct(acc_below(add_or_s[keep], thr[keep]))])))
    out.append(_mean_row(out[:-1], LINEMOD_COLUMNS, int(keep.sum())))
    return out


def _mean_row(obj_rows: list[dict], columns: Sequence[str], n_total: int) -> dict:
    """Mean of the per-object values over objects with at least one instance."""
    have = [r for r in obj_rows if r["instances"] > 0]
    vals = [float(np.mean([r[c] for r in have])) if have else math.nan for c in columns[4:]]
    return dict(zip(columns, ["MEAN", "", "", n_total, *vals]))


def make_table(kind: str, rows: Sequence[ErrorRow], objects: Sequence[ObjectSpec]) -> tuple[tuple, list[dict]]:
    """(columns, table rows) for ``kind`` in {"ycb", "linemod"}."""
    if kind == "ycb":
        return YCB_COLUMNS, ycb_table(rows, objects)
    if kind == "linemod":
        return LINEMOD_COLUMNS, linemod_table(rows, objects)
    raise ValueError(f"unknown table {kind!r} (ycb or linemod)")


def _cell(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6f}"
    return str(v)


def table_csv_text(columns: Iterable[str], table: Sequence[dict]) -> str:
    """CSV text: header ``columns``, percent values with 6 decimals, ``symmetric`` as 1/0."""
    import csv
    import io

    columns = list(columns)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in table:
        w.writerow([_cell(r[c]) for c in columns])
    return buf.getvalue()
