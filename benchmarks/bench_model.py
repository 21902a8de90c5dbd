"""Network speed on CPU: training forward+backward per batch, inference ms per frame by stage.

Synthetic inputs at each profile's image size (mini 160×120, small 320×240), 4 objects per
image (elliptic masks, constant depth), 6 objects in the meta; inference uses the GT (oracle)
masks so that every frame has the same 4 objects whatever the untrained segmentation says.

    .venv/bin/python benchmarks/bench_model.py [--profiles mini,small] [--reps 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._common import write_result  # noqa: E402

SIZES = {"mini": (160, 120), "small": (320, 240), "paper": (640, 480)}


def fake_meta(n_obj: int, image_size, rng):
    from sphpose_cli.model.meta import DatasetMeta

    pts, nrm, kps = {}, {}, {}
    for i in range(1, n_obj + 1):
        p = rng.normal(size=(2000, 3))
        p /= np.linalg.norm(p, axis=1, keepdims=True)
        pts[i], nrm[i] = (p * 0.05).astype(np.float32), p.astype(np.float32)
        kps[i] = np.concatenate([p[:8] * 0.05, np.zeros((1, 3))]).astype(np.float32)
    return DatasetMeta(list(range(1, n_obj + 1)), [f"o{i}" for i in range(1, n_obj + 1)],
                       [i % 2 == 0 for i in range(1, n_obj + 1)], pts, kps,
                       {i: 0.1 for i in range(1, n_obj + 1)}, 0.8, tuple(image_size), nrm)


def fake_batch(B: int, image_size, n_per_img: int, rng):
    import torch

    from sphpose_cli.geometry.rotations import random_rotations

    W, H = image_size
    f = 1066.8 * W / 640
    K = torch.tensor([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1]], dtype=torch.float32)
    vv, uu = np.mgrid[0:H, 0:W]
    depth = torch.zeros(B, 1, H, W)
    label = torch.zeros(B, H, W, dtype=torch.int64)
    insts = []
    for b in range(B):
        lst = []
        for k in range(n_per_img):
            cu, cv = rng.uniform(0.2, 0.8) * W, rng.uniform(0.2, 0.8) * H
            m = ((uu - cu) / (0.08 * W)) ** 2 + ((vv - cv) / (0.1 * H)) ** 2 < 1
            z = rng.uniform(0.6, 1.0)
            depth[b, 0][torch.from_numpy(m)] = z
            label[b][torch.from_numpy(m)] = k + 1
            t = torch.tensor([(cu - W / 2) / f * z, (cv - H / 2) / f * z, z], dtype=torch.float32)
            lst.append({"obj_id": k + 1, "cls": k + 1, "mask": torch.from_numpy(m), "visib_fract": 1.0,
                        "R_m2c": torch.tensor(random_rotations(1, rng)[0], dtype=torch.float32), "t_m2c": t})
        insts.append(lst)
    for b, lst in enumerate(insts):      # later masks win, as in the loader
        for inst in lst:
            inst["mask"] = inst["mask"] & (label[b] == inst["cls"])
    return {"rgb": torch.rand(B, 3, H, W), "depth": depth, "K": K.expand(B, 3, 3).clone(), "label": label,
            "instances": insts, "frame": [("bench", 0, b) for b in range(B)]}


def bench_profile(profile: str, reps: int) -> dict:
    import torch

    from sphpose_cli.config import load_config
    from sphpose_cli.model.network import STAGES, build_model

    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    cfg = load_config(profile)
    size = SIZES[profile]
    net = build_model(cfg, fake_meta(6, size, rng))
    B = cfg.train.batch_size
    batch = fake_batch(B, size, 4, rng)
    opt = torch.optim.AdamW(net.parameters(), lr=1e-4)
    net.train()
    walls, cpus = [], []
    for r in range(reps + 1):                # first rep warms up (Wigner tables, caches)
        t0, c0 = time.perf_counter(), time.process_time()
        out = net(batch)
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        if r:
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
    inf = fake_batch(1, size, 4, rng)
    net.cfg.model.oracle_masks = True
    per_stage = {s: [] for s in STAGES}
    frame_ms = []
    for r in range(reps + 1):
        t0 = time.perf_counter()
        dets = net.predict(inf["rgb"], inf["depth"], inf["K"], inf["instances"])[0]
        if r:
            frame_ms.append(1000 * (time.perf_counter() - t0))
            for s in STAGES:
                per_stage[s].append(1000 * (dets[0].timings[s] * (1 if s == "segmentation" else len(dets))))
    row = {"profile": profile, "image": f"{size[0]}x{size[1]}", "batch": B,
           "objects_per_batch": sum(len(x) for x in batch["instances"]),
           "train_step_s": round(float(np.median(walls)), 3), "train_step_cpu_s": round(float(np.median(cpus)), 3),
           "train_images_per_s": round(B / float(np.median(walls)), 2),
           "infer_ms_per_frame": round(float(np.median(frame_ms)), 1)}
    row.update({f"{s}_ms": round(float(np.median(v)), 1) for s, v in per_stage.items()})
    row["params_M"] = round(sum(p.numel() for p in net.parameters()) / 1e6, 3)
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profiles", default="mini,small")
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args(argv)
    import torch

    rows = []
    for p in args.profiles.split(","):
        rows.append(bench_profile(p, args.reps))
        print(rows[-1], flush=True)
    write_result("model", "python benchmarks/bench_model.py " + " ".join(argv or sys.argv[1:]), rows,
                 notes=f"torch threads {torch.get_num_threads()}; 4 objects per image, oracle masks at "
                       "inference; stage times per frame (sum over its objects); train_step_cpu_s is "
                       "process CPU time (both threads), a guide when the machine is shared.")


if __name__ == "__main__":
    main()
