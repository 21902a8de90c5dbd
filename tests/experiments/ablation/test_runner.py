"""The runner with a fake ``sphpose``: cache by hash, --force, resume, failures, parallel jobs."""

from __future__ import annotations

import csv
import threading

import pytest

from sphpose_cli.experiments.ablation import suites as S
from sphpose_cli.experiments.ablation.ablate import AblateOptions, run_ablations
from sphpose_cli.experiments.ablation.runner import job_env, run_parallel
from sphpose_cli.errors import SphposeError


def _run(kit, suites=("all",), **kw):
    opts = AblateOptions(suites=list(suites), profile="mini", jobs=kw.pop("jobs", 2), **kw)
    return run_ablations(opts, sphpose=kit.prefix, runner=kit.runner, backend=kit.FakeBackend(),
                         probe=kit.probe)


def _table(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_full_suite_trains_each_distinct_config_once(kit, fake_env, tmp_path):
    rep = _run(kit)
    assert len(kit.calls(fake_env, "prepare")) == 1
    assert len(kit.calls(fake_env, "train")) == 12
    assert len(kit.calls(fake_env, "infer")) == 13          # base run: default + refine=false
    assert len(kit.calls(fake_env, "mnist")) == 1
    trains = [c["argv"] for c in kit.calls(fake_env, "train")]
    assert all(a[a.index("--epochs") + 1] == str(round(10 * S.EPOCH_SCALE["mini"])) for a in trains)
    assert all("--data" in a and a[a.index("--data") + 1] == "datasets/synthetic-mini" for a in trains)
    out = tmp_path / "results" / "ablations"
    for name, suite in S.SUITES.items():
        rows = _table(out / f"{name}.csv")
        assert [r["variant"] for r in rows] == list(suite.variants)
        assert (out / f"{name}.md").is_file()
        for v in suite.variants:
            assert (out / name / f"{v}.csv").is_file()
    assert (out / "depth" / "plane_linemod.csv").is_file()
    assert (out / "mnist.csv").read_text().startswith("model,nr_nr,r_r,nr_r")
    assert (out / "summary.png").read_bytes()[:4] == b"\x89PNG"
    # fake errors: 3 objects x ADD-S s (i+1)/30, i < 30, pooled (n = 90, m = 90):
    # AUC = 1 - (10/90) (3 s 15.5 - s) = 1 - 5.0556 s; base s = 0.02, closest 0.01, coarse 0.06
    matching = {r["variant"]: r for r in _table(out / "matching.csv")}
    assert float(matching["bipartite"]["auc_adds"]) == pytest.approx(100 * (1 - 5.0555556 * 0.02), abs=0.01)
    assert float(matching["closest"]["auc_adds"]) == pytest.approx(100 * (1 - 5.0555556 * 0.01), abs=0.01)
    assert matching["closest"]["paper_auc_adds"] == "93.00"
    coarse = {r["variant"]: r for r in _table(out / "coarse.csv")}
    assert float(coarse["coarse"]["auc_adds"]) == pytest.approx(100 * (1 - 5.0555556 * 0.06), abs=0.01)
    # depth: 0.1 d = 10.5 mm strict; obj 2 symmetric (ADD-S), others ADD = 1.5 ADD-S:
    # s = 0.02: ADD-S (i+1) < 15.75 -> 15, ADD (i+1) < 10.5 -> 10; s = 0.08: 3 and 2
    depth = {r["variant"]: r for r in _table(out / "depth.csv")}
    assert float(depth["depth"]["acc_add_or_s_01d"]) == pytest.approx(100 * 35 / 90, abs=0.01)
    assert float(depth["plane"]["acc_add_or_s_01d"]) == pytest.approx(100 * 7 / 90, abs=0.01)
    assert len(rep.plan.runs) == 12


def test_rerun_is_cached_and_one_change_retrains_only_it(kit, fake_env, monkeypatch):
    _run(kit)
    fake_env.write_text("")
    _run(kit)
    assert kit.calls(fake_env, "train") == [] and kit.calls(fake_env, "infer") == []
    assert kit.calls(fake_env, "mnist") == []
    monkeypatch.setitem(S.VARIANTS, "g60", {"grid": 40})
    _run(kit, suites=["grid"])
    trains = kit.calls(fake_env, "train")
    assert len(trains) == 1 and "sphere.grid=40" in trains[0]["argv"]
    fake_env.write_text("")
    _run(kit, suites=["grid"], force=True)
    assert len(kit.calls(fake_env, "train")) == 5
    assert len(kit.calls(fake_env, "infer")) == 5


def test_seed_change_retrains(kit, fake_env):
    _run(kit, suites=["matching"])
    fake_env.write_text("")
    _run(kit, suites=["matching"], seed=3)
    trains = kit.calls(fake_env, "train")
    assert len(trains) == 2 and all(t["argv"][t["argv"].index("--seed") + 1] == "3" for t in trains)


def test_killed_run_resumes(kit, fake_env, monkeypatch, tmp_path):
    monkeypatch.setenv("FAKE_KILL_ONCE", "1")
    with pytest.raises(SphposeError, match="train exited 130"):
        _run(kit, suites=["matching"])
    # every row failed: no table is written (an earlier good one would be kept)
    assert not (tmp_path / "results" / "ablations" / "matching.csv").exists()
    monkeypatch.delenv("FAKE_KILL_ONCE")
    fake_env.write_text("")
    _run(kit, suites=["matching"])
    trains = kit.calls(fake_env, "train")
    assert len(trains) == 2 and all("--resume" in t["argv"] for t in trains)
    assert all(r["auc_adds"] for r in _table(tmp_path / "results" / "ablations" / "matching.csv"))


def test_one_failed_variant_leaves_the_others(kit, fake_env, monkeypatch, tmp_path):
    monkeypatch.setenv("FAKE_FAIL", "sphere.head=mlp")
    with pytest.raises(SphposeError, match="grid/mlp"):
        _run(kit, suites=["grid", "matching"])
    grid = {r["variant"]: r for r in _table(tmp_path / "results" / "ablations" / "grid.csv")}
    assert grid["mlp"]["auc_adds_sym"] == "" and grid["g20"]["auc_adds_sym"] != ""  # not made up
    assert "FAILED" in (tmp_path / "results" / "ablations" / "grid.md").read_text()
    assert _table(tmp_path / "results" / "ablations" / "matching.csv")[0]["auc_adds"] != ""


def test_without_infer_set_coarse_is_trained(kit, fake_env, monkeypatch):
    monkeypatch.setenv("FAKE_INFER_SET", "0")
    _run(kit, suites=["coarse"])
    trains = kit.calls(fake_env, "train")
    assert len(trains) == 2
    assert sum("model.refine=false" in t["argv"] for t in trains) == 1
    assert all("--set" not in c["argv"] for c in kit.calls(fake_env, "infer"))


def test_given_data_is_not_prepared(kit, fake_env, tmp_path):
    kit.fake.main(["prepare", "synthetic", "--out", str(tmp_path / "mine")])
    fake_env.write_text("")
    _run(kit, suites=["matching"], data=tmp_path / "mine")
    assert kit.calls(fake_env, "prepare") == []
    assert all(str(tmp_path / "mine") in c["argv"] for c in kit.calls(fake_env, "train"))
    with pytest.raises(SphposeError, match="dataset folder not found"):
        _run(kit, suites=["matching"], data=tmp_path / "nope")


def test_parallel_runs_up_to_jobs():
    for jobs in (1, 2, 3):
        active, peak, lock = [0], [0], threading.Lock()
        gate = threading.Barrier(min(jobs, 2), timeout=5)

        def task():
            with lock:
                active[0] += 1
                peak[0] = max(peak[0], active[0])
            if jobs >= 2:
                gate.wait()      # two tasks must be in flight together, or this times out
            with lock:
                active[0] -= 1
            return 1

        res = run_parallel({f"t{i}": task for i in range(4)}, jobs)
        assert res == {f"t{i}": 1 for i in range(4)}
        assert peak[0] <= jobs and (jobs == 1 or peak[0] >= 2)


def test_parallel_reports_exceptions_per_task():
    def bad():
        raise RuntimeError("boom")

    res = run_parallel({"a": bad, "b": lambda: 2}, 2)
    assert isinstance(res["a"], RuntimeError) and res["b"] == 2


def test_job_env_splits_threads():
    assert job_env(2, {"OMP_NUM_THREADS": "4"})["OMP_NUM_THREADS"] == "2"
    assert job_env(8, {"OMP_NUM_THREADS": "2"})["OMP_NUM_THREADS"] == "1"


def test_real_subprocess_with_the_stub_script(kit, fake_env, tmp_path):
    """The default subprocess runner and --help probe, with the fake as a real script."""
    from sphpose_cli.experiments.ablation.ablate import subprocess_help

    opts = AblateOptions(suites=["matching", "mnist"], profile="mini", jobs=2)
    rep = run_ablations(opts, sphpose=kit.script, backend=kit.FakeBackend())
    assert "--set" in subprocess_help(kit.script, ["infer"])
    assert len(kit.calls(fake_env, "train")) == 2
    assert (tmp_path / "runs" / "ablations" / rep.plan.refs[("matching", "closest")].run_key
            / "logs" / "train.log").read_text().startswith("$ ")
    assert (tmp_path / "results" / "ablations" / "mnist.md").is_file()


def test_interrupt_starts_nothing_new():
    ran = []

    def stop():
        raise KeyboardInterrupt

    tasks = {"a": stop, **{f"t{i}": (lambda i=i: ran.append(i)) for i in range(3)}}
    with pytest.raises(KeyboardInterrupt):
        run_parallel(tasks, 1)
    assert ran == []


def test_subprocess_runner_logs_exit_wall_and_cpu(tmp_path):
    import sys

    from sphpose_cli.experiments.ablation.runner import subprocess_runner

    log = tmp_path / "logs" / "x.log"
    rc = subprocess_runner([sys.executable, "-c", "import sys; print('hi'); sys.exit(3)"], log, {})
    lines = log.read_text().splitlines()
    assert rc == 3 and lines[0].startswith("$ ") and lines[1] == "hi"
    assert lines[2].startswith("# exit 3, wall ") and lines[2].endswith(" s") and "cpu" in lines[2]


def test_interrupt_running_forwards_sigint(tmp_path):
    import sys
    import time

    from sphpose_cli.experiments.ablation import runner as R

    script = ("import signal, sys, time\n"
              "def h(*a):\n    print('saved', flush=True); sys.exit(130)\n"
              "signal.signal(signal.SIGINT, h)\nprint('ready', flush=True)\n"
              "time.sleep(30)\nsys.exit(0)\n")
    log = tmp_path / "t.log"
    out = {}
    th = threading.Thread(target=lambda: out.setdefault("rc", R.subprocess_runner(
        [sys.executable, "-c", script], log, {})))
    th.start()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and "ready" not in (log.read_text().splitlines()
                                                          if log.exists() else []):
        time.sleep(0.05)
    assert R.interrupt_running() == 1
    th.join(20)
    assert out["rc"] == 130 and "saved" in log.read_text(), log.read_text()
    assert R.interrupt_running() == 0
