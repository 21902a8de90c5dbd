"""Rendering speed of ``prepare synthetic`` per profile (frames/s), GL and embree.

Two numbers per profile: ``render_fps`` (renderer only: RGB + depth + ids + full masks of one
frame of 3-6 objects on the table) and ``frame_fps`` (a whole dataset frame: sampling, render,
noise, PNG/JPEG writing of rgb, depth and masks). Run: ``python benchmarks/bench_render.py``.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from benchmarks._common import write_result  # noqa: E402


def _render_fps(prof, backend: str, n: int) -> float:
    from sphpose_cli.data.synthetic.backgrounds import procedural_image
    from sphpose_cli.data.synthetic.objects import build_objects
    from sphpose_cli.data.synthetic.render import Instance, make_renderer
    from sphpose_cli.data.synthetic.scenes import plane_mesh, sample_arrangement, sample_camera, sample_light

    rng = np.random.default_rng(0)
    meshes = build_objects(list(prof.objects))
    r = make_renderer(prof.width, prof.height, backend)
    for i, m in enumerate(meshes):
        r.add_mesh(f"obj{i}", m)
    r.add_mesh("table", plane_mesh(procedural_image(rng, 256, 256)))
    scenes = []
    for _ in range(n):
        pl = sample_arrangement(rng, meshes, prof.objects_per_frame)
        R, t = sample_camera(rng, prof.cam_distance_m, prof.cam_elevation_deg)
        scenes.append(([Instance(f"obj{p.index}", R @ p.R_m2w, R @ p.t_m2w + t) for p in pl],
                       Instance("table", R, t), sample_light(rng)))
    r.render(prof.K, scenes[0][0], scenes[0][2], occluders=[scenes[0][1]])  # warm-up
    t0 = time.perf_counter()
    for insts, table, light in scenes:
        r.render(prof.K, insts, light, occluders=[table])
    dt = time.perf_counter() - t0
    r.close()
    return n / dt


def _frame_fps(profile: str, n: int) -> float:
    from sphpose_cli.data.synthetic.prepare import prepare_synthetic

    with tempfile.TemporaryDirectory() as d:
        prepare_synthetic(Path(d) / "warm", profile, limit_frames=1, limit_scenes=1)
        t0 = time.perf_counter()
        prepare_synthetic(Path(d) / "ds", profile, limit_frames=n, limit_scenes=1)
        return 2 * n / (time.perf_counter() - t0)  # train + test scene of n frames each


def main() -> None:
    from sphpose_cli.data.synthetic.profiles import PROFILES
    from sphpose_cli.data.synthetic.render import egl_available

    rows = []
    gl = egl_available()
    for name, prof in PROFILES.items():
        row = {"profile": name, "size": f"{prof.width}x{prof.height}", "objects": len(prof.objects)}
        row["gl_render_fps"] = _render_fps(prof, "gl", 60) if gl else float("nan")
        row["embree_render_fps"] = _render_fps(prof, "embree", 6 if name == "paper" else 12)
        row["frame_fps"] = _frame_fps(name, 20 if name != "paper" else 10)
        rows.append(row)
    write_result("render", "python benchmarks/bench_render.py", rows,
                 notes="render_fps: renderer only (RGB + depth + ids + full masks); frame_fps: whole dataset "
                       "frames incl. sampling, noise and PNG/JPEG writing, one process. Goal: mini >= 20, paper >= 2.")


if __name__ == "__main__":
    main()
