"""CPU-efficient adapters around the graph package (``sphpose_cli.model.graph``).

- :func:`stratified_mask_samples`: a vectorised stand-in for Poisson-disc sampling (one jittered
  point per occupied cell of a randomly offset square grid). scipy's ``qmc.PoissonDisk`` runs a
  Python loop per point (≈0.1 s per object on 2 cores), which alone would exceed the ``mini``
  training budget; ``model.sampler`` selects ``poisson`` (the paper's) or ``stratified``.
- :func:`graph_input`: :func:`~sphpose_cli.model.graph.build_graph_input` with that sampler
  choice (same steps: sample, place the static grid, lift, match).
- :func:`decode_batched`: :class:`~sphpose_cli.model.graph.GraphDecoder`'s forward for N
  objects at once. The topology is static, so N objects are one (V, N·C) sparse product per
  layer instead of N small ones; it uses the decoder's own parameters and is tested to equal
  the per-object forward.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from sphpose_cli.errors import SphposeError
from sphpose_cli.model.graph import GraphDecoder, GraphInput, build_graph_input, match, points_in_mask
from sphpose_cli.model.graph.grid_graph import build_topology, fit_grid_to_points, lift_vertices, vertex_depths
from sphpose_cli.model.graph.sampling import uv_to_grid
from sphpose_cli.model.instances import grid_sample_per_image

SAMPLERS = ("poisson", "stratified")


def stratified_mask_samples(mask: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Exactly ``n`` well-spread random points on a mask (stratified / jittered-grid sampling).

    Every mask pixel gets a uniform jitter inside itself; a square grid of side ``s`` (random
    offset) keeps one random point per occupied cell; ``s`` is chosen for ≈1.3·n cells and
    shrinks by 0.8 until ≥ n are occupied; n of them are kept at random. Masks with fewer than
    n pixels repeat pixels (with fresh jitter).

    Args:
        mask: (H, W) bool, at least one True pixel. n: points. rng: numpy Generator.
    Returns:
        (n, 2) float64 pixels (u, v), all on True pixels of ``mask``.
    """
    rows, cols = np.nonzero(np.asarray(mask, bool))
    A = len(rows)
    if A == 0:
        raise SphposeError("stratified_mask_samples: empty mask")
    base = np.stack([cols, rows], axis=1).astype(np.float64)
    s = np.sqrt(A / (1.3 * n))
    for _ in range(8):
        if A < n:
            break
        pts = base + rng.uniform(-0.5, 0.5, size=(A, 2)) * 0.999
        cell = np.floor((pts + rng.uniform(0, s, size=2)) / s).astype(np.int64)
        key = cell[:, 0] * 1_000_003 + cell[:, 1]
        perm = rng.permutation(A)
        _, first = np.unique(key[perm], return_index=True)
        if len(first) >= n:
            pick = perm[first[rng.choice(len(first), size=n, replace=False)]]
            return pts[np.sort(pick)]
        s *= 0.8
    pick = rng.integers(0, A, size=n)
    return base[pick] + rng.uniform(-0.5, 0.5, size=(n, 2)) * 0.999


def graph_input(mask: np.ndarray, K: np.ndarray, depth_m: np.ndarray | None, mean_depth_m: float,
                cfg, rng: np.random.Generator, sampler: str = "poisson") -> GraphInput:
    """One object's :class:`GraphInput` (see ``build_graph_input``), with a choice of sampler.

    Args:
        mask: (H, W) bool; K: (3, 3); depth_m: (H, W) metres or None; mean_depth_m: plane depth.
        cfg: GraphConfig; rng: numpy Generator; sampler: ``poisson`` | ``stratified``.
    """
    if sampler == "poisson":
        return build_graph_input(mask, K, depth_m, mean_depth_m, cfg, rng)
    if sampler != "stratified":
        raise SphposeError(f"model.sampler must be one of {SAMPLERS}, got {sampler!r}")
    mask = np.asarray(mask, bool)
    levels = build_topology(cfg.grid_size, cfg.num_unpool)
    samples = stratified_mask_samples(mask, cfg.num_samples, rng)
    vuv = fit_grid_to_points(levels[0].uv_unit, samples)
    xyz = lift_vertices(vuv, vertex_depths(vuv, depth_m, mask, mean_depth_m), K)
    assign = match(vuv, samples, cfg.top_n, cfg.matching)
    has_depth = depth_m is not None and bool(np.any(mask & (depth_m > 0)))
    return GraphInput(samples, vuv, xyz, assign, points_in_mask(vuv, mask), levels, has_depth)


