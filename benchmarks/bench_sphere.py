"""Spherical head: forward+backward time at mini/small for G = 10, 20, 60, 120, table build
time (cold cache) and peak memory. Each setting runs in a fresh process (clean peak RSS).

    .venv/bin/python benchmarks/bench_sphere.py [--threads 2] [--repeat 3] [--batch 8]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one(profile: str, G: int, batch: int, repeat: int, threads: int, cache: str) -> dict:
    """Run in a child process: build (cold cache), then time forward + loss + backward."""
    import os
    import resource
    import time

    os.environ["SPHPOSE_CACHE"] = cache
    import torch
    from e3nn import o3

    from sphpose_cli.model.sphere import SphereConfig, build_rotation_head

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg = SphereConfig.for_profile(profile, grid=G)
    c_in = 128  # crop feature channels (the paper's seg.feat_channels)
    t0 = time.perf_counter()
    head = build_rotation_head(cfg, c_in)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    build_rotation_head(cfg, c_in)
    warm_s = time.perf_counter() - t0
    feat, R = torch.randn(batch, c_in, 32, 32), o3.rand_matrix(batch)
    times, cpu = [], []
    for _ in range(repeat + 1):  # first is warm-up
        t0, c0 = time.perf_counter(), time.process_time()
        out = head(feat)
        head.loss(out, R).backward()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    times, cpu = sorted(times[1:]), sorted(cpu[1:])
    return {"profile": profile, "lmax": cfg.lmax, "G": G, "cells": G ** 3, "batch": batch,
            "dense_logits": "logits" in out, "fwd_bwd_s": times[len(times) // 2],
            "fwd_bwd_cpu_s": cpu[len(cpu) // 2],
            "build_cold_s": build_s, "build_warm_s": warm_s,
            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--profiles", default="mini,small")
    ap.add_argument("--grids", default="10,20,60,120")
    args = ap.parse_args()
    rows = []
    for profile in args.profiles.split(","):
        for G in (int(g) for g in args.grids.split(",")):
            with tempfile.TemporaryDirectory() as cache:
                code = (f"import json,sys; sys.path.insert(0,{str(ROOT)!r}); "
                        f"from benchmarks.bench_sphere import one; "
                        f"print(json.dumps(one({profile!r},{G},{args.batch},{args.repeat},{args.threads},{cache!r})))")
                res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
                rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
                print(rows[-1], flush=True)
    sys.path.insert(0, str(ROOT))
    from benchmarks._common import write_result

    cmd = "python benchmarks/bench_sphere.py " + " ".join(sys.argv[1:])
    write_result("bench_sphere", cmd.strip(), rows,
                 notes="fwd_bwd_s: head forward + L_s loss + backward, median wall time; fwd_bwd_cpu_s: "
                       "the same in process CPU time (sum over threads; robust to other users of "
                       "the machine); build_cold_s: "
                       "module construction with an empty Wigner cache (tables built in float64 "
                       "and saved); build_warm_s: the same from the cache. G=60/120 logits are "
                       "evaluated separably (FFT-style over alpha/gamma with per-beta Wigner-d "
                       "tables), streamed in beta chunks above max_dense_logits. The machine is "
                       "shared (2 cores, several users): timings are noisy.")


if __name__ == "__main__":
    main()
