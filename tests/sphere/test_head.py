"""Rotation heads: interface, losses, chunked readout == dense readout, point features, 6D."""

from __future__ import annotations

import math

import pytest
import torch
from e3nn import o3

from sphpose_cli.errors import SphposeError
from sphpose_cli.model.sphere import SphereConfig, build_rotation_head
from sphpose_cli.geometry.torch_rotations import rot6d_to_R as rotation_6d_to_matrix
from sphpose_cli.model.sphere.projection import sphere_to_uv, uv_to_sphere
from sphpose_cli.model.sphere.so3grid import R_to_index, cam_to_sphere_matrix

MINI = dict(lmax=3, proj_channels=4, proj_bandwidth=6, s2_channels=4, so3_channels=(4, 4, 4, 1), act_grid=12)


@pytest.mark.parametrize("kind", ["sphere", "mlp"])
def test_interface_shapes_loss_and_gradients(kind):
    head = build_rotation_head(SphereConfig(head=kind, **MINI), in_channels=6)
    feat = torch.randn(3, 6, 16, 16)
    out = head(feat)
    assert out["R"].shape == (3, 3, 3)
    assert torch.allclose(out["R"] @ out["R"].transpose(1, 2), torch.eye(3).expand(3, 3, 3), atol=1e-5)
    loss = head.loss(out, o3.rand_matrix(3))
    loss.backward()
    assert torch.isfinite(loss) and all(p.grad is not None for p in head.parameters())
    pf = head.sample_points(head(feat), torch.rand(3, 7, 2) * 2 - 1)
    assert pf.shape == (3, 7, head.out_channels)
    if kind == "sphere":
        assert out["logits"].shape == (3, 20 ** 3)
        assert torch.equal(out["index"], out["logits"].argmax(1))


def test_streamed_loss_and_argmax_equal_dense():
    dense = build_rotation_head(SphereConfig(**MINI), in_channels=2)
    streamed = build_rotation_head(SphereConfig(**MINI, max_dense_logits=5000), in_channels=2)
    streamed.load_state_dict(dense.state_dict())
    feat, R = torch.randn(2, 2, 8, 8), o3.rand_matrix(2)
    od, os_ = dense(feat), streamed(feat)
    assert "logits" not in os_ and torch.equal(od["index"], os_["index"])
    ld, ls = dense.loss(od, R), streamed.loss(os_, R)
    assert ld.item() == pytest.approx(ls.item(), rel=1e-4)
    ls.backward()
    assert streamed.stack.s2.weight.grad is not None


def test_loss_is_cross_entropy_at_nearest_cell():
    head = build_rotation_head(SphereConfig(**MINI), in_channels=2)
    out, R = head(torch.randn(2, 2, 8, 8)), o3.rand_matrix(2)
    idx = R_to_index(R, 20)
    logp = out["logits"].log_softmax(1)
    assert head.loss(out, R).item() == pytest.approx(-logp[torch.arange(2), idx].mean().item(), rel=1e-5)


def test_g120_runs_on_cpu_without_dense_logits():
    head = build_rotation_head(SphereConfig(**{**MINI, "grid": 120}, max_dense_logits=1 << 20), in_channels=2)
    out = head(torch.randn(1, 2, 8, 8))
    assert "logits" not in out and 0 <= int(out["index"]) < 120 ** 3
    head.loss(out, o3.rand_matrix(1)).backward()


def test_uv_sphere_round_trip_and_view_direction():
    uv = torch.rand(10, 2) - 0.5
    assert torch.allclose(sphere_to_uv(uv_to_sphere(uv)), uv, atol=1e-6)
    # crop centre sees the camera-facing pole: camera direction (0, 0, -1)
    x_s = uv_to_sphere(torch.zeros(1, 2))[0]
    assert torch.allclose(cam_to_sphere_matrix().T @ x_s, torch.tensor([0.0, 0, -1]))
    # crop right (u > 0) is camera +x, crop down (v > 0) is camera +y
    x_c = cam_to_sphere_matrix().T @ uv_to_sphere(torch.tensor([[0.6, 0.0], [0.0, 0.6]])).T
    assert x_c[0, 0] == pytest.approx(0.6) and x_c[1, 1] == pytest.approx(0.6)


