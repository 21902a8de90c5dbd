"""Session 28's axis-turn trial: mini trainings, each inferred with ``arms.sh``'s arms on the test split and the
held-out renders s7-s9; one row per arm and seed, then the mean over the seeds (session 27's ``summary.py``
with this trial's arms; the mug's held-out ADD(-S) among the columns). From the repo root:

    PYTHONPATH=$PWD .venv/bin/python results/trials/axis-s28/summary.py runs/mini-s{0,1} results/trials/axis-s28/*.log
"""
import importlib.util
import sys
from pathlib import Path

_spec = importlib.util.spec_from_file_location("twin_summary", Path(__file__).resolve().parents[1] / "twin-s27" / "summary.py")
twin_summary = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(twin_summary)
twin_summary.ARMS = ("base", "base_cc", "twin", "twin_ax8", "icp", "icp_ms15", "icp_twin", "icp_twin_ax8", "icp_twin_ax8_ms15",
                     "verified", "verified_ax8", "verified_ms15", "verified_all")

if __name__ == "__main__":
    twin_summary.main(sys.argv[1:])
