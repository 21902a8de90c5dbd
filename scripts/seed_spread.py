"""The spread over seeds of one profile's trainings: their learning curves and test tables side by side.

One training per configuration says nothing about a seed's spread, and a comparison inside that spread
is noise (session 20 measured ±3 ALL ADD-S at mini from the split alone). This pools several
trainings of the same configuration, each with its own ``--seed``:

    .venv/bin/python scripts/seed_spread.py --out OUT --run NAME=FOLDER [--run NAME=FOLDER ...]

Each FOLDER holds a training's ``learning_curve.csv`` (``sphpose train`` writes it into the run; the
demo copies it into ``results/<profile>/``), a test split's ``table_ycb.csv`` (``sphpose eval --table
ycb``), or both. Written into OUT (atomically), for what every FOLDER has:

- ``seeds_curve.csv`` / ``.md``: per validation mark (a timed one by its minute, a validated epoch by
  its number, each curve's last row ``end``), the number of runs that reached it and the mean, min and
  max over them of ALL ADD-S AUC, ADD(-S) AUC (%) and the median coarse-rotation error (degrees);
- ``seeds_curve.png``: every run's ADD-S / ADD(-S) curve against training minutes;
- ``seeds_table.csv`` / ``.md``: per object and for ALL, each run's ADD-S and ADD(-S) AUC with their
  mean and range.
"""

from __future__ import annotations

import csv
import io
import math
import sys
from pathlib import Path

#: how far (minutes) a timed validation's ``train_min`` may lie from its whole-minute mark: it runs after
#: the first step that crosses the mark (a small object step is ~1.2 s on 2 cores)
MARK_TOL_MIN = 0.25
CURVE_METRICS = (("val_adds_auc", "adds"), ("val_add_s_auc", "add_s"), ("rot_coarse_med_deg", "rot_deg"))


def _float(v: str) -> float:
    return float(v) if v not in ("", None) else math.nan


def curve_marks(rows: list[dict]) -> dict[str, dict[str, float]]:
    """A learning curve's rows keyed by their mark: a timed validation by its minute (``"15 min"``:
    ``train_min`` rounded; they land within seconds after their ``train.val_minutes`` mark,
    :data:`MARK_TOL_MIN`), a validated epoch by its number (``"epoch 3"``), the last row ``"end"``.

    Args:
        rows: ``learning_curve.csv`` rows (``engine.logging.CURVE_COLUMNS``, as strings), by training time.
    Returns: mark -> ``train_min``, ``adds``, ``add_s`` (%), ``rot_deg`` (degrees; NaN when empty), in
        the rows' order.
    """
    out: dict[str, dict[str, float]] = {}
    for i, r in enumerate(rows):
        t = _float(r["train_min"])
        if i == len(rows) - 1:
            key = "end"
        elif abs(t - round(t)) <= MARK_TOL_MIN:
            key = f"{int(round(t))} min"
        else:
            key = f"epoch {int(r['epoch'])}"
        out[key] = {"train_min": t, **{k: _float(r[c]) for c, k in CURVE_METRICS}}
    return out


def pool_curves(curves: dict[str, list[dict]]) -> list[dict]:
    """The marks of several runs' learning curves pooled: one row per mark, by mark, ``end`` last.

    Args:
        curves: run name -> its ``learning_curve.csv`` rows.
    Returns: rows with ``mark``, ``n`` (runs that reached it), and for ``train_min``, ``adds``,
        ``add_s``, ``rot_deg`` their ``_mean``, ``_min``, ``_max`` over those runs (NaN values skipped);
        ordered by the mean ``train_min``, ``end`` last.
    """
    per_run = {name: curve_marks(rows) for name, rows in curves.items()}
    marks = {m for p in per_run.values() for m in p if m != "end"}
    mean_t = {m: sum(p[m]["train_min"] for p in per_run.values() if m in p) for m in marks}
    out = []
    for m in sorted(marks, key=lambda m: mean_t[m] / sum(m in p for p in per_run.values())) + ["end"]:
        have = [p[m] for p in per_run.values() if m in p]
        row: dict = {"mark": m, "n": len(have)}
        for k in ("train_min", "adds", "add_s", "rot_deg"):
            v = [h[k] for h in have if not math.isnan(h[k])]
            row[f"{k}_mean"] = sum(v) / len(v) if v else math.nan
            row[f"{k}_min"] = min(v) if v else math.nan
            row[f"{k}_max"] = max(v) if v else math.nan
        out.append(row)
    return out


