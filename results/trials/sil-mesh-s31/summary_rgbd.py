"""Session 31's RGB-D arms: session 28's mask shift (``axis-s28/arms.sh``: ``icp_ms15``, ``verified_ms15``) against
the same with the mesh's silhouette (``arms.sh``: ``icp_ms15_mesh``, ``verified_ms15_mesh``) on session 27's
trainings ``runs/mini-s{0,1,2}`` (the verified arms on seeds 0 and 1); ``icp`` and ``verified`` without the shift:

    PYTHONPATH=$PWD .venv/bin/python results/trials/sil-mesh-s31/summary_rgbd.py runs/mini-s{0,1,2} > summary_rgbd.csv
"""
import importlib.util
import sys
from pathlib import Path

_spec = importlib.util.spec_from_file_location("twin_summary", Path(__file__).resolve().parents[1] / "twin-s27" / "summary.py")
twin_summary = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(twin_summary)
twin_summary.ARMS = ("icp", "icp_ms15", "icp_ms15_mesh", "verified", "verified_ms15", "verified_ms15_mesh")

if __name__ == "__main__":
    twin_summary.main(sys.argv[1:])
