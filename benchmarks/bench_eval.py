"""Evaluator speed at YCB-Video keyframe scale, and identity with a brute-force ADD-S.

Fixture (synthetic, in a temporary folder): 21 objects with 2,550-2,650 surface points each
(boxes, cylinders, ellipsoids of YCB-like size), 12 scenes with the keyframe set's per-video image
counts (2,949 images), 3-7 objects per image (~15k GT instances). Predictions: 90 % near the GT
(rotation ~3°, translation ~1 cm), 5 % wrong (random rotation, 5 cm), 5 % missing; written as a
BOP CSV. Each configuration (nearest-neighbour backend × threads; default = every core) runs in
a fresh process: read the CSV + score every instance. In the same process, on the same found
instances, bop_toolkit's way (``pose_error.adi``: a ``cKDTree`` over the estimate-posed points
built for every pose, queried with the GT-posed points, one thread) is timed and its ADD-S is the
float64 reference that ours must equal to 1e-6 m.

Identity and speed ratio: on a random subset of found instances, ADD-S from the KD-tree path vs an
exact N×N search (``scipy.spatial.distance.cdist`` in the camera frame, PVN3D's ``cal_adds_cuda``
on CPU), same process, one thread.

Run: ``python benchmarks/bench_eval.py`` (or ``make bench``); writes results/bench/eval.{json,md}.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCENE_IMAGES = [394, 227, 190, 181, 167, 179, 318, 242, 189, 288, 214, 360]   # keyframe.txt, videos 48-59
N_OBJ = 21
SUBSET = 150


def _surface_points(rng, kind: int, n: int) -> np.ndarray:
    """n points (metres) on a box, cylinder or ellipsoid surface of YCB-like size."""
    ext = rng.uniform(0.04, 0.22, 3)
    if kind == 0:  # box: pick a face by area, uniform on it
        p = rng.uniform(-0.5, 0.5, (n, 3))
        areas = np.array([ext[1] * ext[2], ext[0] * ext[2], ext[0] * ext[1]])
        ax = rng.choice(3, n, p=areas / areas.sum())
        p[np.arange(n), ax] = rng.choice([-0.5, 0.5], n)
        return p * ext
    if kind == 1:  # cylinder about z (sides only + caps)
        a = rng.uniform(0, 2 * np.pi, n)
        z = rng.uniform(-0.5, 0.5, n) * ext[2]
        r = np.where(rng.random(n) < 0.8, 1.0, np.sqrt(rng.random(n)))
        z = np.where(r < 1.0, rng.choice([-0.5, 0.5], n) * ext[2], z)
        return np.stack([r * np.cos(a) * ext[0] / 2, r * np.sin(a) * ext[0] / 2, z], axis=1)
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True) * ext / 2


def build_fixture(root: Path, seed: int = 0) -> dict:
    """Write the BOP fixture and ``preds.csv`` under ``root``; return counts."""
    from scipy.spatial.transform import Rotation

    from sphpose_cli.data.bop import CameraInfo, GtInstance, object_info_from_points, write_models_info, write_scene
    from sphpose_cli.data.manifest import Manifest, ManifestObject
    from sphpose_cli.data.ply import PlyData, write_ply
    from sphpose_cli.eval.predictions import PosePrediction, write_bop_csv

    rng = np.random.default_rng(seed)
    infos = []
    for k in range(N_OBJ):
        pts = _surface_points(rng, k % 3, int(rng.integers(2550, 2651)))
        write_ply(root / "models" / f"obj_{k + 1:06d}.ply", PlyData(pts * 1000.0))
        infos.append(object_info_from_points(k + 1, f"obj{k + 1:02d}", pts))
    write_models_info(root, infos)
    Manifest([ManifestObject(i.obj_id, i.name, i.obj_id in (13, 16, 19, 20, 21)) for i in infos], name="bench").save(root)
    K = np.array([[1066.778, 0, 312.9869], [0, 1067.487, 241.3109], [0, 0, 1]])
    preds, n_inst = [], 0
    for s, n_im in enumerate(SCENE_IMAGES):
        scene = 48 + s
        gt, cams = {}, {}
        for im in range(1, n_im + 1):
            objs = rng.choice(N_OBJ, int(rng.integers(3, 8)), replace=False) + 1
            Rs = Rotation.random(len(objs), random_state=rng).as_matrix()
            ts = np.stack([rng.uniform(-0.2, 0.2, len(objs)), rng.uniform(-0.15, 0.15, len(objs)),
                           rng.uniform(0.6, 1.4, len(objs))], axis=1)
            gt[im] = [GtInstance(int(o), Rs[j], ts[j]) for j, o in enumerate(objs)]
            cams[im] = CameraInfo(K, 0.1)
            n_inst += len(objs)
            for j, o in enumerate(objs):
                u = rng.random()
                if u < 0.05:
                    continue
                if u < 0.10:
                    R, t = Rotation.random(random_state=rng).as_matrix(), ts[j] + rng.normal(size=3) * 0.05
                else:
                    dR = Rotation.from_rotvec(rng.normal(size=3) * np.radians(3.0)).as_matrix()
                    R, t = dR @ Rs[j], ts[j] + rng.normal(size=3) * 0.01
                preds.append(PosePrediction(scene, im, int(o), float(rng.random()), R, t))
        write_scene(root / "test" / f"{scene:06d}", gt, cams)
    write_bop_csv(root / "preds.csv", preds)
    return {"images": sum(SCENE_IMAGES), "instances": n_inst, "predictions": len(preds)}


def bop_toolkit_adds(ds, preds, split: str = "test") -> tuple[dict, float, float]:
    """bop_toolkit's ADD-S (``pose_error.adi``) of every found instance: {(s, i, o): m}, wall s, CPU s."""
    from scipy.spatial import cKDTree

    from sphpose_cli.eval.predictions import best_per_key
    from sphpose_cli.eval.scoring import gt_instances

    best = best_per_key(preds)
    inst = [g for g in gt_instances(ds, split) if (g[0], g[1], g[2]) in best]
    pts = {o: ds.model_points(o) for o in ds.obj_ids}
    out = {}
    t0, c0 = time.perf_counter(), time.process_time()
    for s, i, o, Rg, tg in inst:
        p = best[(s, i, o)]
        pe = pts[o] @ p.R_m2c.T + p.t_m2c.reshape(1, 3)
        pg = pts[o] @ Rg.T + tg.reshape(1, 3)
        out[(s, i, o)] = float(cKDTree(pe).query(pg, k=1)[0].mean())
    return out, time.perf_counter() - t0, time.process_time() - c0


