"""``sphpose ablate``: prepare the data, run the deduplicated plan, write every table.

The one library entry point is :func:`run_ablations`; the CLI only parses options into
:class:`AblateOptions`. Everything that touches the outside (the ``sphpose`` command, the config
tree, ``--help`` probing) is injectable so that tests drive it with a fake ``sphpose``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from sphpose_cli.experiments.ablation.metrics import compute_metric, load_errors
from sphpose_cli.experiments.ablation.plan import ConfigBackend, Plan, SphposeConfigBackend, build_plan
from sphpose_cli.experiments.ablation.runner import (CommandRunner, RunResult, default_sphpose,
                                         display_command, execute_plan, run_dir_of,
                                         subprocess_runner)
from sphpose_cli.experiments.ablation.suites import SUITES, resolve_suites
from sphpose_cli.experiments.ablation.tables import Footer, Row, write_mnist, write_suite
from sphpose_cli.errors import SphposeError
from sphpose_cli.utils.atomic import write_json

MNIST_MARKER = "ablation_mnist.json"

#: (sphpose prefix, subcommand words) -> help text of that command.
HelpProbe = Callable[[list[str], list[str]], str]


@dataclass
class AblateOptions:
    """Options of ``sphpose ablate`` (see the CLI for their meaning)."""

    suites: list[str]
    profile: str = "small"
    data: Path | None = None
    jobs: int = 1
    force: bool = False
    seed: int = 0
    out: Path = Path("results/ablations")
    runs_root: Path = Path("runs/ablations")
    epochs: int | None = None
    max_steps: int | None = -1  # -1: the profile's budget (suites.ABLATION_MAX_STEPS); 0: whole epochs
    device: str | None = None


@dataclass
class AblateReport:
    """What a call did: tables written, run results, failures, seconds."""

    written: list[Path] = field(default_factory=list)
    results: dict[str, object] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    plan: Plan | None = None
    seconds: float = 0.0


def subprocess_help(sphpose: list[str], words: list[str]) -> str:
    """``sphpose WORDS --help`` output (wide terminal, no colour); empty on failure."""
    env = dict(os.environ, COLUMNS="200", NO_COLOR="1", TERM="dumb")
    try:
        p = subprocess.run([*sphpose, *words, "--help"], capture_output=True, text=True, env=env,
                           timeout=120)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return p.stdout + p.stderr if p.returncode == 0 else ""


def has_option(help_text: str, option: str) -> bool:
    """Whether ``option`` (e.g. ``"--set"``) appears as a whole option name in ``help_text``."""
    return re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", help_text) is not None


def prepare_data(opts: AblateOptions, sphpose: list[str], runner: CommandRunner,
                 log: Callable[[str], None]) -> tuple[Path, str]:
    """The dataset folder: ``--data``, or the embedded synthetic set rendered (resumable).

    Returns (folder, the prepare command shown in footers or "").
    """
    if opts.data is not None:
        if not Path(opts.data).is_dir():
            raise SphposeError(f"{opts.data}: dataset folder not found")
        return Path(opts.data), ""
    data = Path("datasets") / f"synthetic-{opts.profile}"
    argv = [*sphpose, "prepare", "synthetic", "--profile", opts.profile, "--out", str(data)]
    log(f"ablations: preparing {data} (resumable; skipped when complete)")
    rc = runner(argv, Path(opts.runs_root) / "logs" / f"prepare-{opts.profile}.log", dict(os.environ))
    if rc != 0:
        raise SphposeError(f"sphpose prepare synthetic exited {rc} "
                           f"(log: {Path(opts.runs_root) / 'logs' / f'prepare-{opts.profile}.log'})")
    return data, display_command(argv, sphpose)


def dataset_info(data: Path) -> tuple[str, set[int], dict[int, float]]:
    """(name, symmetric obj_ids, {obj_id: diameter metres}) of a prepared dataset."""
    from sphpose_cli.data.bop import BopDataset

    ds = BopDataset(data)
    name = ds.manifest.name if ds.manifest is not None else ""
    return name, set(ds.symmetric_obj_ids), {i: o.diameter_m for i, o in ds.objects.items()}


def mnist_task(opts: AblateOptions, sphpose: list[str], runner: CommandRunner, env: dict,
               seed_flag: bool) -> Callable[[], dict]:
    """A task running ``sphpose mnist`` (cached in ``runs/ablations/mnist-<key>/``)."""
    key = hashlib.sha256(json.dumps({"profile": opts.profile, "seed": opts.seed if seed_flag else None})
                         .encode()).hexdigest()[:16]
    out = Path(opts.runs_root) / f"mnist-{key}"
    argv = [*sphpose, "mnist", "--profile", opts.profile, "--out", str(out)]
    if seed_flag:
        argv += ["--seed", str(opts.seed)]
    cmd = display_command(argv, sphpose)

    def task() -> dict:
        table = out / "table_mnist.csv"
        if opts.force or not (out / MNIST_MARKER).is_file() or not table.is_file():
            rc = runner(argv, out / "logs" / "mnist.log", env)
            if rc != 0 or not table.is_file():
                raise SphposeError(f"sphpose mnist exited {rc} (log: {out / 'logs' / 'mnist.log'})")
            write_json(out / MNIST_MARKER, {"command": cmd, "profile": opts.profile})
        return {"table": table, "command": cmd, "seed": opts.seed if seed_flag else None}

    return task


def collect_rows(plan: Plan, suite_name: str, results: dict[str, object], runs_root: Path,
                 symmetric: set[int], diameters: dict[int, float]) -> tuple[list[Row], dict[str, list[Path]]]:
    """Rows of one suite from the runs' ``errors.csv``, plus the per-object table files."""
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
                err = load_errors(edir / "ycb" / "errors.csv")
                for m in suite.metrics:
                    val, n = compute_metric(m, err, symmetric, diameters)
                    row.values[m.column] = val
                    row.n[m.column] = n
            except (SphposeError, ValueError) as exc:
                row.error = str(exc)
        per_object[v] = [edir / t / f"table_{t}.csv" for t in suite.eval_tables]
        rows.append(row)
    return rows, per_object


