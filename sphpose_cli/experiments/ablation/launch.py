"""``sphpose ablate --launcher local|slurm``: every run's train → infer → eval as one submitit job.

``local`` runs each job as a local process through submitit's ``LocalExecutor``; ``slurm``
submits it with ``sbatch`` through submitit's ``SlurmExecutor``. Both go through the same code
here: :class:`RunJob` (pickled by submitit, executed in the job) calls
:func:`.runner.execute_run`, which trains, or resumes from the run's own
``checkpoints/latest.pt``, then evaluates, writing only into its run folder. The submitting
process writes the job record beside the run (:mod:`.jobs`) and, unless told not to wait,
polls the cache until no job is left, then writes the tables (:mod:`.ablate`).

Resubmitting skips cached runs and runs whose job is still queued or running; a failed,
cancelled or timed-out run gets a new job that resumes it. A job that reaches its time limit
(Slurm's ``--signal``, submitit's USR2) forwards SIGINT to the training (it saves
``latest.pt``), then submitit requeues it; the requeued job resumes. A run on several GPUs
(``gpus_per_task > 1``) trains under ``torchrun --standalone --nproc_per_node=G`` inside its job.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Callable

from submitit.helpers import Checkpointable, DelayedSubmission

from sphpose_cli.errors import SphposeError
from sphpose_cli.experiments.ablation import jobs as J
from sphpose_cli.experiments.ablation.plan import Plan
from sphpose_cli.experiments.ablation.runner import (RunResult, execute_run, interrupt_running,
                                                     job_env, subprocess_runner)

LAUNCHERS = ("local", "slurm")
#: seconds a job waits for its training to save a checkpoint when told to stop
SAVE_GRACE_S = 60.0


@dataclass
class SlurmOptions:
    """Resources of one job (``slurm:`` section of ``--slurm-config``, overridden by flags).

    time: minutes (also the local launcher's limit); gpus_per_task > 1 trains under torchrun;
    mem: Slurm's ``--mem`` text (``"32G"``); extra: more ``sbatch`` options
    (``"--qos=high"``, ``"--constraint=a100"``).
    """

    partition: str | None = None
    time: int = 240
    gpus_per_task: int = 0
    cpus_per_task: int | None = None
    mem: str | None = None
    account: str | None = None
    extra: tuple[str, ...] = ()


def parse_time_min(text: str | int) -> int:
    """Slurm time text → minutes: ``"90"``, ``"1:30:00"``, ``"2-00:00:00"``, ``"45:00"`` (m:s)."""
    s = str(text).strip()
    try:
        days, _, rest = s.rpartition("-")
        parts = [int(p) for p in rest.split(":")]
        d = int(days) if days else 0
        if len(parts) == 1:
            h, m, sec = (parts[0], 0, 0) if days else (0, parts[0], 0)
        elif len(parts) == 2:
            h, m, sec = (parts[0], parts[1], 0) if days else (0, parts[0], parts[1])
        elif len(parts) == 3:
            h, m, sec = parts
        else:
            raise ValueError
    except ValueError:
        raise SphposeError(f"--time: expected minutes or [D-]HH:MM:SS, got {text!r}") from None
    total = d * 1440 + h * 60 + m + (1 if sec else 0)
    if total <= 0:
        raise SphposeError(f"--time must be positive, got {text!r}")
    return total


def slurm_options(config_file: Path | None = None, **flags) -> SlurmOptions:
    """:class:`SlurmOptions` from the ``slurm:`` section of a YAML/JSON file, then ``flags``
    (None = not given). An unknown key is an error naming the file."""
    from sphpose_cli.config import read_config_file
    from sphpose_cli.errors import InputError

    values: dict = {}
    if config_file is not None:
        section = read_config_file(config_file).get("slurm", {})
        if not isinstance(section, dict):
            raise InputError(config_file, "'slurm' must be a mapping")
        known = {f.name for f in fields(SlurmOptions)}
        bad = sorted(set(section) - known)
        if bad:
            raise InputError(config_file, f"unknown slurm key(s) {', '.join(bad)}; "
                             f"known: {', '.join(sorted(known))}")
        values.update(section)
    values.update({k: v for k, v in flags.items() if v is not None and v != ()})
    if "time" in values:
        values["time"] = parse_time_min(values["time"])
    if isinstance(values.get("extra"), str):
        values["extra"] = tuple(shlex.split(values["extra"]))
    values["extra"] = tuple(values.get("extra", ()))
    return SlurmOptions(**values)


def extra_parameters(extra: tuple[str, ...]) -> dict[str, object]:
    """``("--qos=high", "--exclusive")`` → ``{"qos": "high", "exclusive": True}`` (sbatch lines)."""
    out: dict[str, object] = {}
    for item in extra:
        if not item.startswith("--"):
            raise SphposeError(f"--slurm-extra: expected --name[=value] options, got {item!r}")
        name, eq, value = item[2:].partition("=")
        out[name.replace("-", "_")] = value if eq else True
    return out


def torchrun_prefix(gpus: int) -> list[str]:
    """``sphpose`` under torchrun on ``gpus`` local GPUs (one process each)."""
    return [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={gpus}",
            "--module", "sphpose_cli"]


# --------------------------------------------------------------------------- the job

_STOP = threading.Event()


def job_runner(argv: list[str], log: Path, env: dict) -> int:
    """The :data:`~.runner.CommandRunner` of a job. Its commands ignore SIGUSR2 and SIGTERM: Slurm
    sends those to every process of a job (time limit, ``scancel``), and only the job acts on
    them, by one SIGINT to the command (the trainer saves ``latest.pt`` and exits). Once the job
    is told to stop, no further command starts (exit code 130)."""
    if _STOP.is_set():
        return 130
    return subprocess_runner(argv, log, env, ignore_signals=(signal.SIGUSR2, signal.SIGTERM))


def _stop(signum, frame) -> None:  # noqa: ARG001 - signal handler
    """SIGTERM/SIGINT in a job (scancel, a killed sweep): the running command saves and exits;
    the run then fails as "exited 130" and a resubmission resumes it."""
    _STOP.set()
    interrupt_running()


class RunJob(Checkpointable):
    """One run of the plan as a job: train (or resume) → infer → eval, into its run folder.

    Raises :class:`SphposeError` when a command fails (the job fails; its result names the log).
    """

    def __init__(self, plan: Plan, key: str, runs_root: Path, sphpose: list[str], threads: int = 0,
                 device: str | None = None, gpus: int = 0):
        """threads: ``OMP_NUM_THREADS`` of its commands (0: Slurm's CPUs per task, else all)."""
        self.plan, self.key, self.runs_root = plan, key, Path(runs_root)
        self.sphpose, self.threads, self.device, self.gpus = list(sphpose), threads, device, gpus

    def __call__(self) -> RunResult:
        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)
        threads = self.threads or int(os.environ.get("SLURM_CPUS_PER_TASK") or os.cpu_count() or 1)
        env = job_env(1, {**os.environ, "OMP_NUM_THREADS": str(threads)})
        res = execute_run(self.plan, self.plan.runs[self.key], self.runs_root, sphpose=self.sphpose,
                          runner=job_runner, env=env, device=self.device,
                          train_prefix=torchrun_prefix(self.gpus) if self.gpus > 1 else None)
        if not res.ok:
            raise SphposeError(res.error)
        return res

    def checkpoint(self, *args, **kwargs) -> DelayedSubmission:
        """Time limit or preemption: the training saves ``latest.pt``; the requeued job resumes."""
        interrupt_running(SAVE_GRACE_S)
        return DelayedSubmission(self, *args, **kwargs)


class TaskJob(Checkpointable):
    """Any other task of the sweep (MNIST) as a job: ``fn()`` (picklable by reference)."""

    def __init__(self, fn: Callable[[], object]):
        self.fn = fn

    def __call__(self) -> object:
        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)
        return self.fn()

    def checkpoint(self, *args, **kwargs) -> DelayedSubmission:
        interrupt_running(SAVE_GRACE_S)
        return DelayedSubmission(self, *args, **kwargs)


