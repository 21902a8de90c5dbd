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
from sphpose_cli.geometry.torch_rotations import rot6d_to_R
from sphpose_cli.model.graph.graph_input import GraphInput, stack_graph_field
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
        h: (..., V, C) per-vertex values (features, pixels or metres), e.g. N objects (N, V, C).
        parents: (E, 2) int64 edge ends in [0, V).
    Returns:
        (..., V + E, C): rows [0, V) are ``h``; row V + k is ``(h[p_k0] + h[p_k1]) / 2``.
    """
    return torch.cat([h, 0.5 * (h[..., parents[:, 0], :] + h[..., parents[:, 1], :])], dim=-2)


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
        """h: (N, V, c_in) N objects on one topology; adj: (V, V) sparse. Returns (N, V, c_out).

        The N objects are one (V, N·C) sparse product (the topology is static), not N small ones.
        """
        N, V, _ = h.shape

        def spmm(x):
            C = x.shape[-1]
            y = torch.sparse.mm(adj, x.transpose(0, 1).reshape(V, N * C))
            return y.reshape(V, N, C).transpose(0, 1)

        if self.w1.out_features <= self.w1.in_features:   # aggregate the narrower side
            nb = spmm(self.w1(h))
        else:
            nb = self.w1(spmm(h))
        out = self.w0(h) + nb
        return torch.relu(out) if self.act else out


def params_to_pose(params: torch.Tensor, centre_m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Direct-parameter head output to a pose.

    Args:
        params: (..., 9) = 6D rotation (model → camera) ⊕ translation residual, metres.
        centre_m: (..., 3) centroid of the level-0 vertices, camera frame, metres.
    Returns:
        R_m2c (..., 3, 3), t_m2c (..., 3) = centre_m + residual, metres.
    """
    return rot6d_to_R(params[..., :6]), centre_m + params[..., 6:9]