def run_ablations(opts: AblateOptions, *, sphpose: list[str] | None = None,
                  runner: CommandRunner = subprocess_runner, backend: ConfigBackend | None = None,
                  probe: HelpProbe = subprocess_help, log: Callable[[str], None] = print) -> AblateReport:
    """Run the suites of ``opts`` and write their tables under ``opts.out``.

    Tables are written even when some runs fail (their rows say so) — except a table whose rows
    all failed, which is left as it was; a failure then raises :class:`SphposeError` naming the
    failed rows, after everything else is done.
    """
    from sphpose_cli.experiments.ablation.figure import summary_figure
    from sphpose_cli.experiments.ablation.runner import job_env

    t0 = time.monotonic()
    try:
        suites = [s for name in opts.suites for s in resolve_suites(name)]
    except ValueError as exc:
        raise SphposeError(str(exc)) from None
    suites = list(dict.fromkeys(suites))
    sphpose = sphpose or default_sphpose()
    backend = backend or SphposeConfigBackend()
    report = AblateReport()
    pose = [s for s in suites if s in SUITES]
    extra: dict[str, Callable[[], object]] = {}
    if "mnist" in suites:
        seed_flag = has_option(probe(sphpose, ["mnist"]), "--seed")
        extra["mnist"] = mnist_task(opts, sphpose, runner, job_env(opts.jobs), seed_flag)
    plan = None
    name, symmetric, diameters = "", set(), {}
    if pose:
        data, _ = prepare_data(opts, sphpose, runner, log)
        name, symmetric, diameters = dataset_info(data)
        infer_set = has_option(probe(sphpose, ["infer"]), "--set")
        plan = build_plan(pose, opts.profile, data, opts.seed, backend, infer_set, epochs=opts.epochs,
                          max_steps=opts.max_steps)
    report.plan = plan
    if plan is None:
        plan = Plan(opts.profile, Path(opts.data or "."), opts.seed, 0, {}, {}, [], False, "")
    results = execute_plan(plan, Path(opts.runs_root), jobs=opts.jobs, force=opts.force,
                           sphpose=sphpose, runner=runner, device=opts.device, extra=extra, log=log)
    report.results = results
    footer = Footer(opts.profile, str(plan.data), name, opts.seed, plan.epochs, str(opts.runs_root),
                    plan.infer_set, plan.max_steps)
    tables: dict[str, list[Row]] = {}
    for s in pose:
        rows, per_object = collect_rows(plan, s, results, Path(opts.runs_root), symmetric, diameters)
        report.failures += [f"{s}/{r.variant}: {r.error}" for r in rows if r.error]
        if all(r.error for r in rows):
            log(f"ablations: every row of {s} failed; {Path(opts.out) / s}.csv left as it was")
            continue
        tables[s] = rows
        report.written += write_suite(Path(opts.out), SUITES[s], rows, footer, per_object)
    if "mnist" in extra:
        out = results["mnist"]
        if isinstance(out, Exception):
            report.failures.append(f"mnist: {out}")
        else:
            report.written += write_mnist(Path(opts.out), out["table"], out["command"],
                                          opts.profile, out["seed"])
    if tables:
        report.written.append(summary_figure(Path(opts.out) / "summary.png", tables))
    report.seconds = time.monotonic() - t0
    if report.failures:
        raise SphposeError(f"{len(report.failures)} ablation row(s) failed (tables written with "
                           f"the rest): " + "; ".join(report.failures))
    return report
