"""GCN layer, unpooling and the decoder (paper eq. "GCN layer", §3.5, Table "GCN structure"),
for N objects at once: N = 1 and N > 1 give each object the same result."""

import numpy as np
import pytest
import torch

from sphpose_cli.model.graph import (GraphConfig, GraphConv, GraphDecoder, PointHead, adjacency,
                                     build_graph_input, chamfer_distance, keypoint_offset_targets,
                                     kp_offset_l1_loss, params_to_pose, pose_point_loss, unpool_features)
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
    h = torch.randn(3, 4, 5, dtype=torch.float64)                   # N = 3 objects, V = 4
    A = adjacency(EDGES, 4, aggregation, dtype=torch.float64)
    out = layer(h, A)
    Ad = dense_adj(EDGES, 4, aggregation)
    for n in range(3):                                             # each object on its own
        want = torch.relu(h[n] @ layer.w0.weight.T + layer.w0.bias + Ad @ h[n] @ layer.w1.weight.T)
        torch.testing.assert_close(out[n], want)
        torch.testing.assert_close(layer(h[n:n + 1], A)[0], want)


def test_adjacency_mean_rows_sum_to_one():
    A = adjacency(EDGES, 5, "mean").to_dense()      # vertex 4 is isolated: zero row
    torch.testing.assert_close(A.sum(1), torch.tensor([1.0, 1, 1, 1, 0]))
    assert A[2, 3] == pytest.approx(1 / 3) and A[3, 2] == 1.0


def test_unpool_midpoint_features_are_means_and_counts():
    lv0, lv1 = build_topology(4, 1)
    h = torch.randn(2, lv0.num_vertices, 6)
    p = torch.tensor(np.array(lv1.parents))
    out = unpool_features(h, p)
    assert out.shape == (2, lv0.num_vertices + len(lv0.edges), 6) == (2, lv1.num_vertices, 6)
    torch.testing.assert_close(out[:, :16], h)
    for k, (a, b) in enumerate(lv0.edges):
        torch.testing.assert_close(out[:, 16 + k], (h[:, a] + h[:, b]) / 2)
    torch.testing.assert_close(unpool_features(h[1], p), out[1])    # no leading N: the same rule


def _scene(cfg, seed=0):
    H, W = 60, 80
    yy, xx = np.mgrid[:H, :W]
    mask = ((xx - 40) / 25) ** 2 + ((yy - 30) / 18) ** 2 < 1
    K = np.array([[100.0, 0, 40], [0, 100, 30], [0, 0, 1]])
    depth = np.where(mask, 0.6 + 0.001 * xx, 0.0)
    g = build_graph_input(mask, K, depth, 0.8, cfg, np.random.default_rng(seed))
    return g, (H, W)


def _scenes(cfg, n=3):
    gr, hw = zip(*[_scene(cfg, seed) for seed in range(n)])
    return list(gr), hw[0]


def test_decoder_shapes_and_vertices_follow_topology():
    cfg = GraphConfig.for_profile("mini")
    graphs, hw = _scenes(cfg, 2)
    torch.manual_seed(0)
    dec = GraphDecoder(cfg, [8, 4], sph_channels=3)
    maps = [torch.randn(1, 8, 15, 20), torch.randn(1, 4, 30, 40)]
    idx = torch.tensor([0, 0])
    out = dec(maps, idx, hw, graphs, torch.randn(2, cfg.num_vertices, 3))
    Vf = build_topology(cfg.grid_size, cfg.num_unpool)[-1].num_vertices
    assert Vf == 1369
    assert out["vertices"].shape == (2, Vf, 3) and out["kp_offsets"].shape == (2, Vf, 9, 3)
    assert out["params"].shape == (2, 9) and out["uv"].shape == (2, Vf, 2) and out["centre"].shape == (2, 3)
    torch.testing.assert_close(out["vertices"], out["init"] + out["offsets"])
    np.testing.assert_allclose(out["init"][1, :cfg.num_vertices].numpy(), graphs[1].vertices_xyz, rtol=1e-6)
    np.testing.assert_allclose(out["uv"][0, :cfg.num_vertices].numpy(), graphs[0].vertices_uv, rtol=1e-6)
    # the output layer starts small: offsets are centimetres, not metres
    assert out["offsets"].abs().max() < 0.5
    with pytest.raises(ValueError):
        dec(maps, idx, hw, graphs, None)
    with pytest.raises(ValueError):
        dec(maps, idx, hw, graphs, torch.randn(1, cfg.num_vertices, 3))


def _same_per_object(head, maps, idx, hw, graphs, sph, scale):
    """``head`` on N objects gives each object what it gives that object alone (N = 1)."""
    out = head(maps, idx, hw, graphs, sph, xyz_scale=scale)
    for n in range(len(graphs)):
        one = head(maps, idx[n:n + 1], hw, graphs[n:n + 1], None if sph is None else sph[n:n + 1],
                   xyz_scale=scale[n:n + 1])
        for k, v in out.items():
            if v is not None:
                torch.testing.assert_close(v[n], one[k][0], rtol=0, atol=1e-12, msg=k)
    return out