def pool_tables(tables: dict[str, list[dict]]) -> list[dict]:
    """Several runs' ``table_ycb.csv`` side by side: per object (in the first table's order, ALL last,
    MEAN dropped) each run's ADD-S and ADD(-S) AUC (%), their mean and range (max − min).

    Args:
        tables: run name -> its ``table_ycb.csv`` rows (as strings).
    Returns: rows with ``object``, ``instances`` (the first run's), ``<run>_adds``, ``<run>_add_s`` per
        run, ``adds_mean``, ``adds_range``, ``add_s_mean``, ``add_s_range``.
    """
    by_run = {name: {r["object"]: r for r in rows} for name, rows in tables.items()}
    first = next(iter(tables.values()))
    objects = [r["object"] for r in first if r["object"] not in ("ALL", "MEAN")] + ["ALL"]
    out = []
    for o in objects:
        row: dict = {"object": o, "instances": int(next(iter(by_run.values()))[o]["instances"])}
        for k, col in (("adds", "auc_adds"), ("add_s", "auc_add_or_s")):
            v = []
            for name, t in by_run.items():
                x = _float(t[o][col]) if o in t else math.nan
                row[f"{name}_{k}"] = x
                if not math.isnan(x):
                    v.append(x)
            row[f"{k}_mean"] = sum(v) / len(v) if v else math.nan
            row[f"{k}_range"] = max(v) - min(v) if v else math.nan
        out.append(row)
    return out


def _fmt(v) -> str:
    return f"{v:.2f}" if isinstance(v, float) else str(v)


def _csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(rows[0].keys())
    for r in rows:
        w.writerow([_fmt(v) for v in r.values()])
    return buf.getvalue()


def curve_markdown(pooled: list[dict], names: list[str]) -> str:
    """The pooled marks as a markdown table: mean (min–max) per metric."""
    def cell(r, k, nd=1):
        return f"{r[k + '_mean']:.{nd}f} ({r[k + '_min']:.{nd}f}–{r[k + '_max']:.{nd}f})"
    lines = [f"Learning curves of {len(names)} trainings ({', '.join(names)}): validation ALL ADD-S / ADD(-S) AUC (%)"
             " and median coarse-rotation error (degrees), mean (min–max) over the runs that reached each mark.", "",
             "| mark | runs | train min | ADD-S | ADD(-S) | R_coarse (°) |", "|---|---:|---:|---:|---:|---:|"]
    for r in pooled:
        lines.append(f"| {r['mark']} | {r['n']} | {cell(r, 'train_min')} | {cell(r, 'adds')} | {cell(r, 'add_s')} "
                     f"| {cell(r, 'rot_deg')} |")
    return "\n".join(lines) + "\n"


def table_markdown(pooled: list[dict], names: list[str]) -> str:
    """The pooled test tables as markdown: each run's ADD-S / ADD(-S), then the mean and range."""
    head = " | ".join(f"{n} ADD-S / ADD(-S)" for n in names)
    lines = ["Test split, ADD-S / ADD(-S) AUC (%) per run; mean and range (max − min) over the runs.", "",
             f"| object | instances | {head} | mean | range |",
             "|---|---:|" + "---:|" * (len(names) + 2)]
    for r in pooled:
        runs = " | ".join(f"{r[f'{n}_adds']:.1f} / {r[f'{n}_add_s']:.1f}" for n in names)
        lines.append(f"| {r['object']} | {r['instances']} | {runs} | {r['adds_mean']:.1f} / {r['add_s_mean']:.1f} "
                     f"| {r['adds_range']:.1f} / {r['add_s_range']:.1f} |")
    return "\n".join(lines) + "\n"


