"""Time the RGB-only translation fit to a mask (``model/silhouette.py``) per built-in object, its
silhouette drawn from the surface points (``model.silhouette_raster=points``) or from the mesh
(``mesh``, session 31), at the mini profile's camera (160 × 120, fx 267) and 0.8 m.

Each object is posed at ``--poses`` random rotations; its mask is the mesh's own silhouette (what the
renderer draws) and the fit starts 25 % too far and ~5 px off, as a size prior's start is. Per object
and way: the median seconds of one ``silhouette_translation`` (33 silhouettes: 11 depths × 3 rounds)
and the median translation error it leaves, metres. One thread.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_silhouette.py [--poses 10]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

K = np.array([[266.7, 0.0, 77.9], [0.0, 266.9, 60.0], [0.0, 0.0, 1.0]])
SHAPE = (120, 160)
OBJECTS = ("bowl", "foam_brick", "clamp", "print_box", "drill", "mug")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=10)
    args = ap.parse_args()
    from benchmarks._common import write_result
    from sphpose_cli.data.synthetic.objects import build_objects
    from sphpose_cli.geometry.camera import project
    from sphpose_cli.geometry.rotations import random_rotations
    from sphpose_cli.model.meta import sample_model_surface
    from sphpose_cli.model.silhouette import rasterise_mesh, silhouette_translation

    load_before = os.getloadavg()
    rng = np.random.default_rng(0)
    rows = []
    for mesh in build_objects(list(OBJECTS)):
        pts, _ = sample_model_surface(mesh, 2000, 0)            # the meta's 2,000 surface points
        secs = {"points": [], "mesh": []}
        err = {"points": [], "mesh": []}
        for R in random_rotations(args.poses, rng):
            t = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.07, 0.07), 0.8])
            mask = rasterise_mesh(project(mesh.vertices @ R.T + t, K), mesh.faces, SHAPE, (0, 0))
            start = t * np.array([1.0, 1.0, 1.25]) + np.array([0.012, -0.01, 0.0])
            for way, (p, f) in (("points", (pts, None)), ("mesh", (mesh.vertices, mesh.faces))):
                c = time.perf_counter()
                fit, _ = silhouette_translation(mask, K, p, R, start, faces=f)
                secs[way].append(time.perf_counter() - c)
                err[way].append(float(np.linalg.norm(fit - t)))
        rows.append({"object": mesh.name, "faces": len(mesh.faces),
                     "points_s": statistics.median(secs["points"]), "mesh_s": statistics.median(secs["mesh"]),
                     "points_err_m": statistics.median(err["points"]), "mesh_err_m": statistics.median(err["mesh"])})
        print(rows[-1], flush=True)
    notes = (f"Median over {args.poses} poses per object; the mask is the mesh's own silhouette (the pixel-centre "
             f"rule), so the mesh's error is the search's resolution. Load average before: "
             f"{', '.join(f'{x:.2f}' for x in load_before)}; after: {', '.join(f'{x:.2f}' for x in os.getloadavg())}.")
    command = f"OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_silhouette.py --poses {args.poses}"
    write_result("silhouette", command, rows, notes)


if __name__ == "__main__":
    main()
