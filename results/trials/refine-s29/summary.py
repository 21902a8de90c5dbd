"""Session 29's mask-refiner trial: mini trainings with ``--set model.mask_refiner=true`` (``train.sh``), each
inferred with ``arms.sh``'s arms on the test split and the held-out renders s7-s9; one row per arm and training,
then the mean over the trainings that have it (session 27's ``summary.py`` with this trial's arms; the test pass's
seconds are not kept: a training ran beside every pass). From the repo root:

    PYTHONPATH=$PWD .venv/bin/python results/trials/refine-s29/summary.py runs/rgb-ref-s{0,1,2}
    PYTHONPATH=$PWD .venv/bin/python results/trials/refine-s29/summary.py runs/mini-ref-s0
"""
import importlib.util
import sys
from pathlib import Path

_spec = importlib.util.spec_from_file_location("twin_summary", Path(__file__).resolve().parents[1] / "twin-s27" / "summary.py")
twin_summary = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(twin_summary)
twin_summary.ARMS = ("oracle", "r0", "r1", "r2", "r3", "k10_r0", "k10_r2", "icp_r0", "icp_r2", "verified_r0",
                     "verified_r2")

if __name__ == "__main__":
    twin_summary.main(sys.argv[1:])
