"""Session 31's trial: session 30's RGB-only trainings (``runs/rgb-seg-s{0,1,2}``) inferred with the silhouette
drawn from the mesh (``arms.sh``: ``mesh_r1``, ``mesh_k10_r1``) against the points' arms of session 30 (``r1``,
``k10_r1``); one row per arm and training, then the mean (session 27's ``summary.py`` with these arms):

    PYTHONPATH=$PWD .venv/bin/python results/trials/sil-mesh-s31/summary.py runs/rgb-seg-s{0,1,2} > summary_rgb.csv
"""
import importlib.util
import sys
from pathlib import Path

_spec = importlib.util.spec_from_file_location("twin_summary", Path(__file__).resolve().parents[1] / "twin-s27" / "summary.py")
twin_summary = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(twin_summary)
twin_summary.ARMS = ("r1", "mesh_r1", "k10_r1", "mesh_k10_r1")

if __name__ == "__main__":
    twin_summary.main(sys.argv[1:])
