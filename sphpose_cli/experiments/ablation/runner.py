"""Execute an ablation :class:`~sphpose_cli.experiments.ablation.plan.Plan`: cached, resumable, parallel.

Layout of one run (``runs/ablations/<key>/``)::

    config.json, metrics.jsonl, checkpoints/latest.pt ...   written by ``sphpose train``
    ablation_train.json          our marker: the training finished (inputs, command, seconds)
    logs/train.log               stdout+stderr of the training
    eval/<slug>/preds.csv        ``sphpose infer`` output
    eval/<slug>/<table>/         ``sphpose eval --table <table>`` output (errors.csv, table_*.csv)
    eval/<slug>/ablation_eval.json   marker: this evaluation finished

A run with its marker is reused; one without it is trained again, with ``--resume`` when a
checkpoint exists (a killed run continues); ``force`` deletes the run first. Runs are
independent subprocesses, at most ``jobs`` at a time; each gets ``OMP_NUM_THREADS`` = the
threads available divided by ``jobs``.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from sphpose_cli.experiments.ablation.plan import EvalSpec, Plan, RunSpec
from sphpose_cli.utils.atomic import write_json

TRAIN_MARKER = "ablation_train.json"
EVAL_MARKER = "ablation_eval.json"

#: run one command: (argv, log file, environment) -> exit code.
CommandRunner = Callable[[list[str], Path, dict], int]

_RUNNING: set = set()          # Popen objects of subprocess_runner, for interrupt_running
_RUNNING_LOCK = threading.Lock()


def default_sphpose() -> list[str]:
    """The ``sphpose`` of this interpreter: ``[python, -m, sphpose_cli]``."""
    return [sys.executable, "-m", "sphpose_cli"]


def subprocess_runner(argv: list[str], log: Path, env: dict, ignore_signals: tuple[int, ...] = ()) -> int:
    """Run ``argv`` with stdout+stderr appended to ``log``; return its exit code.

    ignore_signals: signals the command starts with ignored (a Slurm job's time-limit signal
    goes to every process of the job; only the job itself must act on it).

    The log ends with ``# exit RC, wall W s, cpu C s`` (C: user+system seconds of the process
    and the children it waited for, e.g. DataLoader workers) — the budget in docs/ablations.md
    is computed from these lines.
    """
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "ab") as fh:
        fh.write(f"$ {shlex.join(argv)}\n".encode())
        fh.flush()
        t0 = time.monotonic()
        ignore = (lambda: [signal.signal(s, signal.SIG_IGN) for s in ignore_signals]) if ignore_signals else None
        proc = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT, env=env, preexec_fn=ignore)
        with _RUNNING_LOCK:
            _RUNNING.add(proc)
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        except BaseException:
            proc.wait()
            raise
        finally:
            with _RUNNING_LOCK:
                _RUNNING.discard(proc)
        proc.returncode = rc = os.waitstatus_to_exitcode(status)
        fh.write(f"# exit {rc}, wall {time.monotonic() - t0:.1f} s, "
                 f"cpu {usage.ru_utime + usage.ru_stime:.1f} s\n".encode())
        return rc


def interrupt_running(wait_s: float = 0.0) -> int:
    """Send SIGINT to every command :func:`subprocess_runner` is waiting on (they save a
    checkpoint and exit; a rerun resumes them). Returns how many were signalled.

    wait_s: then wait up to that many seconds for them to exit, without reaping them (the
    runner waiting on each still gets its exit code) — for a signal handler that must not
    return before the checkpoints are on disk.
    """
    with _RUNNING_LOCK:
        procs = list(_RUNNING)
    for p in procs:
        try:
            p.send_signal(signal.SIGINT)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + wait_s
    for p in procs:
        while time.monotonic() < deadline:
            try:
                if os.waitid(os.P_PID, p.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None:
                    break
            except ChildProcessError:
                break
            time.sleep(0.05)
    return len(procs)


def display_command(argv: list[str], sphpose: list[str]) -> str:
    """``argv`` as a shell line, the ``sphpose`` prefix shown as ``sphpose``."""
    if argv[: len(sphpose)] == sphpose:
        argv = ["sphpose", *argv[len(sphpose):]]
    return shlex.join(str(a) for a in argv)


def job_env(jobs: int, base: dict | None = None) -> dict:
    """Environment of one job: threads (``OMP_NUM_THREADS`` or the CPU count) split over ``jobs``."""
    env = dict(os.environ if base is None else base)
    total = int(env.get("OMP_NUM_THREADS") or os.cpu_count() or 1)
    threads = str(max(1, total // max(1, jobs)))
    env["OMP_NUM_THREADS"] = threads
    env["MKL_NUM_THREADS"] = threads
    return env


# --------------------------------------------------------------------------- commands


def train_argv(plan: Plan, run: RunSpec, run_dir: Path, sphpose: list[str], resume: bool,
               device: str | None = None) -> list[str]:
    """``sphpose train`` for ``run`` (overrides as repeated ``--set``)."""
    argv = [*sphpose, "train", "--data", str(plan.data), "--out", str(run_dir),
            "--profile", plan.profile, "--seed", str(plan.seed), "--epochs", str(plan.epochs)]
    if plan.max_steps:
        argv += ["--max-steps", str(plan.max_steps)]
    for o in run.train_overrides:
        argv += ["--set", o]
    if device:
        argv += ["--device", device]
    if resume:
        argv.append("--resume")
    return argv


def infer_argv(plan: Plan, run_dir: Path, ev: EvalSpec, sphpose: list[str]) -> list[str]:
    """``sphpose infer`` over the test split of the plan's dataset."""
    argv = [*sphpose, "infer", "--run", str(run_dir), "--data", str(plan.data), "--split", "test",
            "--out", str(run_dir / "eval" / ev.slug / "preds.csv")]
    for o in ev.infer_overrides:
        argv += ["--set", o]
    return argv