def score_once(root: str, backend: str, threads: int | None, with_bop: bool) -> dict:
    """(In a worker process) read the CSV and score every instance; timings in seconds. With
    ``with_bop``, also bop_toolkit's way on the same found instances and the largest difference."""
    from sphpose_cli.data.bop import BopDataset
    from sphpose_cli.eval.metrics import default_threads
    from sphpose_cli.eval.predictions import read_bop_csv
    from sphpose_cli.eval.scoring import compute_errors

    t0, c0 = time.perf_counter(), time.process_time()
    ds = BopDataset(root)
    frames = ds.frames("test")
    preds = read_bop_csv(Path(root) / "preds.csv", ds.obj_ids, frames)
    for o in ds.obj_ids:
        ds.model_points(o)  # both ways read the models once, outside the timing
    t1, c1 = time.perf_counter(), time.process_time()
    rows = compute_errors(ds, preds, "test", backend=backend, threads=threads)
    t2, c2 = time.perf_counter(), time.process_time()
    res = {"read_s": t1 - t0, "score_s": t2 - t1, "total_s": t2 - t0, "read_cpu_s": c1 - c0,
           "score_cpu_s": c2 - c1, "load": os.getloadavg()[0], "instances": len(rows),
           "found": sum(r.found for r in rows), "threads": threads or default_threads(),
           "adds_sum": float(sum(r.adds_m for r in rows if r.found))}
    if with_bop:
        ref, wall, cpu = bop_toolkit_adds(ds, preds)
        ours = {(r.scene_id, r.im_id, r.obj_id): r.adds_m for r in rows if r.found}
        assert set(ours) == set(ref)
        res.update(bop_score_s=wall, bop_score_cpu_s=cpu, bop_instances=len(ref),
                   max_abs_diff_vs_bop_m=max(abs(ours[k] - ref[k]) for k in ref))
    return res