def vertex_inputs(feature_maps: list[torch.Tensor], img_idx: torch.Tensor, image_hw: tuple[int, int],
                  graphs: list[GraphInput], sph_feat: torch.Tensor | None = None,
                  xyz_scale: torch.Tensor | None = None,
                  boxes: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Level-0 vertex input of N objects: CNN features at each vertex's assigned sample ⊕
    ``sph_feat`` ⊕ the vertex coordinates centred on their centroid (÷ ``xyz_scale``).

    Args:
        feature_maps: list of (B, C_i, H_i, W_i) whole-image maps; img_idx: (N,) long.
        image_hw: (H, W). graphs: N :class:`GraphInput`. sph_feat: (N, V, C_s) or None.
        xyz_scale: (N,) metres or None (coordinates stay in metres).
        boxes: (N, 3) pixels when the maps are per-object crops (``sample_feature_maps``).
    Returns:
        h (N, V, ΣC_i + C_s + 3), xyz (N, V, 3) metres camera frame, centre (N, 3) metres.
    """
    ref = feature_maps[0]
    dev, dt = ref.device, ref.dtype
    xyz = stack_graph_field(graphs, "vertices_xyz", dev, dt)
    auv = stack_graph_field(graphs, "assigned_uv", dev, dt)
    centre = xyz.mean(dim=1)
    parts = [sample_feature_maps(feature_maps, img_idx, auv, image_hw, boxes)]
    if sph_feat is not None:
        parts.append(sph_feat.to(dt))
    rel = xyz - centre[:, None]
    if xyz_scale is not None:
        rel = rel / xyz_scale.to(dev, dt)[:, None, None]
    return torch.cat(parts + [rel], dim=2), xyz, centre


class GraphDecoder(nn.Module):
    """The GCN branch: 3 groups of GCN layers joined by 2 unpoolings, then the heads.

    Level-0 input per vertex: CNN features at its assigned sample ⊕ spherical features ⊕ vertex
    coordinates (camera frame, centred on the vertices' centroid), i.e. 512 + 3 at the paper's
    widths. After each unpooling the CNN maps are sampled again at the new vertices' image
    positions (midpoints of the edges' 2D ends) and concatenated. Heads: the output GCN layer
    gives a deformation offset (3) and offsets to the K + 1 keypoints (3 each) per vertex; the
    pooled "parameter" head gives 6D rotation + translation residual (9).

    N objects per call: the topology and its sparse adjacencies are static and cached per
    device, so N objects cost one sparse product per layer (:class:`GraphConv`) plus three
    ``grid_sample`` look-ups per map.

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

    def forward(self, feature_maps: list[torch.Tensor], img_idx: torch.Tensor, image_hw: tuple[int, int],
                graphs: list[GraphInput], sph_feat: torch.Tensor | None = None,
                xyz_scale: torch.Tensor | None = None, boxes: torch.Tensor | None = None) -> dict:
        """Run the graph branch for N objects (N = 1 is the same call).

        Args:
            feature_maps: list of (B, C_i, H_i, W_i) CNN maps, each covering the whole image.
            img_idx: (N,) long, the image of each object.
            image_hw: (H, W) image size, pixels (the frame of the graphs' uv).
            graphs: the N objects' :class:`GraphInput`.
            sph_feat: (N, V0, sph_channels) spherical features at the vertices' 2D
                correspondences, or None when ``sph_channels == 0``.
            xyz_scale: (N,) metres or None. The coordinate input ``xyz − centre`` is divided by
                it and the outputs ``offsets``/``kp_offsets`` are in its unit (the network
                passes the object diameters: O(1) inputs and outputs for any object size);
                None: metres.
            boxes: (N, 3) ``(c_u, c_v, side)`` pixels when ``feature_maps`` are per-object
                crops of those boxes (``model.crop_input=image``), else None.
        Returns:
            dict with
              ``vertices`` (N, V_f, 3) metres camera frame = ``init`` + ``offsets`` · scale;
              ``init`` (N, V_f, 3) interpolated level-0 positions, metres;
              ``offsets`` (N, V_f, 3); ``kp_offsets`` (N, V_f, K+1, 3), keypoint minus vertex
              (a vertex votes ``vertices + kp_offsets · scale``); ``uv`` (N, V_f, 2) pixels;
              ``centre`` (N, 3) centroid of level-0 vertices, metres; ``params`` (N, 9) when the
              parameter head exists (see :func:`params_to_pose`), else None.
        """
        ref = feature_maps[0]
        dev, dt = ref.device, ref.dtype
        adjs, parents = self._topology(dev, dt)
        N, V0 = len(graphs), self.levels[0].num_vertices
        if self.sph_channels and (sph_feat is None or sph_feat.shape != (N, V0, self.sph_channels)):
            raise ValueError(f"sph_feat must be ({N}, {V0}, {self.sph_channels})")
        h, xyz, centre = vertex_inputs(feature_maps, img_idx, image_hw, graphs,
                                       sph_feat if self.sph_channels else None, xyz_scale, boxes)
        uv = stack_graph_field(graphs, "vertices_uv", dev, dt)
        pooled = None
        for g, layers in enumerate(self.groups):
            if g > 0:
                p = parents[g - 1]
                h, uv, xyz = unpool_features(h, p), unpool_features(uv, p), unpool_features(xyz, p)
                h = torch.cat([h, sample_feature_maps(feature_maps, img_idx, uv, image_hw, boxes)], dim=2)
            for i, layer in enumerate(layers):
                if g == len(self.groups) - 1 and i == len(layers) - 1:
                    pooled = h.mean(dim=1)
                h = layer(h, adjs[g])
        offsets = h[..., :3]
        vertices = xyz + offsets if xyz_scale is None else xyz + offsets * xyz_scale.to(dev, dt)[:, None, None]
        return {"vertices": vertices, "init": xyz, "offsets": offsets,
                "kp_offsets": h[..., 3:].reshape(h.shape[0], h.shape[1], self.cfg.num_voted, 3), "uv": uv,
                "centre": centre, "params": None if self.param_head is None else self.param_head(pooled)}