def sample_maps_batched(maps: list[torch.Tensor], img_idx: torch.Tensor, uv: torch.Tensor,
                        image_hw: tuple[int, int]) -> torch.Tensor:
    """Bilinear look-up of whole-image maps at per-object pixel positions (one call per map).

    Args:
        maps: list of (B, C_i, H_i, W_i); img_idx: (N,) image of each object;
        uv: (N, P, 2) pixels; image_hw: (H, W).
    Returns:
        (N, P, ΣC_i), equal to ``sample_feature_maps`` per object.
    """
    N, P, _ = uv.shape
    grid = uv_to_grid(uv.reshape(-1, 2), image_hw).reshape(N, P, 1, 2)
    vals = [grid_sample_per_image(m, img_idx, grid, "border")[..., 0].transpose(1, 2) for m in maps]
    return torch.cat(vals, dim=2)


def _conv(layer, h: torch.Tensor, adj: torch.Tensor) -> torch.Tensor:
    """``GraphConv`` on (N, V, C): ``σ(H W0 + A H W1)`` with one sparse product for all N."""
    N, V, _ = h.shape

    def spmm(x):
        C = x.shape[-1]
        y = torch.sparse.mm(adj, x.transpose(0, 1).reshape(V, N * C))
        return y.reshape(V, N, C).transpose(0, 1)

    if layer.w1.out_features <= layer.w1.in_features:
        nb = spmm(layer.w1(h))
    else:
        nb = layer.w1(spmm(h))
    out = layer.w0(h) + nb
    return torch.relu(out) if layer.act else out


def _unpool(h: torch.Tensor, parents: torch.Tensor) -> torch.Tensor:
    return torch.cat([h, 0.5 * (h[:, parents[:, 0]] + h[:, parents[:, 1]])], dim=1)


def decode_batched(dec: GraphDecoder, maps: list[torch.Tensor], img_idx: torch.Tensor,
                   image_hw: tuple[int, int], graphs: list[GraphInput],
                   sph_feat: torch.Tensor | None = None, xyz_scale: torch.Tensor | None = None) -> dict:
    """``GraphDecoder.forward`` for N objects sharing the decoder's static topology.

    Args:
        dec: the decoder (its parameters and cached adjacencies are used).
        maps: list of (B, C_i, H_i, W_i) whole-image CNN maps; img_idx: (N,) long.
        image_hw: (H, W). graphs: N :class:`GraphInput`. sph_feat: (N, V0, sph_channels) or None.
        xyz_scale: (N,) metres or None: the vertex-coordinate input ``xyz − centre`` is divided by
            it (the network passes the object diameters, so the input is O(1) for any object
            size); None keeps the decoder's metres (then equal to ``GraphDecoder.forward``).
    Returns:
        the decoder's dict with a leading N: ``vertices``/``init``/``offsets`` (N, V_f, 3),
        ``kp_offsets`` (N, V_f, K+1, 3), ``uv`` (N, V_f, 2), ``centre`` (N, 3), [``params`` (N, 9)].
    """
    ref = maps[0]
    dev, dt = ref.device, ref.dtype
    adjs, parents = dec._topology(dev, dt)
    xyz = torch.as_tensor(np.stack([g.vertices_xyz for g in graphs]), device=dev, dtype=dt)
    uv = torch.as_tensor(np.stack([g.vertices_uv for g in graphs]), device=dev, dtype=dt)
    auv = torch.as_tensor(np.stack([g.assigned_uv for g in graphs]), device=dev, dtype=dt)
    centre = xyz.mean(dim=1)
    parts = [sample_maps_batched(maps, img_idx, auv, image_hw)]
    if dec.sph_channels:
        if sph_feat is None or sph_feat.shape != (len(graphs), xyz.shape[1], dec.sph_channels):
            raise ValueError(f"sph_feat must be ({len(graphs)}, {xyz.shape[1]}, {dec.sph_channels})")
        parts.append(sph_feat.to(dt))
    rel = xyz - centre[:, None]
    if xyz_scale is not None:
        rel = rel / xyz_scale.to(dev, dt)[:, None, None]
    h = torch.cat(parts + [rel], dim=2)
    pooled = None
    n_groups = len(dec.groups)
    for g, layers in enumerate(dec.groups):
        if g > 0:
            p = parents[g - 1]
            h, uv, xyz = _unpool(h, p), _unpool(uv, p), _unpool(xyz, p)
            h = torch.cat([h, sample_maps_batched(maps, img_idx, uv, image_hw)], dim=2)
        for i, layer in enumerate(layers):
            if g == n_groups - 1 and i == len(layers) - 1:
                pooled = h.mean(dim=1)
            h = _conv(layer, h, adjs[g])
    offsets = h[..., :3]
    out = {"vertices": xyz + offsets, "init": xyz, "offsets": offsets,
           "kp_offsets": h[..., 3:].reshape(h.shape[0], h.shape[1], dec.cfg.num_voted, 3), "uv": uv,
           "centre": centre}
    if dec.param_head is not None:
        out["params"] = dec.param_head(pooled)
    return out
