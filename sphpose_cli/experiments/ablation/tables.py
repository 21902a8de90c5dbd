"""Write the ablation tables: ``<table>.csv`` + ``<table>.md`` with the paper's values beside ours.

CSV: ``variant`` first, then our metric columns, then ``paper_<metric>`` (all percent; empty
where a run failed or the paper gives no value). Markdown: the same with labels, the paper's
other rows, a trend check against the paper (contradictions said plainly) and a footer with
profile, dataset, seed, epochs, test instances and the exact commands.
"""

from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from sphpose_cli.eval.report import md_table
from sphpose_cli.experiments.ablation.suites import Suite
from sphpose_cli.experiments.mnist.paper import MNIST_COLUMNS, PAPER_MNIST
from sphpose_cli.utils.atomic import write_text

#: a paper ordering is checked only where the paper's own gap is at least this (points).
MIN_PAPER_GAP = 1.0
#: the rotated-MNIST claims (issue #5): (model, limit, "within" | "beyond") on NR/NR − NR/R.
MNIST_CLAIMS = (("spherical", 0.10, "within"), ("flat", 0.50, "beyond"))


@dataclass
class Row:
    """One variant of a suite: our values {column: percent or None}, instances pooled per column,
    the run it came from, the commands that made it, an error when the run failed, and its
    per-instance errors (``metrics.Errors``, for the paired noise estimate; not written)."""

    variant: str
    values: dict[str, float | None]
    n: dict[str, int] = field(default_factory=dict)
    run_key: str = ""
    commands: list[str] = field(default_factory=list)
    error: str = ""
    err: object = field(default=None, repr=False)


#: {(metric column, variant, variant): standard error (points) of the paired difference}, either
#: order of the two variants (``collect.paired_table``).
Paired = dict[tuple[str, str, str], float]


@dataclass
class Footer:
    """Provenance printed under every table."""

    profile: str
    data: str
    dataset_name: str
    seed: int
    epochs: int
    runs_root: str
    infer_set: bool
    max_steps: int | None = None


def _fmt(v: float | None, digits: int = 1) -> str:
    return "" if v is None else f"{v:.{digits}f}"


def suite_csv(suite: Suite, rows: list[Row]) -> str:
    """CSV text: ``variant``, our metric columns, then ``paper_<column>``."""
    cols = [m.column for m in suite.metrics]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["variant", *cols, *(f"paper_{c}" for c in cols)])
    for r in rows:
        paper = suite.paper.get(r.variant, {})
        w.writerow([r.variant, *(_fmt(r.values.get(c), 2) for c in cols),
                    *(_fmt(paper.get(c), 2) for c in cols)])
    return buf.getvalue()


def _noise(a: float, na: int, b: float, nb: int) -> float:
    """Rough standard error (points) of a difference of two percentages over na, nb instances."""
    var = sum(p * (100.0 - p) / max(n, 1) for p, n in ((a, na), (b, nb)))
    return math.sqrt(max(var, 0.0))


def _gap_tag(gap: float, se: float, pse: float | None) -> str:
    """Whether a gap of ``gap`` points clears twice the rough (``se``) or the paired (``pse``) SE."""
    if gap >= 2 * se:
        return "beyond noise"
    if pse is not None and gap >= 2 * pse:
        return "beyond the paired noise only"
    return "within noise"


def trend_notes(suite: Suite, rows: list[Row], paired: Paired | None = None) -> tuple[list[str], int]:
    """Compare our ordering of variants with the paper's, per metric with paper values.

    For every pair whose paper values differ by ≥ :data:`MIN_PAPER_GAP` points, our pair either
    agrees or **contradicts** it, and its gap is tagged against the rough noise (two independent
    binomial percentages) and, where ``paired`` has the pair, the paired bootstrap's noise.
    Returns (Markdown bullet lines, number of contradictions).
    """
    by = {r.variant: r for r in rows}
    notes, bad = [], 0
    for m in suite.metrics:
        paper = {v: suite.paper[v][m.column] for v in suite.variants
                 if m.column in suite.paper.get(v, {})}
        names = [v for v in suite.variants if v in paper]
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                hi, lo = (a, b) if paper[a] >= paper[b] else (b, a)
                if paper[hi] - paper[lo] < MIN_PAPER_GAP:
                    continue
                ra, rb = by.get(hi), by.get(lo)
                oa = ra.values.get(m.column) if ra else None
                ob = rb.values.get(m.column) if rb else None
                head = f"{m.column}: paper `{hi}` {paper[hi]:.1f} > `{lo}` {paper[lo]:.1f}"
                if oa is None or ob is None:
                    notes.append(f"- {head}; ours: missing (a run failed or had no instances)")
                    continue
                se = _noise(oa, ra.n.get(m.column, 0), ob, rb.n.get(m.column, 0))
                pse = (paired or {}).get((m.column, hi, lo))
                noise = f"rough noise ±{2 * se:.1f}" + (f", paired ±{2 * pse:.1f}" if pse is not None else "")
                tag = _gap_tag(abs(oa - ob), se, pse)
                if oa > ob:
                    notes.append(f"- agrees — {head}; ours {oa:.1f} > {ob:.1f} ({noise} — {tag})")
                else:
                    bad += 1
                    notes.append(f"- **contradicts the paper** — {head}; ours {oa:.1f} ≤ {ob:.1f}"
                                 f" ({noise} — {tag})")
    return notes, bad


