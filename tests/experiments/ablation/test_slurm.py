"""`--launcher slurm`: the same two-variant sweep through a real Slurm (slow; needs `sbatch`).

``scripts/slurm_single_node.sh`` brings up a single-node Slurm (Debian's slurm-wlm + munge) and
runs this test. Elsewhere it is skipped.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
from pathlib import Path

import pytest

from sphpose_cli.experiments.ablation.jobs import read_record

_spec = importlib.util.spec_from_file_location("test_launch_scenario", Path(__file__).with_name("test_launch.py"))
_launch = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_launch)

pytestmark = pytest.mark.slow


def _slurm_up() -> bool:
    if not shutil.which("sbatch") or not shutil.which("sinfo"):
        return False
    p = subprocess.run(["sinfo", "-h", "-o", "%t"], capture_output=True, text=True, timeout=30)
    return p.returncode == 0 and any(s.strip() in ("idle", "mix", "alloc") for s in p.stdout.split())


def test_slurm_launcher_sweep_kill_and_resubmit(kit, fake_env, tmp_path, monkeypatch):
    if not _slurm_up():
        pytest.skip("no Slurm here (scripts/slurm_single_node.sh starts one)")

    def kill(job_id: str) -> None:
        subprocess.run(["scancel", job_id], check=True, timeout=30)

    try:
        _launch.sweep_kill_and_resubmit(kit, fake_env, tmp_path, monkeypatch, "slurm", kill, timeout=120.0)
    finally:
        for run in (tmp_path / "runs" / "ablations").glob("*"):
            rec = read_record(run)
            if rec is not None:
                subprocess.run(["scancel", rec.job_id], capture_output=True, timeout=30)
