"""GCN layer, unpooling and the decoder (paper eq. "GCN layer", §3.5, Table "GCN structure")."""

import numpy as np
import pytest
import torch

from sphpose_cli.model.graph import (GraphConfig, GraphConv, GraphDecoder, adjacency,
                                     build_graph_input, chamfer_distance, keypoint_offset_targets,
                                     kp_offset_l1_loss, param_pose_loss, params_to_pose,
                                     rot6d_to_R, unpool_features)
from sphpose_cli.model.graph.grid_graph import build_topology

EDGES = np.array([[0, 1], [1, 2], [0, 2], [2, 3]])


def dense_adj(edges, n, aggregation):
    A = np.zeros((n, n))
    A[edges[:, 0], edges[:, 1]] = 1
    A[edges[:, 1], edges[:, 0]] = 1
    if aggregation == "mean":
        A = A / A.sum(1, keepdims=True)
    return torch.tensor(A)


@pytest.mark.parametrize("aggregation", ["mean", "sum"])
@pytest.mark.parametrize("c_out", [2, 7])
def test_graph_conv_matches_dense_formula(aggregation, c_out):
    torch.manual_seed(0)
    layer = GraphConv(5, c_out).double()
    h = torch.randn(4, 5, dtype=torch.float64)
    A = adjacency(EDGES, 4, aggregation, dtype=torch.float64)
    out = layer(h, A)
    Ad = dense_adj(EDGES, 4, aggregation)
    want = torch.relu(h @ layer.w0.weight.T + layer.w0.bias + Ad @ h @ layer.w1.weight.T)
    torch.testing.assert_close(out, want)


def test_adjacency_mean_rows_sum_to_one():
    A = adjacency(EDGES, 5, "mean").to_dense()      # vertex 4 is isolated: zero row
    torch.testing.assert_close(A.sum(1), torch.tensor([1.0, 1, 1, 1, 0]))
    assert A[2, 3] == pytest.approx(1 / 3) and A[3, 2] == 1.0


def test_unpool_midpoint_features_are_means_and_counts():
    lv0, lv1 = build_topology(4, 1)
    h = torch.randn(lv0.num_vertices, 6)
    p = torch.tensor(np.array(lv1.parents))
    out = unpool_features(h, p)
    assert out.shape == (lv0.num_vertices + len(lv0.edges), 6) == (lv1.num_vertices, 6)
    torch.testing.assert_close(out[:16], h)
    for k, (a, b) in enumerate(lv0.edges):
        torch.testing.assert_close(out[16 + k], (h[a] + h[b]) / 2)


def test_rot6d_gives_rotations():
    R = rot6d_to_R(torch.randn(10, 6, dtype=torch.float64))
    I = torch.eye(3, dtype=torch.float64).expand(10, 3, 3)
    torch.testing.assert_close(R @ R.transpose(1, 2), I)
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(10, dtype=torch.float64))
    R0 = torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    torch.testing.assert_close(rot6d_to_R(torch.cat([2 * R0[:, 0], R0[:, 1] + R0[:, 0]])), R0)


def _scene(cfg, seed=0):
    H, W = 60, 80
    yy, xx = np.mgrid[:H, :W]
    mask = ((xx - 40) / 25) ** 2 + ((yy - 30) / 18) ** 2 < 1
    K = np.array([[100.0, 0, 40], [0, 100, 30], [0, 0, 1]])
    depth = np.where(mask, 0.6 + 0.001 * xx, 0.0)
    g = build_graph_input(mask, K, depth, 0.8, cfg, np.random.default_rng(seed))
    return g, (H, W)


def test_decoder_shapes_and_vertices_follow_topology():
    cfg = GraphConfig.for_profile("mini")
    g, hw = _scene(cfg)
    torch.manual_seed(0)
    dec = GraphDecoder(cfg, [8, 4], sph_channels=3)
    maps = [torch.randn(1, 8, 15, 20), torch.randn(1, 4, 30, 40)]
    out = dec(maps, hw, g, torch.randn(cfg.num_vertices, 3))
    Vf = build_topology(cfg.grid_size, cfg.num_unpool)[-1].num_vertices
    assert Vf == 1369
    assert out["vertices"].shape == (Vf, 3) and out["kp_offsets"].shape == (Vf, 9, 3)
    assert out["params"].shape == (9,) and out["uv"].shape == (Vf, 2)
    torch.testing.assert_close(out["vertices"], out["init"] + out["offsets"])
    np.testing.assert_allclose(out["init"][:cfg.num_vertices].numpy(), g.vertices_xyz, rtol=1e-6)
    # the output layer starts small: offsets are centimetres, not metres
    assert out["offsets"].abs().max() < 0.5
    with pytest.raises(ValueError):
        dec(maps, hw, g, None)


def test_every_loss_reaches_every_parameter():
    cfg = GraphConfig.for_profile("mini")
    g, hw = _scene(cfg, seed=1)
    torch.manual_seed(0)
    dec = GraphDecoder(cfg, [8, 4], sph_channels=3)
    maps = [torch.randn(1, 8, 15, 20, requires_grad=True), torch.randn(1, 4, 30, 40, requires_grad=True)]
    sph = torch.randn(cfg.num_vertices, 3, requires_grad=True)
    out = dec(maps, hw, g, sph)
    gen = torch.Generator().manual_seed(1)
    gt_surface = torch.randn(300, 3, generator=gen) * 0.05 + torch.tensor([0.0, 0.0, 0.62])
    kp_cam = torch.randn(9, 3, generator=gen) * 0.05 + torch.tensor([0.0, 0.0, 0.62])
    model_pts = torch.randn(100, 3, generator=gen) * 0.05
    labels = torch.as_tensor(np.ones(len(out["vertices"]), bool))
    l_cd = chamfer_distance(out["vertices"], gt_surface)
    l_kp = kp_offset_l1_loss(out["kp_offsets"], keypoint_offset_targets(out["vertices"], kp_cam), labels)
    R, t = params_to_pose(out["params"], out["centre"])
    l_p = param_pose_loss(R, t, torch.eye(3), kp_cam[-1], model_pts)
    (l_cd + l_kp + l_p).backward()
    for name, p in dec.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name
    for x in maps + [sph]:
        assert x.grad is not None and x.grad.abs().sum() > 0


def test_paper_widths_follow_table():
    cfg = GraphConfig()
    dec = GraphDecoder(cfg, [512], sph_channels=0)
    first = dec.groups[0][0]
    assert first.w0.in_features == 512 + 3 and first.w0.out_features == 192
    widths = [[(l.w0.in_features, l.w0.out_features) for l in grp] for grp in dec.groups]
    assert widths == [[(515, 192), (192, 192)], [(704, 192), (192, 192)], [(704, 3 + 27)]]
