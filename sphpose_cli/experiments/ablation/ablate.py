"""``sphpose ablate``: prepare the data, run the deduplicated plan, write every table.

The one library entry point is :func:`run_ablations`; the CLI only parses options into
:class:`AblateOptions`. The runs go one of two ways: in this process (``--jobs N`` subprocesses,
:func:`.runner.execute_plan`) or as submitit jobs (``--launcher local|slurm``, :mod:`.launch`).
``--status`` reports, ``--dry-run`` prints, ``--collect`` writes the tables from the cache; none
of them submits anything. Everything that touches the outside (the ``sphpose`` command, the
config tree, ``--help`` probing) is injectable so that tests drive it with a fake ``sphpose``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from sphpose_cli.errors import SphposeError
from sphpose_cli.experiments.ablation import launch as L
from sphpose_cli.experiments.ablation.collect import write_tables
from sphpose_cli.experiments.ablation.jobs import STATES, RunState
from sphpose_cli.experiments.ablation.plan import ConfigBackend, Plan, SphposeConfigBackend, build_plan
from sphpose_cli.experiments.ablation.runner import (CommandRunner, RunResult, default_sphpose,
                                                     display_command, execute_plan, is_done, job_env,
                                                     run_commands, run_dir_of, subprocess_runner)
from sphpose_cli.experiments.ablation.suites import SUITES, resolve_suites
from sphpose_cli.experiments.ablation.tables import Footer
from sphpose_cli.utils.atomic import check_output_dir, write_json
from sphpose_cli.utils.progress import Progress, or_null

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
    launcher: str | None = None  # None: this process (--jobs); "local" | "slurm": submitit jobs
    slurm: L.SlurmOptions = field(default_factory=L.SlurmOptions)
    status: bool = False   # report per variant, submit nothing
    collect: bool = False  # tables from the cache, submit nothing
    dry_run: bool = False  # print the jobs and their commands, submit nothing
    wait: bool = True      # --launcher: wait for the jobs, then write the tables
    poll_s: float = 10.0   # --launcher: seconds between looks at the cache


@dataclass
class AblateReport:
    """What a call did: tables written, run results, failures, seconds."""

    written: list[Path] = field(default_factory=list)
    results: dict[str, object] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    plan: Plan | None = None
    seconds: float = 0.0
    states: dict[str, RunState] = field(default_factory=dict)  # --launcher / --status / --collect
    lines: list[str] = field(default_factory=list)             # what --status / --dry-run printed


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
    if opts.status or opts.collect or opts.dry_run:  # these never render
        if opts.dry_run and not (data / "dataset.json").is_file():
            log(f"ablations: would first run: {display_command(argv, sphpose)} (run keys below "
                "assume the dataset as it is now)")
        elif not data.is_dir():
            raise SphposeError(f"{data}: dataset folder not found (run sphpose ablate once to prepare it)")
        return data, display_command(argv, sphpose)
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




# --------------------------------------------------------------------------- MNIST


def mnist_out(opts: AblateOptions, seed_flag: bool) -> Path:
    """``runs/ablations/mnist-<key>/``, keyed by (profile, seed)."""
    key = hashlib.sha256(json.dumps({"profile": opts.profile, "seed": opts.seed if seed_flag else None})
                         .encode()).hexdigest()[:16]
    return Path(opts.runs_root) / f"mnist-{key}"


def _mnist_argv(opts: AblateOptions, sphpose: list[str], seed_flag: bool) -> list[str]:
    argv = [*sphpose, "mnist", "--profile", opts.profile, "--out", str(mnist_out(opts, seed_flag))]
    return argv + (["--seed", str(opts.seed)] if seed_flag else [])


def mnist_done(out: Path) -> bool:
    return (out / MNIST_MARKER).is_file() and (out / "table_mnist.csv").is_file()


def mnist_task(opts: AblateOptions, sphpose: list[str], runner: CommandRunner, env: dict,
               seed_flag: bool) -> Callable[[], dict]:
    """A task running ``sphpose mnist`` (cached in ``runs/ablations/mnist-<key>/``)."""
    out = mnist_out(opts, seed_flag)
    argv = _mnist_argv(opts, sphpose, seed_flag)
    cmd = display_command(argv, sphpose)

    def task() -> dict:
        table = out / "table_mnist.csv"
        if opts.force or not mnist_done(out):
            rc = runner(argv, out / "logs" / "mnist.log", env)
            if rc != 0 or not table.is_file():
                raise SphposeError(f"sphpose mnist exited {rc} (log: {out / 'logs' / 'mnist.log'})")
            write_json(out / MNIST_MARKER, {"command": cmd, "profile": opts.profile})
        return {"table": table, "command": cmd, "seed": opts.seed if seed_flag else None}

    return task


def run_mnist_task(opts: AblateOptions, sphpose: list[str], env: dict, seed_flag: bool) -> dict:
    """The MNIST task inside a submitit job (module-level: pickled by reference)."""
    return mnist_task(opts, sphpose, L.job_runner, env, seed_flag)()


# --------------------------------------------------------------------------- jobs


def sweep_tasks(plan: Plan, opts: AblateOptions, sphpose: list[str], seed_flag: bool | None) -> list[L.SweepTask]:
    """One :class:`~.launch.SweepTask` per distinct run (+ MNIST when ``seed_flag`` is not None)."""
    root = Path(opts.runs_root)
    gpus = opts.slurm.gpus_per_task if opts.launcher == "slurm" else 0
    threads = 0 if opts.launcher == "slurm" else int(job_env(opts.jobs)["OMP_NUM_THREADS"])
    tasks = []
    for run in plan.runs.values():
        rdir = run_dir_of(root, run.key)
        prefix = L.torchrun_prefix(gpus) if gpus > 1 else None
        cmds = run_commands(plan, run, rdir, sphpose, opts.device, prefix)
        tasks.append(L.SweepTask(run.key, rdir, ", ".join(f"{s}/{v}" for s, v in run.variants),
                                 L.RunJob(plan, run.key, root, sphpose, threads, opts.device, gpus),
                                 functools.partial(is_done, rdir, run), [c for v in cmds.values() for c in v]))
    if seed_flag is not None:
        out = mnist_out(opts, seed_flag)
        env = job_env(1 if opts.launcher == "slurm" else opts.jobs)
        job = L.TaskJob(functools.partial(run_mnist_task, opts, sphpose, env, seed_flag))
        tasks.append(L.SweepTask("mnist", out, "mnist", job, functools.partial(mnist_done, out),
                                 [display_command(_mnist_argv(opts, sphpose, seed_flag), sphpose)]))
    return tasks


def cached_results(plan: Plan, opts: AblateOptions, sphpose: list[str], states: dict[str, RunState],
                   seed_flag: bool | None) -> dict[str, object]:
    """Results as the cache has them: a :class:`RunResult` per run (not ok unless cached, its
    error naming the state, job and log), the MNIST result or an exception."""
    out: dict[str, object] = {}
    for run in plan.runs.values():
        st = states[run.key]
        res = RunResult(run.key, ok=st.state == "cached",
                        commands=run_commands(plan, run, run_dir_of(Path(opts.runs_root), run.key), sphpose,
                                              opts.device))
        if not res.ok:
            res.error = (f"{st.state}" + (f": {st.detail}" if st.detail else "")
                         + (f" (job {st.job_id}, log {st.log})" if st.job_id else " (never submitted)"))
        out[run.key] = res
    if seed_flag is not None:
        st = states["mnist"]
        mout = mnist_out(opts, seed_flag)
        out["mnist"] = ({"table": mout / "table_mnist.csv", "seed": opts.seed if seed_flag else None,
                         "command": display_command(_mnist_argv(opts, sphpose, seed_flag), sphpose)}
                        if st.state == "cached" else SphposeError(f"{st.state} {st.detail}".strip()))
    return out


def status_lines(plan: Plan, tasks: list[L.SweepTask], states: dict[str, RunState]) -> list[str]:
    """The ``--status`` table: one line per variant (state, run, job id, log), then the counts."""
    rows = [("variant", "state", "run", "job", "log")]
    for (s, v), ref in plan.refs.items():
        st = states[ref.run_key]
        rows.append((f"{s}/{v}", st.state, ref.run_key, st.job_id or "-", st.log or "-"))
    if "mnist" in states:
        st = states["mnist"]
        rows.append(("mnist", st.state, tasks[-1].run_dir.name, st.job_id or "-", st.log or "-"))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r[:4], widths)) + "  " + r[4] for r in rows]
    for st in states.values():
        if st.state == "failed" and st.detail:
            lines.append(f"{st.key}: failed: {st.detail}")
    counts = {k: sum(st.state == k for st in states.values()) for k in STATES}
    lines.append(f"{len(states)} job(s): " + ", ".join(f"{n} {k}" for k, n in counts.items() if n))
    return lines


def dry_run_lines(tasks: list[L.SweepTask], states: dict[str, RunState], opts: AblateOptions) -> list[str]:
    """What ``--launcher`` would submit: per job its state, resources and commands."""
    launcher = opts.launcher or "local"
    lines = []
    for t in tasks:
        st = states[t.key]
        todo = opts.force or st.state in ("new", "failed")
        head = "submit" if todo else f"skip ({st.state})"
        lines.append(f"job {t.key} [{t.label}]: {head}; {launcher}: "
                     + " ".join(L.sbatch_options(launcher, opts.slurm, f"sphpose-{t.key}")))
        lines += [f"    {c}" for c in t.commands]
    return lines


# --------------------------------------------------------------------------- entry point


def run_ablations(opts: AblateOptions, *, sphpose: list[str] | None = None,
                  runner: CommandRunner = subprocess_runner, backend: ConfigBackend | None = None,
                  probe: HelpProbe = subprocess_help, progress: Progress | None = None) -> AblateReport:
    """Run the suites of ``opts`` (or report, print, collect) and write their tables under ``opts.out``.

    Every status line (a run done, a job submitted, the ``--status`` table) goes to
    ``progress.message`` (:class:`~sphpose_cli.utils.progress.Progress`; None: nowhere).

    Tables are written even when some runs fail (their rows say so) — except a table whose rows
    all failed, which is left as it was; a failure then raises :class:`SphposeError` naming the
    failed rows, after everything else is done.
    """
    t0 = time.monotonic()
    log = or_null(progress).message
    check_output_dir(opts.out, "--out")                 # before any training: a file there ends it now
    check_output_dir(opts.runs_root, "--runs")
    try:
        suites = [s for name in opts.suites for s in resolve_suites(name)]
    except ValueError as exc:
        raise SphposeError(str(exc)) from None
    if opts.launcher is not None and opts.launcher not in L.LAUNCHERS:
        raise SphposeError(f"--launcher must be one of {', '.join(L.LAUNCHERS)}, got {opts.launcher!r}")
    suites = list(dict.fromkeys(suites))
    sphpose = sphpose or default_sphpose()
    backend = backend or SphposeConfigBackend()
    report = AblateReport()
    pose = [s for s in suites if s in SUITES]
    seed_flag = has_option(probe(sphpose, ["mnist"]), "--seed") if "mnist" in suites else None
    name, symmetric, diameters = "", set(), {}
    if pose:
        data, _ = prepare_data(opts, sphpose, runner, log)
        infer_set = has_option(probe(sphpose, ["infer"]), "--set")
        plan = build_plan(pose, opts.profile, data, opts.seed, backend, infer_set, epochs=opts.epochs,
                          max_steps=opts.max_steps)
        report.plan = plan
    else:
        plan = Plan(opts.profile, Path(opts.data or "."), opts.seed, 0, {}, {}, [], False, "")
    tasks = sweep_tasks(plan, opts, sphpose, seed_flag)
    if opts.status or opts.dry_run:
        report.states = L.states(tasks)
        report.lines = (status_lines(plan, tasks, report.states) if opts.status
                        else dry_run_lines(tasks, report.states, opts))
        for line in report.lines:
            log(line)
        return report
    if opts.collect or opts.launcher:
        if not opts.collect:
            report.states = L.launch(tasks, opts.launcher, opts.slurm, parallel=opts.jobs, force=opts.force,
                                     wait=opts.wait, poll_s=opts.poll_s, log=log)
            if not opts.wait:
                log("ablations: submitted; `sphpose ablate --status` shows the jobs, the same command "
                    "again (or --collect) writes the tables once they are done")
                report.seconds = time.monotonic() - t0
                return report
        report.states = L.states(tasks)
        results = cached_results(plan, opts, sphpose, report.states, seed_flag)
    else:
        extra = ({"mnist": mnist_task(opts, sphpose, runner, job_env(opts.jobs), seed_flag)}
                 if seed_flag is not None else {})
        results = execute_plan(plan, Path(opts.runs_root), jobs=opts.jobs, force=opts.force,
                               sphpose=sphpose, runner=runner, device=opts.device, extra=extra, log=log)
    report.results = results
    if pose:
        name, symmetric, diameters = dataset_info(plan.data)
    footer = Footer(opts.profile, str(plan.data), name, opts.seed, plan.epochs, str(opts.runs_root),
                    plan.infer_set, plan.max_steps)
    report.written, report.failures = write_tables(
        Path(opts.out), plan, pose, results, footer, Path(opts.runs_root), symmetric, diameters,
        mnist=results.get("mnist") if seed_flag is not None else None, profile=opts.profile, log=log)
    report.seconds = time.monotonic() - t0
    if report.failures:
        raise SphposeError(f"{len(report.failures)} ablation row(s) failed (tables written with "
                           f"the rest): " + "; ".join(report.failures))
    return report
