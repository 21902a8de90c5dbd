"""One object's graph before the GCN: samples, placed grid, 3D vertices, assignment."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from sphpose_cli.errors import SphposeError
from sphpose_cli.config import GraphConfig
from sphpose_cli.model.graph.grid_graph import (GraphLevel, build_topology, fit_grid_to_points,
                                                lift_vertices, vertex_depths)
from sphpose_cli.model.graph.matching import match
from sphpose_cli.model.graph.sampling import mask_samples, points_in_mask


@dataclass
class GraphInput:
    """The graph of one object, ready for :class:`GraphDecoder`.

    samples_uv: (P, 2) float64 pixels (u, v), the Poisson-disc (or stratified) samples in the mask.
    vertices_uv: (V, 2) float64 pixels of the level-0 grid vertices.
    vertices_xyz: (V, 3) float64 metres, camera frame (depth back-projection or the plane).
    assignment: (V,) int64, sample index filling each vertex.
    in_mask: (V,) bool, vertex lies on the mask (PVN3D's foreground label for the kp loss).
    levels: the static topology (level 0 faces/edges, then each unpooling), shared.
    has_depth: whether ``vertices_xyz`` came from depth.
    """

    samples_uv: np.ndarray
    vertices_uv: np.ndarray
    vertices_xyz: np.ndarray
    assignment: np.ndarray
    in_mask: np.ndarray
    levels: tuple[GraphLevel, ...]
    has_depth: bool

    @property
    def faces(self) -> np.ndarray:
        """(F, 3) int64 faces of level 0."""
        return self.levels[0].faces

    @property
    def edges(self) -> np.ndarray:
        """(E, 2) int64 edges of level 0."""
        return self.levels[0].edges

    @property
    def assigned_uv(self) -> np.ndarray:
        """(V, 2) pixels of the sample assigned to each vertex (where features are read)."""
        return self.samples_uv[self.assignment]


def build_graph_input(mask: np.ndarray, K: np.ndarray, depth_m: np.ndarray | None,
                      mean_depth_m: float, cfg: GraphConfig, rng: np.random.Generator,
                      sampler: str = "poisson") -> GraphInput:
    """Sample an object's mask, place the static grid on it, lift it to 3D and match.

    Args:
        mask: (H, W) bool object mask (predicted at inference, ground truth at training).
        K: (3, 3) intrinsics of the image, pixels.
        depth_m: (H, W) float metres (0 invalid) or None for the RGB-only variant.
        mean_depth_m: plane depth without depth (the dataset's mean object depth), metres.
        cfg: graph config (grid size, sample count, top-N, matching).
        rng: numpy Generator: fresh at training, ``default_rng(seed)`` at evaluation.
        sampler: ``poisson`` (the paper's Poisson-disc) | ``stratified`` (the vectorised
            stand-in, ``model.sampler``); see ``sampling.mask_samples``.
    Returns:
        :class:`GraphInput`.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise SphposeError(f"build_graph_input: mask must be (H, W), got {mask.shape}")
    if depth_m is not None and depth_m.shape != mask.shape:
        raise SphposeError(f"depth {depth_m.shape} and mask {mask.shape} differ in size")
    levels = build_topology(cfg.grid_size, cfg.num_unpool)
    samples = mask_samples(mask, cfg.num_samples, rng, sampler, cfg.poisson_candidates)
    vuv = fit_grid_to_points(levels[0].uv_unit, samples)
    z = vertex_depths(vuv, depth_m, mask, mean_depth_m)
    xyz = lift_vertices(vuv, z, K)
    assign = match(vuv, samples, cfg.top_n, cfg.matching)
    has_depth = depth_m is not None and bool(np.any(mask & (depth_m > 0)))
    return GraphInput(samples, vuv, xyz, assign, points_in_mask(vuv, mask), levels, has_depth)


def stack_graph_field(graphs: list[GraphInput], name: str, device, dtype=None):
    """One field of N objects' graphs as a tensor with a leading N, e.g. ``vertices_xyz`` →
    (N, V, 3), ``assigned_uv`` → (N, V, 2), ``in_mask`` → (N, V) (``dtype`` None keeps numpy's)."""
    return torch.as_tensor(np.stack([getattr(g, name) for g in graphs]), device=device, dtype=dtype)