# --------------------------------------------------------------------------- submitting


@dataclass
class SweepTask:
    """What the submitter knows of one job: key, run folder, label, the job callable, whether the
    cache has it, and the commands it runs (for ``--dry-run``)."""

    key: str
    run_dir: Path
    label: str
    job: Callable[[], object]
    done: Callable[[], bool]
    commands: list[str] = field(default_factory=list)


def executor(launcher: str, folder: Path, slurm: SlurmOptions, name: str):
    """A submitit executor writing into ``folder`` (inside the run folder)."""
    import submitit

    if launcher == "local":
        ex = submitit.LocalExecutor(folder=str(folder))
        ex.update_parameters(timeout_min=slurm.time)
        return ex
    if launcher != "slurm":
        raise SphposeError(f"--launcher must be one of {', '.join(LAUNCHERS)}, got {launcher!r}")
    try:
        ex = submitit.SlurmExecutor(folder=str(folder))
    except RuntimeError as exc:  # no srun on this machine
        raise SphposeError(f"--launcher slurm: {exc} (submit from a Slurm login node, or use "
                           "--launcher local)") from None
    params = dict(job_name=name, time=slurm.time, nodes=1, ntasks_per_node=1, signal_delay_s=120,
                  stderr_to_stdout=True, additional_parameters=extra_parameters(slurm.extra))
    for k in ("partition", "cpus_per_task", "mem", "account"):
        if getattr(slurm, k) is not None:
            params[k] = getattr(slurm, k)
    if slurm.gpus_per_task:
        params["gpus_per_task"] = slurm.gpus_per_task
    ex.update_parameters(**params)
    return ex


