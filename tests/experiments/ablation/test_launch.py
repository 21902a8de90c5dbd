"""`--launcher local`: a real two-variant sweep through submitit's LocalExecutor (the Slurm code path).

Each run is one submitit job (a separate process running ``execute_run`` with the fake
``sphpose`` script); the cache decides what is submitted; killing a job and resubmitting reruns
only that run, resuming its checkpoint.
"""

from __future__ import annotations

import csv
import functools
import os
import signal
import time
from pathlib import Path

import pytest

from sphpose_cli.errors import SphposeError
from sphpose_cli.experiments.ablation import launch as L
from sphpose_cli.experiments.ablation.ablate import AblateOptions, run_ablations
from sphpose_cli.experiments.ablation.jobs import job_alive, read_record
from sphpose_cli.experiments.ablation.plan import SphposeConfigBackend
from sphpose_cli.experiments.ablation.runner import EVAL_MARKER, TRAIN_MARKER
from tests.progress_log import ProgressLog

FIVE = 5.0555556  # fake errors: AUC = 100 (1 - FIVE · scale), see test_runner


def _sweep(kit, lines=None, launcher="local", **kw):
    opts = AblateOptions(suites=["matching"], profile="mini", launcher=launcher, jobs=2, poll_s=0.1, **kw)
    log = ProgressLog()
    rep = run_ablations(opts, sphpose=kit.script, backend=SphposeConfigBackend(), progress=log)
    if lines is not None:
        lines += [c[1] for c in log.of("message")]
    return rep


def _table(path: Path) -> dict[str, dict]:
    with open(path, newline="") as fh:
        return {r["variant"]: r for r in csv.DictReader(fh)}