def plot_curves(curves: dict[str, list[dict]], out_png: Path) -> None:
    """Every run's validation ADD-S (solid) and ADD(-S) (dashed) against training minutes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sphpose_cli.utils.atomic import atomic_path

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    for i, (name, rows) in enumerate(curves.items()):
        x = [_float(r["train_min"]) for r in rows]
        c = f"C{i}"
        ax.plot(x, [_float(r["val_adds_auc"]) for r in rows], "-o", color=c, ms=3, label=f"{name} ADD-S")
        ax.plot(x, [_float(r["val_add_s_auc"]) for r in rows], "--s", color=c, ms=3, label=f"{name} ADD(-S)")
    ax.set_xlabel("training minutes (validation excluded)")
    ax.set_ylabel("validation AUC (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def _fail(msg: str) -> None:
    """One line on stderr, exit code 2 (bad input)."""
    print(f"seed_spread: {msg}", file=sys.stderr)
    sys.exit(2)


def _read_csv(path: Path, need: tuple[str, ...]) -> list[dict]:
    if not path.is_file():
        _fail(f"{path}: not found")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or any(c not in rows[0] for c in need):
        _fail(f"{path}: no rows, or not the columns {', '.join(need)}")
    return rows


def main(argv: list[str]) -> None:
    from sphpose_cli.utils.atomic import write_text

    out, runs = None, {}
    it = iter(argv)
    for a in it:
        val = next(it, None)
        if a not in ("--out", "--run") or val is None:
            _fail(f"usage: --out OUT --run NAME=FOLDER [--run NAME=FOLDER ...] (got {a!r})")
        if a == "--out":
            out = Path(val)
        else:
            name, sep, folder = val.partition("=")
            if not sep or not name or name in runs:
                _fail(f"--run {val!r}: NAME=FOLDER with a new NAME")
            runs[name] = Path(folder)
    if out is None or len(runs) < 2:
        _fail("--out OUT and at least two --run NAME=FOLDER are required")
    has_curve = [(f / "learning_curve.csv").is_file() for f in runs.values()]
    has_table = [(f / "table_ycb.csv").is_file() for f in runs.values()]
    if not all(has_curve) and not all(has_table):
        bad = next((f for f, c, t in zip(runs.values(), has_curve, has_table) if not (c or t)), None)
        _fail(f"{bad}: neither learning_curve.csv nor table_ycb.csv" if bad else
              "the FOLDERs hold neither a learning_curve.csv each nor a table_ycb.csv each")
    names = list(runs)
    if all(has_curve):
        curves = {n: _read_csv(f / "learning_curve.csv", ("train_min", "epoch", "val_adds_auc", "val_add_s_auc",
                                                          "rot_coarse_med_deg")) for n, f in runs.items()}
        pooled = pool_curves(curves)
        write_text(out / "seeds_curve.csv", _csv_text(pooled))
        write_text(out / "seeds_curve.md", curve_markdown(pooled, names))
        plot_curves(curves, out / "seeds_curve.png")
        print(curve_markdown(pooled, names))
    if all(has_table):
        tables = {n: _read_csv(f / "table_ycb.csv", ("object", "instances", "auc_adds", "auc_add_or_s"))
                  for n, f in runs.items()}
        rows = pool_tables(tables)
        write_text(out / "seeds_table.csv", _csv_text(rows))
        write_text(out / "seeds_table.md", table_markdown(rows, names))
        print(table_markdown(rows, names))


if __name__ == "__main__":
    main(sys.argv[1:])
