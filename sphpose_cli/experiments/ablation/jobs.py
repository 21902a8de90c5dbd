"""Where each ablation run stands: the run cache first, then the job submitted for it (issue #14).

The cache (``runs/ablations/<key>/`` with its markers, :mod:`.runner`) is the single source of
truth: a run whose markers are complete is ``cached``, whatever its job says. Otherwise the job
record that the submitting process writes beside the run, ``<run>/ablation_job.json``
(launcher, job id, submitit folder), says whether a job for it is still ``queued`` or
``running``; a run with a record and no live job is ``failed`` (its job failed, was killed or ran
out of time: resubmitting resumes it from its checkpoint); a run with neither is ``new``.

Liveness: a ``local`` job id is the pid of submitit's controller process (alive, not a zombie,
running ``submitit``); a ``slurm`` job is asked of ``squeue`` (PENDING → queued, RUNNING →
running; gone from the queue → finished). Neither needs Slurm accounting.
"""

from __future__ import annotations

import json
import pickle
import subprocess
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from sphpose_cli.utils.atomic import write_json

JOB_RECORD = "ablation_job.json"
#: the run states, in the order ``--status`` counts them.
STATES = ("cached", "queued", "running", "failed", "new")
_SQUEUE = {"PENDING": "queued", "CONFIGURING": "queued", "REQUEUED": "queued", "REQUEUE_HOLD": "queued",
           "RUNNING": "running", "COMPLETING": "running", "SUSPENDED": "running", "STAGE_OUT": "running"}


@dataclass
class JobRecord:
    """A submitted job: launcher ("local" | "slurm"), its id, submitit's folder, when."""

    launcher: str
    job_id: str
    folder: str
    submitted: str = ""

    def paths(self):
        from submitit.core.utils import JobPaths

        return JobPaths(Path(self.folder), self.job_id, 0)

    @property
    def log(self) -> Path:
        """The job's stdout (stderr goes beside it, ``.err``)."""
        return self.paths().stdout


@dataclass
class RunState:
    """State of one run (or the MNIST task): see the module docstring."""

    key: str
    state: str
    job_id: str = ""
    log: str = ""
    detail: str = ""


def write_record(run_dir: Path, rec: JobRecord) -> None:
    """Write ``<run_dir>/ablation_job.json`` atomically (by the submitting process)."""
    write_json(Path(run_dir) / JOB_RECORD, asdict(rec))


def read_record(run_dir: Path) -> JobRecord | None:
    p = Path(run_dir) / JOB_RECORD
    if not p.is_file():
        return None
    try:
        d = json.loads(p.read_text())
        return JobRecord(str(d["launcher"]), str(d["job_id"]), str(d["folder"]), str(d.get("submitted", "")))
    except (ValueError, KeyError, TypeError):
        return None


def new_record(launcher: str, job_id: str, folder: Path) -> JobRecord:
    return JobRecord(launcher, str(job_id), str(folder), time.strftime("%Y-%m-%d %H:%M:%S"))


def _local_alive(pid: str) -> bool:
    try:
        stat = Path(f"/proc/{int(pid)}/stat").read_text()
        cmd = Path(f"/proc/{int(pid)}/cmdline").read_bytes()
    except (OSError, ValueError):
        return False
    state = stat.rsplit(")", 1)[-1].split()[0]
    return state not in ("Z", "X") and b"submitit" in cmd


def squeue_state(job_id: str) -> str | None:
    """Slurm's state of ``job_id`` (e.g. ``PENDING``), None when it is no longer queued."""
    try:
        p = subprocess.run(["squeue", "-h", "-j", str(job_id), "-o", "%T"], capture_output=True,
                           text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    lines = [x.strip() for x in p.stdout.splitlines() if x.strip()]
    return lines[0] if p.returncode == 0 and lines else None


def job_alive(rec: JobRecord) -> str | None:
    """``"queued"`` / ``"running"`` while the job lives, else None."""
    if rec.launcher == "local":
        return "running" if _local_alive(rec.job_id) else None
    return _SQUEUE.get(squeue_state(rec.job_id) or "")


def job_failure(rec: JobRecord) -> str:
    """Why a finished job left its run unfinished: its error, or that it ended without a result."""
    path = rec.paths().result_pickle
    if not path.is_file():
        return "the job ended without a result (killed, cancelled or out of time)"
    try:
        with open(path, "rb") as fh:
            status, value = pickle.load(fh)
    except Exception:  # noqa: BLE001 - an unreadable result is reported as such
        return f"unreadable job result {path}"
    if status == "success":
        return getattr(value, "error", "") or "the job finished but the run is incomplete"
    lines = [x for x in str(value).strip().splitlines() if x.strip()]
    return lines[-1] if lines else "the job failed"


def run_state(key: str, run_dir: Path, done: bool) -> RunState:
    """The state of the run in ``run_dir`` (``done``: its cache markers are complete)."""
    rec = read_record(run_dir)
    job_id, log = (rec.job_id, str(rec.log)) if rec else ("", "")
    if done:
        return RunState(key, "cached", job_id, log)
    if rec is None:
        return RunState(key, "new")
    alive = job_alive(rec)
    if alive:
        return RunState(key, alive, job_id, log)
    return RunState(key, "failed", job_id, log, job_failure(rec))