def test_decoder_of_n_objects_equals_n_single_object_calls():
    """With the diameters as ``xyz_scale`` (as the network always calls it) and objects in
    different images: the one sparse product for all N must not mix objects."""
    cfg = GraphConfig.for_profile("mini")
    graphs, hw = _scenes(cfg, 3)
    torch.manual_seed(0)
    dec = GraphDecoder(cfg, [8, 4], sph_channels=3).double()
    maps = [torch.randn(2, 8, 15, 20, dtype=torch.float64), torch.randn(2, 4, 30, 40, dtype=torch.float64)]
    idx = torch.tensor([1, 0, 1])
    scale = torch.tensor([0.1, 0.25, 0.05], dtype=torch.float64)
    out = _same_per_object(dec, maps, idx, hw, graphs, torch.randn(3, cfg.num_vertices, 3, dtype=torch.float64),
                           scale)
    # the coordinate input is divided by the scale, the offsets come back in its unit
    torch.testing.assert_close(out["vertices"], out["init"] + out["offsets"] * scale[:, None, None])


def test_point_head_of_n_objects_equals_n_single_object_calls():
    cfg = GraphConfig.for_profile("mini")
    graphs, hw = _scenes(cfg, 3)
    torch.manual_seed(0)
    head = PointHead(8 + 4 + 3, 16, 3 + 3 * cfg.num_voted).double()
    maps = [torch.randn(2, 8, 15, 20, dtype=torch.float64), torch.randn(2, 4, 30, 40, dtype=torch.float64)]
    out = _same_per_object(head, maps, torch.tensor([0, 1, 1]), hw, graphs, None,
                           torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64))
    assert out["kp_offsets"].shape == (3, cfg.num_vertices, cfg.num_voted, 3) and out["params"] is None
    np.testing.assert_allclose(out["init"][2].numpy(), graphs[2].vertices_xyz, rtol=1e-12)


def test_every_loss_reaches_every_parameter():
    cfg = GraphConfig.for_profile("mini")
    graphs, hw = _scenes(cfg, 1)
    torch.manual_seed(0)
    dec = GraphDecoder(cfg, [8, 4], sph_channels=3)
    maps = [torch.randn(1, 8, 15, 20, requires_grad=True), torch.randn(1, 4, 30, 40, requires_grad=True)]
    sph = torch.randn(1, cfg.num_vertices, 3, requires_grad=True)
    out = dec(maps, torch.tensor([0]), hw, graphs, sph)
    gen = torch.Generator().manual_seed(1)
    gt_surface = torch.randn(1, 300, 3, generator=gen) * 0.05 + torch.tensor([0.0, 0.0, 0.62])
    kp_cam = torch.randn(1, 9, 3, generator=gen) * 0.05 + torch.tensor([0.0, 0.0, 0.62])
    model_pts = torch.randn(1, 100, 3, generator=gen) * 0.05
    labels = torch.ones(out["vertices"].shape[:2], dtype=torch.bool)
    l_cd = chamfer_distance(out["vertices"], gt_surface).mean()
    l_kp = kp_offset_l1_loss(out["kp_offsets"], keypoint_offset_targets(out["vertices"], kp_cam), labels)
    R, t = params_to_pose(out["params"], out["centre"])
    l_p = pose_point_loss(R, t, torch.eye(3)[None], kp_cam[:, -1], model_pts, torch.tensor([False]),
                          torch.tensor([0.1]))
    (l_cd + l_kp + l_p).backward()
    for name, p in dec.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name
    for x in maps + [sph]:
        assert x.grad is not None and x.grad.abs().sum() > 0


def test_params_to_pose_hand_values():
    p = torch.tensor([[0.0, 2.0, 0.0, -3.0, 0.0, 0.0, 0.01, 0.02, 0.03]])   # b1 = e_y, b2 = −e_x
    R, t = params_to_pose(p, torch.tensor([[0.0, 0.0, 0.5]]))
    torch.testing.assert_close(R[0], torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]))   # 90° about z
    torch.testing.assert_close(t[0], torch.tensor([0.01, 0.02, 0.53]))


def test_paper_widths_follow_table():
    cfg = GraphConfig()
    dec = GraphDecoder(cfg, [512], sph_channels=0)
    first = dec.groups[0][0]
    assert first.w0.in_features == 512 + 3 and first.w0.out_features == 192
    widths = [[(l.w0.in_features, l.w0.out_features) for l in grp] for grp in dec.groups]
    assert widths == [[(515, 192), (192, 192)], [(704, 192), (192, 192)], [(704, 3 + 27)]]
