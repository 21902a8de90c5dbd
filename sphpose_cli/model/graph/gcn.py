"""Graph convolution, unpooling and the graph decoder (paper eq. "GCN layer", §3.5, Table
"GCN structure").

Layer: ``H'_u = σ(W0 H_u + W1 · agg_{v ∈ A(u)} H_v)``, ``agg`` = mean (row-normalised adjacency,
default) or sum (the paper's Σ), on a ``torch.sparse`` CSR adjacency. W1 is shared over edges.
"""

from __future__ import annotations

import warnings

import numpy as np
import torch
import torch.nn as nn

from sphpose_cli.config import GraphConfig
from sphpose_cli.model.graph.graph_input import GraphInput
from sphpose_cli.model.graph.grid_graph import GraphLevel, build_topology
from sphpose_cli.model.graph.sampling import sample_feature_maps

# The output layer starts small so that initial offsets are centimetres, not metres.
_OUT_INIT_SCALE = 0.01


def adjacency(edges: np.ndarray, num_vertices: int, aggregation: str = "mean",
              device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Sparse CSR adjacency of an undirected graph (no self loops).

    Args:
        edges: (E, 2) int vertex pairs, each undirected edge once.
        num_vertices: V.
        aggregation: ``"mean"``: row u holds 1/deg(u) per neighbour; ``"sum"``: ones.
    Returns:
        (V, V) sparse CSR tensor; ``A @ H`` is the neighbour mean (or sum) of H (V, C).
    """
    e = torch.tensor(np.asarray(edges), dtype=torch.int64)
    idx = torch.cat([e, e.flip(1)], dim=0).T
    deg = torch.bincount(idx[0], minlength=num_vertices).to(dtype)
    vals = torch.ones(idx.shape[1], dtype=dtype)
    if aggregation == "mean":
        vals = vals / deg.clamp_min(1)[idx[0]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta"
        A = torch.sparse_coo_tensor(idx, vals, (num_vertices, num_vertices)).coalesce()
        return A.to_sparse_csr().to(device)


def unpool_features(h: torch.Tensor, parents: torch.Tensor) -> torch.Tensor:
    """Unpooling: append one row per split edge, the mean of the edge's two ends.

    Args:
        h: (V, C) per-vertex values (features, pixels or metres).
        parents: (E, 2) int64 edge ends in [0, V).
    Returns:
        (V + E, C): rows [0, V) are ``h``; row V + k is ``(h[p_k0] + h[p_k1]) / 2``.
    """
    return torch.cat([h, 0.5 * (h[parents[:, 0]] + h[parents[:, 1]])], dim=0)


class GraphConv(nn.Module):
    """``H' = σ(H W0 + A H W1)`` (paper eq. "GCN layer"); σ = ReLU, or identity if ``act=False``.

    Args:
        c_in, c_out: feature widths. W0 carries the bias.
    """

    def __init__(self, c_in: int, c_out: int, act: bool = True):
        super().__init__()
        self.w0 = nn.Linear(c_in, c_out)
        self.w1 = nn.Linear(c_in, c_out, bias=False)
        self.act = act

    def forward(self, h: torch.Tensor, adj: torch.Tensor) -> torch.Tensor:
        """h: (V, c_in); adj: (V, V) sparse. Returns (V, c_out)."""
        if self.w1.out_features <= self.w1.in_features:   # aggregate the narrower side
            nb = torch.sparse.mm(adj, self.w1(h))
        else:
            nb = self.w1(torch.sparse.mm(adj, h))
        out = self.w0(h) + nb
        return torch.relu(out) if self.act else out


def rot6d_to_R(x: torch.Tensor) -> torch.Tensor:
    """6D rotation representation (Zhou et al. 2019) to a matrix by Gram–Schmidt.

    Args:
        x: (..., 6) the first two columns (a1, a2) of the matrix, concatenated.
    Returns:
        (..., 3, 3) rotation with columns b1 = a1/|a1|, b2 ⟂ b1 in span(a1, a2), b3 = b1 × b2.
    """
    a1, a2 = x[..., :3], x[..., 3:6]
    b1 = nn.functional.normalize(a1, dim=-1)
    b2 = nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def params_to_pose(params: torch.Tensor, centre_m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Direct-parameter head output to a pose.

    Args:
        params: (9,) = 6D rotation (model → camera) ⊕ translation residual, metres.
        centre_m: (3,) centroid of the level-0 vertices, camera frame, metres.
    Returns:
        R_m2c (3, 3), t_m2c (3,) = centre_m + residual, metres.
    """
    return rot6d_to_R(params[:6]), centre_m + params[6:9]


class GraphDecoder(nn.Module):
    """The GCN branch: 3 groups of GCN layers joined by 2 unpoolings, then the heads.

    Level-0 input per vertex: CNN features at its assigned sample ⊕ spherical features ⊕ vertex
    coordinates (camera frame, centred on the vertices' centroid), i.e. 512 + 3 at the paper's
    widths. After each unpooling the CNN maps are sampled again at the new vertices' image
    positions (midpoints of the edges' 2D ends) and concatenated. Heads: the output GCN layer
    gives a deformation offset (3) and offsets to the K + 1 keypoints (3 each) per vertex; the
    pooled "parameter" head gives 6D rotation + translation residual (9).

    One object per call (a loop over objects is the batching rule): the topology and its sparse
    adjacencies are static and cached per device, so a call costs the GCN matmuls plus three
    ``grid_sample`` look-ups.

    Args:
        cfg: graph config.
        feat_channels: channels of each CNN feature map passed to ``forward``.
        sph_channels: width of the spherical features given per vertex (0 for none).
        param_head: build the pooled parameter head (the network: ``model.target=parameter``).
    """

    def __init__(self, cfg: GraphConfig, feat_channels: list[int], sph_channels: int = 0, param_head: bool = True):
        super().__init__()
        self.cfg = cfg
        self.levels: tuple[GraphLevel, ...] = build_topology(cfg.grid_size, cfg.num_unpool)
        self.sph_channels = int(sph_channels)
        c_feat = int(sum(feat_channels))
        hid = cfg.hidden_dim
        n_out = 3 + 3 * cfg.num_voted
        self.groups = nn.ModuleList()
        c_in = c_feat + self.sph_channels + 3
        for g, n_layers in enumerate(cfg.layers_per_group):
            if g > 0:
                c_in = hid + c_feat
            last = g == len(cfg.layers_per_group) - 1
            layers = []
            for i in range(n_layers):
                is_out = last and i == n_layers - 1
                layers.append(GraphConv(c_in, n_out if is_out else hid, act=not is_out))
                c_in = hid
            self.groups.append(nn.ModuleList(layers))
        out_layer = self.groups[-1][-1]
        with torch.no_grad():
            out_layer.w0.weight.mul_(_OUT_INIT_SCALE)
            out_layer.w1.weight.mul_(_OUT_INIT_SCALE)
            out_layer.w0.bias.zero_()
        c_pool = out_layer.w0.in_features
        self.param_head = (nn.Sequential(nn.Linear(c_pool, hid), nn.ReLU(), nn.Linear(hid, 9))
                           if param_head else None)
        self._cache: dict = {}

    def _topology(self, device: torch.device, dtype: torch.dtype):
        key = (str(device), dtype)
        if key not in self._cache:
            adjs = [adjacency(lv.edges, lv.num_vertices, self.cfg.aggregation, device, dtype)
                    for lv in self.levels]
            parents = [torch.tensor(np.asarray(lv.parents), device=device)
                       for lv in self.levels[1:]]
            self._cache[key] = (adjs, parents)
        return self._cache[key]

    def forward(self, feature_maps: list[torch.Tensor], image_hw: tuple[int, int],
                graph: GraphInput, sph_feat: torch.Tensor | None = None) -> dict:
        """Run the graph branch for one object.

        Args:
            feature_maps: list of (1, C_i, H_i, W_i) CNN maps, each covering the whole image.
            image_hw: (H, W) image size, pixels (the frame of ``graph``'s uv).
            graph: the object's :class:`GraphInput`.
            sph_feat: (V0, sph_channels) spherical features at the vertices' 2D
                correspondences, or None when ``sph_channels == 0``.
        Returns:
            dict with
              ``vertices`` (V_f, 3) metres camera frame = ``init`` + ``offsets``;
              ``init`` (V_f, 3) interpolated level-0 positions, metres;
              ``offsets`` (V_f, 3) metres; ``kp_offsets`` (V_f, K+1, 3) metres, keypoint minus
              vertex (a vertex votes ``vertices + kp_offsets``); ``uv`` (V_f, 2) pixels;
              ``centre`` (3,) centroid of level-0 vertices; ``params`` (9,) when the
              parameter head exists (see :func:`params_to_pose`).
        """
        ref = feature_maps[0]
        dev, dt = ref.device, ref.dtype
        adjs, parents = self._topology(dev, dt)
        xyz = torch.as_tensor(graph.vertices_xyz, device=dev, dtype=dt)
        uv = torch.as_tensor(graph.vertices_uv, device=dev, dtype=dt)
        centre = xyz.mean(dim=0)
        feat = sample_feature_maps(feature_maps,
                                   torch.as_tensor(graph.assigned_uv, device=dev, dtype=dt),
                                   image_hw)
        parts = [feat]
        if self.sph_channels:
            if sph_feat is None or sph_feat.shape != (len(xyz), self.sph_channels):
                raise ValueError(f"sph_feat must be ({len(xyz)}, {self.sph_channels})")
            parts.append(sph_feat.to(dt))
        h = torch.cat(parts + [xyz - centre], dim=1)
        pooled = None
        for g, layers in enumerate(self.groups):
            if g > 0:
                p = parents[g - 1]
                h, uv, xyz = unpool_features(h, p), unpool_features(uv, p), unpool_features(xyz, p)
                h = torch.cat([h, sample_feature_maps(feature_maps, uv, image_hw)], dim=1)
            for i, layer in enumerate(layers):
                if g == len(self.groups) - 1 and i == len(layers) - 1:
                    pooled = h.mean(dim=0)
                h = layer(h, adjs[g])
        offsets = h[:, :3]
        out = {"vertices": xyz + offsets, "init": xyz, "offsets": offsets,
               "kp_offsets": h[:, 3:].reshape(len(h), self.cfg.num_voted, 3), "uv": uv,
               "centre": centre}
        if self.param_head is not None:
            out["params"] = self.param_head(pooled)
        return out