def _wait(cond, what: str, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


@pytest.fixture
def reap(tmp_path):
    """On teardown, stop whatever this test's jobs left running (a failed assertion mid-sweep)."""
    yield
    for f in (tmp_path / "runs" / "ablations").glob("*/hanging"):
        try:
            os.kill(int(f.read_text()), signal.SIGINT)
        except (ProcessLookupError, ValueError):
            pass
    for f in (tmp_path / "runs" / "ablations").glob("*"):
        rec = read_record(f)
        if rec is not None and job_alive(rec):
            os.kill(int(rec.job_id), signal.SIGTERM)


def test_local_launcher_sweep_kill_and_resubmit(kit, fake_env, tmp_path, monkeypatch, reap):
    sweep_kill_and_resubmit(kit, fake_env, tmp_path, monkeypatch, "local",
                            lambda job_id: os.kill(int(job_id), signal.SIGTERM))


def sweep_kill_and_resubmit(kit, fake_env, tmp_path, monkeypatch, launcher, kill, timeout=20.0):
    """The scenario, for either launcher: ``kill(job_id)`` stops a running job."""
    sweep = functools.partial(_sweep, launcher=launcher)
    runs = tmp_path / "runs" / "ablations"
    out = tmp_path / "results" / "ablations"

    # 1. submit without waiting; `closest` hangs in its training (checkpoint written)
    monkeypatch.setenv("FAKE_HANG", "matching=closest")
    rep = sweep(kit, wait=False)
    keys = {v: rep.plan.refs[("matching", v)].run_key for v in ("closest", "bipartite")}
    assert len(set(keys.values())) == 2 and not out.exists()       # nothing collected yet
    for key in keys.values():
        rec = read_record(runs / key)
        assert rec.launcher == launcher and Path(rec.folder) == Path("runs/ablations") / key / "submitit"
    _wait(lambda: (runs / keys["bipartite"] / "eval" / "default" / EVAL_MARKER).is_file()
          and (runs / keys["closest"] / "hanging").is_file(), "jobs did not get going", timeout)

    # 2. --status: one row per variant, with its job and log; nothing submitted
    lines: list[str] = []
    status = sweep(kit, lines, status=True)
    _wait(lambda: sweep(kit, status=True).states[keys["bipartite"]].state == "cached", "bipartite unfinished", timeout)
    assert status.states[keys["closest"]].state == "running"
    row = next(x for x in lines if x.startswith("matching/closest"))
    rec = read_record(runs / keys["closest"])
    assert "running" in row and rec.job_id in row and str(rec.log) in row

    # 3. kill the sweep: the running job is terminated (its training saves and exits)
    kill(rec.job_id)
    _wait(lambda: sweep(kit, status=True).states[keys["closest"]].state == "failed", "job not dead", timeout)
    assert (runs / keys["closest"] / "checkpoints" / "latest.pt").read_text() == "partial"
    assert not (runs / keys["closest"] / TRAIN_MARKER).exists()

    # 4. --collect writes what the cache has, submits nothing; the killed row is FAILED
    fake_env.write_text("")
    with pytest.raises(SphposeError, match="matching/closest: failed"):
        sweep(kit, collect=True)
    assert kit.calls(fake_env, "train") == []
    assert _table(out / "matching.csv")["closest"]["auc_adds"] == ""
    assert "FAILED" in (out / "matching.md").read_text()

    # 5. --dry-run: the killed run would be submitted (with its commands), the finished skipped
    lines = []
    sweep(kit, lines, dry_run=True)
    text = "\n".join(lines)
    assert f"job {keys['closest']} [matching/closest]: submit" in text
    assert f"job {keys['bipartite']} [matching/bipartite]: skip (cached)" in text
    assert "sphpose train --data" in text and "graph.matching=closest" in text
    assert [c["cmd"] for c in kit.calls(fake_env)] == []

    # 6. resubmit and wait: only `closest` runs again, resuming its checkpoint
    monkeypatch.delenv("FAKE_HANG")
    lines = []
    rep = sweep(kit, lines)
    trains = kit.calls(fake_env, "train")
    assert len(trains) == 1 and "graph.matching=closest" in trains[0]["argv"] and "--resume" in trains[0]["argv"]
    assert len(kit.calls(fake_env, "infer")) == 1
    assert any("resubmitted" in x for x in lines)
    table = _table(out / "matching.csv")
    assert float(table["bipartite"]["auc_adds"]) == pytest.approx(100 * (1 - FIVE * 0.02), abs=0.01)
    assert float(table["closest"]["auc_adds"]) == pytest.approx(100 * (1 - FIVE * 0.01), abs=0.01)
    assert {s.state for s in rep.states.values()} == {"cached"}
    for key in keys.values():
        assert (runs / key / TRAIN_MARKER).is_file() and (runs / key / "eval" / "default" / EVAL_MARKER).is_file()
    # the jobs wrote only into their run folders; the tables are only the collector's
    assert sorted(p.name for p in runs.iterdir()) == sorted([*keys.values(), "logs"])
    assert sorted(p.name for p in out.iterdir()) == ["matching", "matching.csv", "matching.md", "summary.png"]

    # 7. once more: everything cached, nothing submitted
    fake_env.write_text("")
    sweep(kit)
    assert [c["cmd"] for c in kit.calls(fake_env)] == ["prepare"]   # resumable: a no-op when complete


def test_slurm_options_from_file_then_flags(tmp_path):
    cfg = tmp_path / "cluster.yaml"
    cfg.write_text("slurm:\n  partition: gpu\n  time: '1-02:30:00'\n  gpus_per_task: 1\n"
                   "  extra: ['--qos=high']\n")
    s = L.slurm_options(cfg, partition="debug", mem="32G", time=None, extra=None)
    assert (s.partition, s.time, s.gpus_per_task, s.mem, s.extra) == ("debug", 1590, 1, "32G", ("--qos=high",))
    assert L.slurm_options(None, extra="--qos=low --exclusive").extra == ("--qos=low", "--exclusive")
    assert L.extra_parameters(("--qos=low", "--exclusive")) == {"qos": "low", "exclusive": True}
    assert [L.parse_time_min(t) for t in ("90", "45:30", "2:00:00", "1-00:00:00")] == [90, 46, 120, 1440]
    cfg.write_text("slurm:\n  partitoin: gpu\n")
    with pytest.raises(SphposeError, match="cluster.yaml.*partitoin"):
        L.slurm_options(cfg)
    with pytest.raises(SphposeError, match="--time"):
        L.parse_time_min("soon")


def test_slurm_executor_writes_the_sbatch_options(tmp_path, monkeypatch):
    """The Slurm side of the same path: the sbatch file submitit would submit (no cluster needed)."""
    import submitit

    monkeypatch.setattr(submitit.SlurmExecutor, "affinity", classmethod(lambda cls: 1))  # "srun exists"
    s = L.SlurmOptions(partition="gpu", time=30, gpus_per_task=2, cpus_per_task=8, mem="64G",
                       account="lab", extra=("--qos=high",))
    ex = L.executor("slurm", tmp_path, s, "sphpose-abc")
    text = ex._make_submission_file_text("python -m x", "uid")
    for line in ("--partition=gpu", "--time=30", "--gpus-per-task=2", "--cpus-per-task=8", "--mem=64G",
                 "--account=lab", "--qos=high", "--job-name=sphpose-abc", "--signal=USR2@120"):
        assert f"#SBATCH {line}" in text, line
    assert L.torchrun_prefix(2)[1:6] == ["-m", "torch.distributed.run", "--standalone",
                                          "--nproc_per_node=2", "--module"]
