"""Session 30's trial: RGB-only mini trainings with the refiner fed the segmentation's own candidates half the
time (``chain.sh``), inferred with session 29's arms (``refine-s29/arms.sh``); one row per arm and training, then
the mean (session 27's ``summary.py`` with these arms). From the repo root:

    PYTHONPATH=$PWD .venv/bin/python results/trials/seg-inputs-s30/summary.py runs/rgb-seg-s{0,1,2} > summary_rgb.csv
    PYTHONPATH=$PWD .venv/bin/python results/trials/seg-inputs-s30/summary.py runs/rgb-ref-s{0,1,2} > summary_rgb_cut.csv
    PYTHONPATH=$PWD .venv/bin/python results/trials/seg-inputs-s30/summary.py runs/mini-seg-s0 > summary_rgbd.csv
"""
import importlib.util
import sys
from pathlib import Path

_spec = importlib.util.spec_from_file_location("twin_summary", Path(__file__).resolve().parents[1] / "twin-s27" / "summary.py")
twin_summary = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(twin_summary)
twin_summary.ARMS = ("r0", "r1", "r2", "r3", "k10_r1", "k10_r2", "icp_r1", "icp_r2", "verified_r1", "verified_r2")

if __name__ == "__main__":
    twin_summary.main(sys.argv[1:])