def test_hemisphere_of_a_constant_map_has_half_mean():
    head = build_rotation_head(SphereConfig(**MINI), in_channels=1)
    proj = head.proj
    with torch.no_grad():
        proj.conv.weight.fill_(1.0)
        proj.conv.bias.zero_()
    f = proj(torch.ones(1, 1, 8, 8))[0, 0]
    assert f[0].item() == pytest.approx(0.5, abs=2e-3)  # mean of the hemisphere indicator
    # l = 1: <1_{y>0}, Y_1> = sqrt(3) E[y 1_{y>0}] = sqrt(3)/4 on the y component, 0 elsewhere
    assert f[2].item() == pytest.approx(math.sqrt(3) / 4, abs=2e-2)
    assert abs(f[1].item()) < 1e-3 and abs(f[3].item()) < 1e-3


def test_6d_gram_schmidt_hand_values():
    assert torch.allclose(rotation_6d_to_matrix(torch.tensor([2.0, 0, 0, 3.0, 5.0, 0])), torch.eye(3))
    R = rotation_6d_to_matrix(torch.randn(5, 6))
    assert torch.allclose(torch.det(R), torch.ones(5), atol=1e-5)


def test_profiles():
    assert SphereConfig.for_profile("mini").lmax < SphereConfig.for_profile("small").lmax
    assert SphereConfig.for_profile("paper").grid == 20
    with pytest.raises(SphposeError, match="huge"):
        SphereConfig.for_profile("huge")


def test_readout_grid_reads_the_same_function_finer_at_inference_only():
    from sphpose_cli.geometry.torch_rotations import geodesic_angle
    from sphpose_cli.model.sphere.fourier import so3_dim
    from sphpose_cli.model.sphere.so3grid import R_to_sphere_coeffs, index_to_R

    head = build_rotation_head(SphereConfig(**MINI, readout_grid=60), in_channels=2)
    # f(g) = tr(g_sphereᵀ g): degree 1 only, peaked at an off-grid R0 (camera frame)
    R0 = o3.angles_to_matrix(torch.tensor(0.37), torch.tensor(1.23), torch.tensor(2.71)).double()[None]
    F = torch.zeros(1, so3_dim(3))
    F[:, :10] = R_to_sphere_coeffs(R0).float()
    R0 = R0[0]
    R_c = index_to_R(head._stream_argmax(F), 20)[0]
    R_f = index_to_R(head._stream_argmax(F, head.readout(), 60), 60)[0]
    err_c, err_f = float(geodesic_angle(R_c, R0)), float(geodesic_angle(R_f, R0))
    assert err_f < err_c and err_f < math.radians(6)      # G60: 6° in alpha/gamma, 3° in beta
    feat = torch.randn(2, 2, 8, 8)
    head.eval()
    out = head(feat)
    fine = index_to_R(head._stream_argmax(out["coeffs"], head.readout(), 60), 60).to(out["R"])
    assert torch.equal(out["R"], fine) and out["logits"].shape == (2, 20 ** 3)   # the loss' grid stays
    head.train()
    assert torch.equal(head(feat)["R"], index_to_R(head(feat)["index"], 20).to(out["R"]))


def test_readout_mean_is_the_local_mean_at_inference_only():
    from sphpose_cli.model.sphere.so3grid import index_to_R, local_mean_rotation

    head = build_rotation_head(SphereConfig(**MINI, readout_mean_deg=30.0), in_channels=2)
    feat = torch.randn(2, 2, 8, 8)
    head.eval()
    out = head(feat)
    mean = local_mean_rotation(out["logits"], out["index"], 20, math.radians(30)).to(out["R"])
    assert torch.allclose(out["R"], mean) and not torch.allclose(out["R"], index_to_R(out["index"], 20).to(out["R"]))
    head.train()
    assert torch.equal(head(feat)["R"], index_to_R(head(feat)["index"], 20).to(out["R"]))