def sbatch_options(launcher: str, slurm: SlurmOptions, name: str) -> list[str]:
    """The resource options a job gets, as ``sbatch`` flags (``--dry-run`` shows them)."""
    if launcher == "local":
        return [f"(local process, limit {slurm.time} min)"]
    out = [f"--job-name={name}", f"--time={slurm.time}"]
    for k in ("partition", "cpus_per_task", "mem", "account", "gpus_per_task"):
        v = getattr(slurm, k)
        if v:
            out.append(f"--{k.replace('_', '-')}={v}")
    return out + list(slurm.extra)


def states(tasks: list[SweepTask]) -> dict[str, J.RunState]:
    """{key: :class:`~.jobs.RunState`} of every task, from the cache and the job records."""
    return {t.key: J.run_state(t.key, t.run_dir, t.done()) for t in tasks}


def submit(task: SweepTask, launcher: str, slurm: SlurmOptions, force: bool = False) -> J.RunState:
    """Submit ``task`` as one job (``force``: delete its run folder first); record it."""
    if force and task.run_dir.exists():
        shutil.rmtree(task.run_dir)
    folder = task.run_dir / "submitit"
    folder.mkdir(parents=True, exist_ok=True)
    job = executor(launcher, folder, slurm, f"sphpose-{task.key}").submit(task.job)
    rec = J.new_record(launcher, job.job_id, folder)
    J.write_record(task.run_dir, rec)
    return J.RunState(task.key, "queued" if launcher == "slurm" else "running", rec.job_id, str(rec.log))


def launch(tasks: list[SweepTask], launcher: str, slurm: SlurmOptions, *, parallel: int = 1,
           force: bool = False, wait: bool = True, poll_s: float = 10.0,
           log: Callable[[str], None] = print) -> dict[str, J.RunState]:
    """Submit every task that is neither cached nor queued/running; with ``wait``, poll until
    no job is left (``local``: at most ``parallel`` jobs at once). Returns the last states."""
    now = states(tasks)
    todo = [t for t in tasks if force and now[t.key].state not in ("queued", "running")
            or now[t.key].state in ("new", "failed")]
    for t in tasks:
        s = now[t.key]
        if t not in todo:
            log(f"ablations: {t.key} ({t.label}): {s.state}" + (f", job {s.job_id}" if s.job_id else ""))
    limit = max(1, parallel) if (launcher == "local" and wait) else len(todo) or 1
    pending = list(todo)

    def fill() -> None:
        live = sum(now[t.key].state in ("queued", "running") for t in tasks)
        while pending and live < limit:
            t = pending.pop(0)
            was = now[t.key].state
            now[t.key] = submit(t, launcher, slurm, force=force)
            live += 1
            log(f"ablations: {t.key} ({t.label}): submitted job {now[t.key].job_id}"
                + (" (resubmitted; resumes from its checkpoint)" if was == "failed" else "")
                + f", log {now[t.key].log}")

    fill()
    if not wait:
        return now
    while True:
        fresh = states(tasks)
        for t in tasks:
            if fresh[t.key].state != now[t.key].state and fresh[t.key].state in ("cached", "failed"):
                log(f"ablations: {t.key} ({t.label}): {fresh[t.key].state}"
                    + (f": {fresh[t.key].detail}" if fresh[t.key].detail else ""))
        now = fresh
        fill()
        if not pending and not any(s.state in ("queued", "running") for s in now.values()):
            return now
        time.sleep(poll_s)
