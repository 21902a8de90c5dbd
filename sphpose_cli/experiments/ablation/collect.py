"""Assemble the tables: rows from the runs' ``errors.csv``, then every table file, written once.

Used by every way of running the sweep: after the in-process runs (``--jobs``), after the
submitted jobs (``--launcher``), and alone from the cache (``--collect``). Every file goes through
a temporary file and a rename (:mod:`sphpose_cli.utils.atomic`); a table whose rows all failed is
left as it was.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from sphpose_cli.errors import SphposeError
from sphpose_cli.experiments.ablation.metrics import compute_metric, load_errors, paired_noise
from sphpose_cli.experiments.ablation.plan import Plan
from sphpose_cli.experiments.ablation.runner import RunResult, run_dir_of
from sphpose_cli.experiments.ablation.suites import SUITES
from sphpose_cli.experiments.ablation.tables import Footer, Paired, Row, write_mnist, write_suite


def collect_rows(plan: Plan, suite_name: str, results: dict[str, object], runs_root: Path,
                 symmetric: set[int], diameters: dict[int, float]) -> tuple[list[Row], dict[str, list[Path]]]:
    """Rows of one suite from the runs' ``errors.csv``, plus the per-object table files.

    results: {run key: :class:`RunResult` (its commands, its error) or an exception}.
    """
    suite = SUITES[suite_name]
    rows, per_object = [], {}
    for v in suite.variants:
        ref = plan.refs[(suite_name, v)]
        res = results.get(ref.run_key)
        edir = run_dir_of(runs_root, ref.run_key) / "eval" / ref.eval_slug
        row = Row(v, {m.column: None for m in suite.metrics}, run_key=ref.run_key)
        if isinstance(res, RunResult):
            row.commands = res.commands.get("train", []) + res.commands.get(ref.eval_slug, [])
            if not res.ok:
                row.error = res.error
        elif isinstance(res, Exception):
            row.error = str(res)
        if not row.error:
            try:
                err = row.err = load_errors(edir / "ycb" / "errors.csv")
                for m in suite.metrics:
                    val, n = compute_metric(m, err, symmetric, diameters)
                    row.values[m.column] = val
                    row.n[m.column] = n
            except (SphposeError, ValueError) as exc:
                row.error = str(exc)
        per_object[v] = [edir / t / f"table_{t}.csv" for t in suite.eval_tables]
        rows.append(row)
    return rows, per_object


def paired_table(suite_name: str, rows: list[Row], symmetric: set[int], diameters: dict[int, float]) -> Paired:
    """The paired bootstrap noise (:func:`metrics.paired_noise`) of every metric and pair of the
    suite's rows that scored the same instances, under both orders of the pair."""
    out: Paired = {}
    done = [r for r in rows if r.err is not None and not r.error]
    for m in SUITES[suite_name].metrics:
        for i, a in enumerate(done):
            for b in done[i + 1:]:
                se = paired_noise(m, a.err, b.err, symmetric, diameters)
                if se is not None:
                    out[(m.column, a.variant, b.variant)] = out[(m.column, b.variant, a.variant)] = se
    return out


def write_tables(out: Path, plan: Plan, pose: list[str], results: dict[str, object], footer: Footer,
                 runs_root: Path, symmetric: set[int], diameters: dict[int, float],
                 mnist: dict | Exception | None = None, profile: str = "",
                 log: Callable[[str], None] = print) -> tuple[list[Path], list[str]]:
    """Write the tables of ``pose`` suites (+ MNIST, + the summary figure) under ``out``.

    mnist: the MNIST task's result ({"table", "command", "seed"}) or its exception; None: not run.
    Returns (written paths, failure lines ``suite/variant: error``).
    """
    from sphpose_cli.experiments.ablation.figure import summary_figure

    written: list[Path] = []
    failures: list[str] = []
    tables: dict[str, list[Row]] = {}
    for s in pose:
        rows, per_object = collect_rows(plan, s, results, Path(runs_root), symmetric, diameters)
        failures += [f"{s}/{r.variant}: {r.error}" for r in rows if r.error]
        if all(r.error for r in rows):
            log(f"ablations: every row of {s} failed; {Path(out) / s}.csv left as it was")
            continue
        tables[s] = rows
        written += write_suite(Path(out), SUITES[s], rows, footer, per_object,
                               paired_table(s, rows, symmetric, diameters))
    if isinstance(mnist, Exception):
        failures.append(f"mnist: {mnist}")
    elif mnist is not None:
        written += write_mnist(Path(out), mnist["table"], mnist["command"], profile, mnist["seed"])
    if tables:
        written.append(summary_figure(Path(out) / "summary.png", tables))
    return written, failures