def _footer_md(footer: Footer, rows: list[Row]) -> list[str]:
    out = ["", "## Provenance", "",
           f"- profile `{footer.profile}`, dataset `{footer.data}`"
           + (f" ({footer.dataset_name})" if footer.dataset_name else "")
           + f", seed {footer.seed}, {footer.epochs} training epoch{'s' if footer.epochs != 1 else ''} per run"
           + (f", cut at {footer.max_steps} steps (`train.max_steps`, the LR schedule spans them)"
              if footer.max_steps else ""),
           f"- runs cached under `{footer.runs_root}/<run>/`; inference-time switches "
           + ("applied with `sphpose infer --set`" if footer.infer_set else
              "trained as separate runs (this `sphpose infer` has no `--set`)"),
           f"- made {time.strftime('%Y-%m-%d %H:%M')} by `sphpose ablate`", "",
           "Commands per variant:", ""]
    for r in rows:
        out.append(f"- `{r.variant}` (run `{r.run_key}`)" + (f" — FAILED: {r.error}" if r.error else ""))
        out += ["", "  ```", *(f"  {c}" for c in r.commands), "  ```", ""]
    return out


#: how the Markdown explains its two noise estimates
NOISE_NOTE = ("Rough noise: twice the standard error of two independent percentages over the "
              "instances; paired: twice the standard deviation of the difference over 1,000 bootstrap "
              "draws of the test frames, both variants scored on the same draw. Neither counts the "
              "spread over training seeds.")


def suite_markdown(suite: Suite, rows: list[Row], footer: Footer, paired: Paired | None = None) -> str:
    """The Markdown page of one suite table (``paired``: :data:`Paired` noise, if known)."""
    notes, bad = trend_notes(suite, rows, paired)
    lines = [f"# Ablation `{suite.name}`: {suite.title}", "",
             f"Paper: {suite.paper_table} — {suite.paper_dataset}. Ours: profile "
             f"`{footer.profile}` on `{footer.data}`, seed {footer.seed}. Percent.", ""]
    header = ["variant"]
    for m in suite.metrics:
        header += [f"{m.label or m.column} (ours)", "(paper)"]
    header.append("test instances")
    body = []
    for r in rows:
        cells = [f"`{r.variant}`"]
        for m in suite.metrics:
            cells += [_fmt(r.values.get(m.column)) or ("failed" if r.error else "—"),
                      _fmt(suite.paper.get(r.variant, {}).get(m.column)) or "—"]
        cells.append(", ".join(f"{r.n[m.column]}" for m in suite.metrics if m.column in r.n)
                     or "—")
        body.append(cells)
    lines.append(md_table(header, body))
    if suite.paper_note:
        lines += ["", suite.paper_note]
    if suite.paper_extra:
        lines += ["", "The paper's other rows for these variants:", ""]
        lines.append(md_table(["paper row", *(f"`{v}`" for v in suite.variants)],
                               [[k, *(_fmt(vals.get(v)) or "—" for v in suite.variants)]
                                for k, vals in suite.paper_extra.items()]))
    lines += ["", "## Trend against the paper", ""]
    if bad:
        lines.append(f"**Our numbers contradict the paper's trend on {bad} comparison(s)** "
                     "(listed below; the test set was not tuned).")
        lines.append("")
    lines += notes or ["- no paper ordering to compare (gaps below "
                       f"{MIN_PAPER_GAP:.0f} point or no values)"]
    if notes:
        lines += ["", NOISE_NOTE]
    lines += _footer_md(footer, rows)
    return "\n".join(lines) + "\n"


def write_suite(out_dir: Path, suite: Suite, rows: list[Row], footer: Footer,
                per_object: dict[str, list[Path]] | None = None, paired: Paired | None = None) -> list[Path]:
    """Write ``<suite>.csv``, ``<suite>.md`` and per-object tables ``<suite>/<variant>[_T].csv``.

    per_object: {variant: [evaluator table files]} copied beside (first as ``<variant>.csv``,
    others as ``<variant>_<table>.csv``). Returns the written paths.
    """
    out_dir = Path(out_dir)
    written = [out_dir / f"{suite.name}.csv", out_dir / f"{suite.name}.md"]
    write_text(written[0], suite_csv(suite, rows))
    write_text(written[1], suite_markdown(suite, rows, footer, paired))
    for variant, files in (per_object or {}).items():
        for i, src in enumerate(files):
            if not Path(src).is_file():
                continue
            stem = variant if i == 0 else f"{variant}_{Path(src).stem.removeprefix('table_')}"
            dst = out_dir / suite.name / f"{stem}.csv"
            dst.parent.mkdir(parents=True, exist_ok=True)
            write_text(dst, Path(src).read_text())
            written.append(dst)
    return written