def subset_check(root: Path, seed: int = 1) -> dict:
    """KD-tree ADD-S vs exact N×N (cdist) on a random subset of found instances, one thread."""
    from sphpose_cli.data.bop import BopDataset
    from sphpose_cli.eval import metrics as M
    from sphpose_cli.eval.predictions import best_per_key, read_bop_csv
    from sphpose_cli.eval.scoring import gt_instances

    ds = BopDataset(root)
    best = best_per_key(read_bop_csv(root / "preds.csv"))
    inst = [g for g in gt_instances(ds, "test") if (g[0], g[1], g[2]) in best]
    rng = np.random.default_rng(seed)
    pick = [inst[k] for k in rng.choice(len(inst), SUBSET, replace=False)]
    out = {"subset": SUBSET}
    brute, t_brute, c_brute = [], 0.0, 0.0
    for s, i, o, Rg, tg in pick:
        p = best[(s, i, o)]
        t, c = time.perf_counter(), time.process_time()
        brute.append(M.adi_bruteforce(p.R_m2c, p.t_m2c, Rg, tg, ds.model_points(o)))
        t_brute += time.perf_counter() - t
        c_brute += time.process_time() - c
    out["bruteforce_ms_per_instance"] = 1e3 * t_brute / SUBSET
    out["bruteforce_cpu_ms_per_instance"] = 1e3 * c_brute / SUBSET
    backends = ["scipy"] + (["pykdtree"] if M._PyKDTree is not None else [])
    for backend in backends:
        kd, t_kd = [], 0.0
        for s, i, o, Rg, tg in pick:  # one instance at a time: the fair per-instance cost
            p = best[(s, i, o)]
            pts = ds.model_points(o)
            t = time.perf_counter()
            idx = M.PointIndex(pts, backend=backend, workers=1)
            kd.append(M.adi(p.R_m2c, p.t_m2c, Rg, tg, pts, idx))
            t_kd += time.perf_counter() - t
        out[f"{backend}_ms_per_instance_incl_tree_build"] = 1e3 * t_kd / SUBSET
        out[f"{backend}_max_abs_diff_m"] = float(np.max(np.abs(np.array(kd) - np.array(brute))))
    return out


def _worker(root: str, backend: str, threads: int | None, with_bop: bool) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("OMP_NUM_THREADS", None)  # the evaluator chooses its threads itself
    code = ("import json, sys; sys.path.insert(0, %r); from benchmarks.bench_eval import score_once; "
            "print(json.dumps(score_once(%r, %r, %r, %r)))" % (str(ROOT), root, backend, threads, with_bop))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    from benchmarks._common import write_result
    from sphpose_cli.eval import metrics as M

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench_eval_") as tmp:
        root = Path(tmp) / "ycb_like"
        t = time.perf_counter()
        info = build_fixture(root)
        print(f"fixture: {info} in {time.perf_counter() - t:.1f} s", flush=True)
        rows, sums = [], []
        backends = (["pykdtree"] if M._PyKDTree is not None else []) + ["scipy"]
        configs = [(backends[0], None, True), (backends[0], 1, False)] + [(b, None, False) for b in backends[1:]]
        for backend, threads, with_bop in configs:
            r = _worker(str(root), backend, threads, with_bop)
            sums.append(r["adds_sum"])
            row = {"config": f"{backend}, {r['threads']} thread(s)" + (" (default)" if threads is None else ""),
                   "instances": r["instances"], "found": r["found"], "read_csv_s": r["read_s"],
                   "score_s": r["score_s"], "score_cpu_s": r["score_cpu_s"], "load_avg": r["load"]}
            if with_bop:
                bop = {"bop_toolkit_way_s": r["bop_score_s"], "bop_toolkit_way_cpu_s": r["bop_score_cpu_s"],
                       "speedup_vs_bop_toolkit_way": r["bop_score_s"] / r["score_s"],
                       "max_abs_diff_vs_bop_toolkit_m": r["max_abs_diff_vs_bop_m"]}
                row.update(bop)
            rows.append(row)
            print(rows[-1], flush=True)
        check = subset_check(root)
        print(check, flush=True)
    bop_s = rows[0].get("bop_toolkit_way_s")
    for r in rows:
        backend = r["config"].split(",")[0]
        if bop_s is not None:
            r["speedup_vs_bop_toolkit_way"] = bop_s / r["score_s"]
        r["subset_max_abs_diff_vs_bruteforce_m"] = check[f"{backend}_max_abs_diff_m"]
    notes = (f"Fixture: {info}. bop_toolkit's way = pose_error.adi (a cKDTree over the estimate-posed points per pose, "
             f"1 thread) on the same {rows[0].get('found')} found instances in the first configuration's process; its "
             f"ADD-S is the float64 reference (max |ours - it| = {rows[0].get('max_abs_diff_vs_bop_toolkit_m', float('nan')):.2e} m). "
             f"Brute force (exact N×N cdist) on {check['subset']} random found instances: "
             f"{check['bruteforce_ms_per_instance']:.2f} ms each. ADD-S sums agree across configurations to "
             f"{max(sums) - min(sums):.2e} m. Load average (1, 5, 15 min) before: "
             f"{', '.join(f'{x:.1f}' for x in load_before)}; after: {', '.join(f'{x:.1f}' for x in os.getloadavg())} "
             f"on {os.cpu_count()} cores (shared machine: wall times include contention; *_cpu_s is process CPU time).")
    write_result("eval", "python benchmarks/bench_eval.py", rows, notes)


if __name__ == "__main__":
    main()