def eval_argv(plan: Plan, run_dir: Path, ev: EvalSpec, table: str, sphpose: list[str]) -> list[str]:
    """``sphpose eval`` of one evaluation's predictions into ``eval/<slug>/<table>/``."""
    edir = run_dir / "eval" / ev.slug
    return [*sphpose, "eval", "--data", str(plan.data), "--predictions", str(edir / "preds.csv"),
            "--table", table, "--out", str(edir / table)]


# --------------------------------------------------------------------------- execution


@dataclass
class RunResult:
    """Outcome of one run: ok, what was (re)done, the commands, seconds, error text."""

    key: str
    ok: bool = True
    trained: bool = False
    resumed: bool = False
    evaluated: list[str] = field(default_factory=list)
    commands: dict[str, list[str]] = field(default_factory=dict)  # "train" / slug -> lines
    seconds: float = 0.0
    error: str = ""


def run_commands(plan: Plan, run: RunSpec, run_dir: Path, sphpose: list[str], device: str | None = None,
                 train_prefix: list[str] | None = None) -> dict[str, list[str]]:
    """The command lines of ``run``: ``{"train": [line], <eval slug>: [infer, eval...]}``."""
    train = train_argv(plan, run, run_dir, train_prefix or sphpose, resume=False, device=device)
    out = {"train": [display_command(train, sphpose)]}
    for ev in run.evals.values():
        cmds = [infer_argv(plan, run_dir, ev, sphpose)] + [eval_argv(plan, run_dir, ev, t, sphpose)
                                                            for t in ev.tables]
        out[ev.slug] = [display_command(c, sphpose) for c in cmds]
    return out


def run_dir_of(runs_root: Path, key: str) -> Path:
    return Path(runs_root) / key


def is_trained(run_dir: Path) -> bool:
    """Whether the run's training finished (our marker exists)."""
    return (run_dir / TRAIN_MARKER).is_file()


def is_done(run_dir: Path, run: RunSpec) -> bool:
    """Whether ``run`` is complete in the cache: trained and every evaluation finished."""
    return is_trained(run_dir) and all(is_evaluated(run_dir, ev) for ev in run.evals.values())


def is_evaluated(run_dir: Path, ev: EvalSpec) -> bool:
    """Whether evaluation ``ev`` finished with every table it needs."""
    marker = run_dir / "eval" / ev.slug / EVAL_MARKER
    if not marker.is_file():
        return False
    done = set(json.loads(marker.read_text()).get("tables", []))
    return set(ev.tables) <= done