# --------------------------------------------------------------------------- MNIST


def read_mnist_table(path: Path) -> dict[str, dict[str, float]]:
    """``table_mnist.csv`` (``model,nr_nr,r_r,nr_r``; accuracies in [0, 1]) → {model: {col: v}}."""
    with open(path, newline="") as fh:
        return {row["model"]: {c: float(row[c]) for c in MNIST_COLUMNS} for row in csv.DictReader(fh)}


def mnist_trend_notes(ours: dict[str, dict[str, float]]) -> tuple[list[str], int]:
    """Check the paper's MNIST orderings (gap ≥ 0.05) within each column and each row."""
    pairs = []
    models = list(PAPER_MNIST)
    for c in MNIST_COLUMNS:
        pairs += [((a, c), (b, c)) for i, a in enumerate(models) for b in models[i + 1:]]
    for mdl in models:
        pairs += [((mdl, a), (mdl, b)) for i, a in enumerate(MNIST_COLUMNS) for b in MNIST_COLUMNS[i + 1:]]
    notes, bad = [], 0
    for x, y in pairs:
        px, py = PAPER_MNIST[x[0]][x[1]], PAPER_MNIST[y[0]][y[1]]
        if abs(px - py) < 0.05:
            continue
        hi, lo = (x, y) if px > py else (y, x)
        ph, pl = PAPER_MNIST[hi[0]][hi[1]], PAPER_MNIST[lo[0]][lo[1]]
        head = f"paper {hi[0]} {hi[1]} {ph:.2f} > {lo[0]} {lo[1]} {pl:.2f}"
        try:
            oh, ol = ours[hi[0]][hi[1]], ours[lo[0]][lo[1]]
        except KeyError:
            notes.append(f"- {head}; ours: missing")
            continue
        if oh > ol:
            notes.append(f"- agrees — {head}; ours {oh:.2f} > {ol:.2f}")
        else:
            bad += 1
            notes.append(f"- **contradicts the paper** — {head}; ours {oh:.2f} ≤ {ol:.2f}")
    for mdl, limit, claim in MNIST_CLAIMS:
        if mdl not in ours:
            continue
        gap = ours[mdl]["nr_nr"] - ours[mdl]["nr_r"]
        pgap = PAPER_MNIST[mdl]["nr_nr"] - PAPER_MNIST[mdl]["nr_r"]
        ok = gap <= limit if claim == "within" else gap >= limit
        text = (f"{mdl} NR/NR − NR/R {'≤' if claim == 'within' else '≥'} {limit:.2f} "
                f"(paper {pgap:.2f}); ours {gap:.2f}")
        if ok:
            notes.append(f"- agrees — {text}")
        else:
            bad += 1
            notes.append(f"- **contradicts the paper** — {text}")
    return notes, bad


def write_mnist(out_dir: Path, table_csv: Path, command: str, profile: str, seed: int | None) -> list[Path]:
    """Copy ``table_mnist.csv`` to ``mnist.csv`` and write ``mnist.md`` with the paper beside."""
    out_dir = Path(out_dir)
    ours = read_mnist_table(table_csv)
    csv_path, md_path = out_dir / "mnist.csv", out_dir / "mnist.md"
    write_text(csv_path, Path(table_csv).read_text())
    header = ["model", *(f"{c} (ours)" for c in MNIST_COLUMNS), *(f"{c} (paper)" for c in MNIST_COLUMNS)]
    body = [[m, *(_fmt(ours.get(m, {}).get(c), 2) or "—" for c in MNIST_COLUMNS),
             *(_fmt(PAPER_MNIST.get(m, {}).get(c), 2) or "—" for c in MNIST_COLUMNS)]
            for m in dict.fromkeys([*PAPER_MNIST, *ours])]
    notes, bad = mnist_trend_notes(ours)
    lines = ["# Ablation `mnist`: rotated MNIST, flat CNN vs spherical learning", "",
             'Paper: Table "MNIST" (classification accuracy, in [0, 1]; NR/R = trained '
             "non-rotated, tested rotated).", "", md_table(header, body), "",
             "## Trend against the paper", ""]
    if bad:
        lines += [f"**Our numbers contradict the paper's trend on {bad} comparison(s).**", ""]
    lines += notes
    lines += ["", "## Provenance", "", f"- profile `{profile}`"
              + (f", seed {seed}" if seed is not None else "") + f"; source `{table_csv}`",
              f"- made {time.strftime('%Y-%m-%d %H:%M')} by `sphpose ablate`", "",
              "```", command, "```", ""]
    write_text(md_path, "\n".join(lines))
    return [csv_path, md_path]

