"""Time each graph-branch stage for one object at each profile (issue #6), through the functions
PoseNet calls (the decoder with N = 1 and the diameters as ``xyz_scale``).

Scene: a 480×640 image, an elliptical object mask of 160×110 px semi-axes, depth on the mask,
CNN maps at strides 8/4/2 (widths per profile, spherical features added so the level-0 input is
512 + 3 at ``paper``). Each row has the median and the min of ``--repeat`` runs, seconds.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/bench_graph.py [--threads 2] [--repeat 5]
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

# (CNN widths at strides 8, 4, 2; spherical width) per profile: paper sums to 512.
WIDTHS = {"mini": ([32, 16, 16], 16), "small": ([96, 48, 32], 48), "paper": ([256, 128, 64], 64)}
H, W = 480, 640


def _median_time(fn, repeat: int) -> tuple[float, float]:
    """(median, min) wall seconds of ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times)


def bench_profile(profile: str, repeat: int) -> list[dict]:
    import torch

    from sphpose_cli.model.graph import (GraphConfig, GraphDecoder, build_graph_input,
                                         chamfer_distance, fit_pose, fit_pose_pnp, icp,
                                         keypoint_offset_targets, kp_offset_l1_loss, match,
                                         params_to_pose, poisson_disc_in_mask, pose_point_loss,
                                         project_keypoints, stratified_mask_samples, vote_keypoints)
    from sphpose_cli.geometry.camera import transform_points
    from sphpose_cli.geometry.rotations import random_rotations
    from sphpose_cli.model.graph.grid_graph import build_topology, fit_grid_to_points

    cfg = GraphConfig.for_profile(profile)
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[:H, :W]
    mask = ((xx - 320) / 160) ** 2 + ((yy - 240) / 110) ** 2 < 1
    depth = np.where(mask, 0.75 + 0.0002 * xx, 0.0)
    K = np.array([[572.4, 0, 325.3], [0, 573.6, 242.0], [0, 0, 1]])
    rows = []

    def row(stage, seconds, **extra):
        med, best = seconds
        rows.append({"profile": profile, "stage": stage, "median_s": med, "min_s": best, **extra})

    samples = poisson_disc_in_mask(mask, cfg.num_samples, rng, cfg.poisson_candidates)
    row("poisson_disc", _median_time(
        lambda: poisson_disc_in_mask(mask, cfg.num_samples, rng, cfg.poisson_candidates), repeat),
        n=cfg.num_samples)
    row("stratified (model.sampler)", _median_time(
        lambda: stratified_mask_samples(mask, cfg.num_samples, rng), repeat), n=cfg.num_samples)
    levels = build_topology(cfg.grid_size, cfg.num_unpool)
    vuv = fit_grid_to_points(levels[0].uv_unit, samples)
    for m in ("bipartite", "closest"):
        row(f"matching_{m}", _median_time(lambda: match(vuv, samples, cfg.top_n, m), repeat),
            n=len(vuv))
    row("build_graph_input", _median_time(
        lambda: build_graph_input(mask, K, depth, cfg.mean_depth_m, cfg, rng), repeat),
        n=f"{cfg.num_samples} samples, {cfg.num_vertices} vertices")
    build_topology.cache_clear()
    row("build_topology (once)", _median_time(
        lambda: build_topology(cfg.grid_size, cfg.num_unpool), 1),
        n="→".join(str(lv.num_vertices) for lv in build_topology(cfg.grid_size, cfg.num_unpool)))

    g = build_graph_input(mask, K, depth, cfg.mean_depth_m, cfg, np.random.default_rng(1))
    widths, c_sph = WIDTHS[profile]
    torch.manual_seed(0)
    maps = [torch.randn(1, c, H // s, W // s, requires_grad=True) for c, s in zip(widths, (8, 4, 2))]
    sph = torch.randn(1, cfg.num_vertices, c_sph, requires_grad=True)
    dec = GraphDecoder(cfg, widths, c_sph)
    opt = torch.optim.Adam(dec.parameters(), 1e-4)
    gt = torch.randn(1, 2000, 3) * 0.04 + torch.tensor([0.0, 0.0, 0.78])
    kp_cam = torch.randn(1, cfg.num_voted, 3) * 0.04 + torch.tensor([0.0, 0.0, 0.78])
    model_pts = torch.randn(1, 500, 3) * 0.04
    labels = torch.ones(1, levels[-1].num_vertices, dtype=torch.bool)
    img, diam = torch.tensor([0]), torch.tensor([0.2])

    def forward():       # what PoseNet calls, for one object (N = 1)
        with torch.no_grad():
            return dec(maps, img, (H, W), [g], sph, xyz_scale=diam)

    def step():
        opt.zero_grad()
        out = dec(maps, img, (H, W), [g], sph, xyz_scale=diam)
        loss = (chamfer_distance(out["vertices"], gt).mean()
                + kp_offset_l1_loss(out["kp_offsets"],
                                    keypoint_offset_targets(out["vertices"], kp_cam) / diam, labels)
                + pose_point_loss(*params_to_pose(out["params"], out["centre"]), torch.eye(3)[None],
                                  kp_cam[:, -1], model_pts, torch.tensor([False]), diam))
        loss.backward()
        opt.step()

    step()                                      # warm-up: caches the sparse adjacencies
    n_par = sum(p.numel() for p in dec.parameters())
    row("decoder_forward", _median_time(forward, repeat), n=levels[-1].num_vertices)
    row("decoder_fwd+bwd+step (3 losses)", _median_time(step, repeat), n=f"{n_par} params")
    out = forward()
    v = out["vertices"][0].detach().requires_grad_()
    row("chamfer fwd+bwd", _median_time(
        lambda: chamfer_distance(v, gt[0]).backward(), repeat), n=f"{len(v)} vs {gt.shape[1]}")

    # voting on realistic votes: truth + 5 mm noise, 20 % garbage vertices
    pts = out["vertices"][0].detach().numpy().astype(np.float64)
    kp = kp_cam[0].numpy().astype(np.float64)
    off = kp[None] - pts[:, None] + rng.normal(0, 0.005, (len(pts), cfg.num_voted, 3))
    bad = rng.random(len(pts)) < 0.2
    off[bad] = rng.uniform(-0.2, 0.2, (bad.sum(), cfg.num_voted, 3))
    row("vote_keypoints", _median_time(lambda: vote_keypoints(pts, off, cfg), repeat),
        n=f"{len(pts)} votes, cap {cfg.vote_cap}")
    kp_m = rng.uniform(-0.08, 0.08, (cfg.num_voted, 3))
    R = random_rotations(1, rng)[0]
    t = np.array([0.02, -0.01, 0.78])
    kp_c = transform_points(kp_m, R, t)
    row("fit_pose (robust)", _median_time(lambda: fit_pose(kp_m, kp_c, cfg.fit_inlier_m), repeat),
        n=f"{cfg.num_voted} keypoints")
    uv = project_keypoints(kp_c, K)
    row("fit_pose_pnp", _median_time(lambda: fit_pose_pnp(kp_m, uv, K), repeat),
        n=f"{cfg.num_voted} keypoints")
    model = rng.uniform(-0.05, 0.05, (2000, 3))
    dst = transform_points(model, R, t)
    row("icp numpy (≤50 it)", _median_time(
        lambda: icp(model, dst, R, t + 0.003, cfg.icp_max_corr_m, cfg.icp_max_iter,
                    backend="numpy"), repeat), n="2000 pts")
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--profiles", default="mini,small,paper")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    rows = []
    for p in args.profiles.split(","):
        rows += bench_profile(p, args.repeat)
    from benchmarks._common import write_result

    cmd = "OMP_NUM_THREADS=%d .venv/bin/python benchmarks/bench_graph.py --threads %d --repeat %d" % (
        args.threads, args.threads, args.repeat)
    write_result("graph", cmd, rows,
                 notes="One object per call; median and min of --repeat runs, seconds. "
                       f"Load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} "
                       "cores (a shared machine: the min is the less disturbed number).")


if __name__ == "__main__":
    main()
