"""The ``cnn`` regression of the ablation (``model.regression=cnn``): a per-vertex MLP over the
GCN's level-0 inputs, no graph convolution and no unpooling; same outputs as the decoder."""

from __future__ import annotations

import torch
import torch.nn as nn

from sphpose_cli.model.graph.gcn import vertex_inputs
from sphpose_cli.model.graph.graph_input import GraphInput, stack_graph_field


class PointHead(nn.Module):
    """Per-vertex MLP → deformation (3) and K + 1 keypoint offsets (3 each) for N objects.

    Args:
        c_in: level-0 input width (CNN taps + spherical extras + 3). hidden: MLP width.
        n_out: 3 + 3(K+1).
    """

    def __init__(self, c_in: int, hidden: int, n_out: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(c_in, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, hidden),
                                 nn.ReLU(inplace=True), nn.Linear(hidden, n_out))
        with torch.no_grad():   # start with small offsets, as the decoder's output layer
            self.net[-1].weight.mul_(0.01)
            self.net[-1].bias.zero_()

    def forward(self, feature_maps: list[torch.Tensor], img_idx: torch.Tensor, image_hw: tuple[int, int],
                graphs: list[GraphInput], sph_feat: torch.Tensor | None = None,
                xyz_scale: torch.Tensor | None = None, boxes: torch.Tensor | None = None) -> dict:
        """Arguments and returned keys as :meth:`GraphDecoder.forward` (level 0 only: V_f = V0;
        ``params`` is None)."""
        h, xyz, centre = vertex_inputs(feature_maps, img_idx, image_hw, graphs, sph_feat, xyz_scale, boxes)
        y = self.net(h)
        offsets = y[..., :3]
        vertices = xyz + offsets if xyz_scale is None else xyz + offsets * xyz_scale.to(xyz)[:, None, None]
        return {"vertices": vertices, "init": xyz, "offsets": offsets,
                "kp_offsets": y[..., 3:].reshape(xyz.shape[0], xyz.shape[1], -1, 3),
                "uv": stack_graph_field(graphs, "vertices_uv", xyz.device, xyz.dtype), "centre": centre,
                "params": None}