def execute_run(plan: Plan, run: RunSpec, runs_root: Path, *, sphpose: list[str],
                runner: CommandRunner, env: dict, force: bool = False,
                device: str | None = None, train_prefix: list[str] | None = None) -> RunResult:
    """Train (or reuse, or resume) one run, then run each of its missing evaluations.

    train_prefix: the ``sphpose`` of the training only (e.g. ``torchrun ... -m sphpose_cli``
    for a variant on several GPUs); default ``sphpose``.
    """
    train_sphpose = train_prefix or sphpose
    t0 = time.monotonic()
    res = RunResult(run.key)
    rdir = run_dir_of(runs_root, run.key)
    if force and rdir.exists():
        shutil.rmtree(rdir)
    logs = rdir / "logs"
    res.commands = run_commands(plan, run, rdir, sphpose, device, train_prefix)
    if not is_trained(rdir):
        res.resumed = (rdir / "checkpoints" / "latest.pt").is_file()
        if (rdir / "eval").exists():
            shutil.rmtree(rdir / "eval")  # evaluations of an unfinished training are stale
        argv = train_argv(plan, run, rdir, train_sphpose, resume=res.resumed, device=device)
        rdir.mkdir(parents=True, exist_ok=True)
        ts = time.monotonic()
        rc = runner(argv, logs / "train.log", env)
        if rc != 0:
            res.ok, res.error = False, f"train exited {rc} (log: {logs / 'train.log'})"
            res.seconds = time.monotonic() - t0
            return res
        res.trained = True
        write_json(rdir / TRAIN_MARKER, {
            "key": run.key, "config_hash": run.config_hash, "profile": plan.profile,
            "overrides": list(run.train_overrides), "seed": plan.seed, "epochs": plan.epochs,
            "max_steps": plan.max_steps, "data": str(plan.data), "data_fingerprint": plan.data_fingerprint,
            "variants": [f"{s}/{v}" for s, v in run.variants],
            "command": res.commands["train"][0], "resumed": res.resumed,
            "seconds": round(time.monotonic() - ts, 1), "finished": time.strftime("%Y-%m-%d %H:%M:%S")})
    for ev in run.evals.values():
        cmds = [infer_argv(plan, rdir, ev, sphpose)] + [eval_argv(plan, rdir, ev, t, sphpose)
                                                         for t in ev.tables]
        if is_evaluated(rdir, ev):
            continue
        ts = time.monotonic()
        (rdir / "eval" / ev.slug).mkdir(parents=True, exist_ok=True)
        for argv in cmds:
            rc = runner(argv, logs / f"eval-{ev.slug}.log", env)
            if rc != 0:
                res.ok = False
                res.error = f"{argv[len(sphpose)]} exited {rc} (log: {logs / f'eval-{ev.slug}.log'})"
                res.seconds = time.monotonic() - t0
                return res
        write_json(rdir / "eval" / ev.slug / EVAL_MARKER, {
            "tables": list(ev.tables), "infer_overrides": list(ev.infer_overrides),
            "commands": res.commands[ev.slug], "seconds": round(time.monotonic() - ts, 1)})
        res.evaluated.append(ev.slug)
    res.seconds = time.monotonic() - t0
    return res


def run_parallel(tasks: dict[str, Callable[[], object]], jobs: int,
                 on_done: Callable[[str, object], None] | None = None) -> dict[str, object]:
    """Run the callables of ``tasks`` at most ``jobs`` at a time; return {name: result}.

    A task that raises yields its exception as the result (the others still run).
    """
    results: dict[str, object] = {}
    lock = threading.Lock()

    def wrap(name: str, fn: Callable[[], object]) -> None:
        try:
            out = fn()
        except Exception as exc:  # noqa: BLE001 - reported per task
            out = exc
        with lock:
            results[name] = out
            if on_done is not None:
                on_done(name, out)

    pool = ThreadPoolExecutor(max_workers=max(1, jobs))
    try:
        futures = [pool.submit(wrap, n, fn) for n, fn in tasks.items()]
        for f in futures:
            f.result()
    except BaseException:
        # Ctrl-C (or SIGINT to this process only): start nothing new, pass SIGINT on to the
        # running commands (they save a checkpoint; a rerun resumes them), wait for them.
        pool.shutdown(wait=False, cancel_futures=True)
        interrupt_running()
        pool.shutdown(wait=True)
        raise
    pool.shutdown(wait=True)
    return {n: results[n] for n in tasks}


def execute_plan(plan: Plan, runs_root: Path, *, jobs: int = 1, force: bool = False,
                 sphpose: list[str] | None = None, runner: CommandRunner = subprocess_runner,
                 device: str | None = None, extra: dict[str, Callable[[], object]] | None = None,
                 log: Callable[[str], None] = print) -> dict[str, object]:
    """Run every run of ``plan`` (plus ``extra`` tasks, e.g. MNIST) up to ``jobs`` in parallel.

    Returns {run key or extra name: :class:`RunResult` or the extra's result/exception}.
    """
    sphpose = sphpose or default_sphpose()
    env = job_env(jobs)
    tasks: dict[str, Callable[[], object]] = {}
    for run in plan.runs.values():
        tasks[run.key] = (lambda r=run: execute_run(plan, r, runs_root, sphpose=sphpose,
                                                    runner=runner, env=env, force=force,
                                                    device=device))
    tasks.update(extra or {})
    names = {r.key: ", ".join(f"{s}/{v}" for s, v in r.variants) for r in plan.runs.values()}
    counter = {"n": 0}

    def on_done(name: str, out: object) -> None:
        counter["n"] += 1
        head = f"[{counter['n']}/{len(tasks)}] {name}"
        if isinstance(out, RunResult):
            what = ("failed: " + out.error if not out.ok else
                    ("trained" + (" (resumed)" if out.resumed else "") if out.trained else "cached")
                    + (f", evaluated {', '.join(out.evaluated)}" if out.evaluated else ""))
            log(f"{head} ({names[name]}): {what} in {out.seconds:.0f} s")
        elif isinstance(out, Exception):
            log(f"{head}: failed: {out}")
        else:
            log(f"{head}: done")

    log(f"ablations: {len(plan.runs)} distinct trainings for {len(plan.refs)} table rows, "
        f"{len(tasks) - len(plan.runs)} other task(s), {jobs} in parallel, "
        f"OMP_NUM_THREADS={env['OMP_NUM_THREADS']} each")
    return run_parallel(tasks, jobs, on_done)
