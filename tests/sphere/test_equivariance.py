"""Equivariance: rotating the input signal by Q rotates the output by Q (paper eq. 6)."""

from __future__ import annotations

import math

import pytest
import torch
from e3nn import o3

from sphpose_cli.model.sphere.fourier import SO3Fourier, so3_dim
from sphpose_cli.model.sphere.head import SphereStack
from sphpose_cli.model.sphere.layers import (S2Conv, SO3Act, SO3Conv, SO3Norm, dh_s2_grid, rotate_s2, rotate_so3,
                                             s2_sh)

L = 4


def _rel(a, b):
    return float((a - b).detach().norm() / b.detach().norm())


def test_rotating_sampled_signal_equals_wigner_on_coefficients():
    # f(Q^-1 x) sampled and transformed == D(Q) f: ties "rotate the signal" to the coefficients
    Q = o3.rand_matrix(dtype=torch.float64)
    f = torch.randn(3, (L + 1) ** 2, dtype=torch.float64)
    xyz, w, _ = dh_s2_grid(L + 1)
    x = xyz.reshape(-1, 3)
    values = s2_sh(L, x @ Q) @ f.T  # f(Q^T x), row vectors: x^T Q = (Q^T x)^T
    coeffs = (w.reshape(-1, 1) * s2_sh(L, x)).T @ values
    assert torch.allclose(coeffs.T, rotate_s2(f, Q, L), atol=1e-10)


def test_s2_conv_left_equivariant_in_coefficients_and_on_grid():
    conv = S2Conv(3, 5, L)
    Q = o3.rand_matrix()
    f = torch.randn(2, 3, (L + 1) ** 2)
    out, out_rot = conv(f), conv(rotate_s2(f, Q, L))
    assert _rel(out_rot, rotate_so3(out, Q, L)) < 1e-4
    # on the grid: out'(R) = out(Q^-1 R); check at grid rotations R via the dense evaluator
    fo = SO3Fourier(L, 6, 6, 6)
    i = torch.arange(6, dtype=torch.float64)
    R = o3.angles_to_matrix(i[:, None, None] * math.pi / 3, (i[None, :, None] + 0.5) * math.pi / 6, i[None, None, :] * math.pi / 3)
    a, b, c = o3.matrix_to_angles(Q.double().T @ R)
    D = torch.cat([math.sqrt(2 * l + 1) * o3.wigner_D(l, a.float(), b.float(), c.float()).flatten(-2) for l in range(L + 1)], -1)
    shifted = torch.einsum("nci,xyzi->ncxyz", out.detach(), D)
    assert _rel(fo.to_grid(out_rot), shifted) < 1e-4


def test_so3_conv_left_equivariant():
    conv = SO3Conv(4, 3, L)
    Q = o3.rand_matrix()
    F = torch.randn(2, 4, so3_dim(L))
    assert _rel(conv(rotate_so3(F, Q, L)), rotate_so3(conv(F), Q, L)) < 1e-4


def test_so3_norm_is_equivariant_and_normalises_each_channel():
    norm = SO3Norm(3)
    with torch.no_grad():
        norm.bias.copy_(torch.tensor([0.5, -1.0, 2.0]))
    Q = o3.rand_matrix()
    F = torch.randn(4, 3, so3_dim(L)) * torch.tensor([0.01, 1.0, 30.0])[None, :, None]
    out = norm(F)
    assert _rel(norm(rotate_so3(F, Q, L)), rotate_so3(out, Q, L)) < 1e-5
    # without the bias every channel has unit RMS over the batch, whatever its scale
    centred = out.clone()
    centred[..., 0] -= norm.bias[None, :]
    assert torch.allclose(centred.pow(2).mean(dim=(0, 2)), torch.ones(3), atol=1e-3)  # eps 1e-8 vs 1e-4
    # the l = 0 coefficient is the mean of the function over SO(3): the bias shifts exactly it
    assert torch.allclose((out - centred)[..., 0], norm.bias.detach().expand(4, 3))
    assert float((out - centred)[..., 1:].abs().max().detach()) == 0.0
    # eval mode uses the running RMS (one training step moves it by `momentum` toward the batch's)
    norm = SO3Norm(3, bias=False)
    norm(F)
    rms = F.pow(2).mean(dim=(0, 2)).sqrt()
    assert torch.allclose(norm.running_rms, 0.9 + 0.1 * rms, rtol=1e-5)
    norm.eval()
    assert torch.allclose(norm(F)[:, :, 1:], F[:, :, 1:] / norm.running_rms[None, :, None], rtol=1e-5)


def test_polynomial_activation_is_exactly_equivariant_on_a_fine_grid():
    act = SO3Act(L, 3 * L + 2, "square")  # square: bandwidth 2L, times D^l: 3L; grid integrates it
    Q = o3.rand_matrix()
    F = torch.randn(2, 3, so3_dim(L))
    assert _rel(act(rotate_so3(F, Q, L)), rotate_so3(act(F), Q, L)) < 1e-4


@pytest.mark.parametrize("norm", [False, True])
def test_whole_stack_equivariant(norm):
    """With ``sphere.norm`` the SO3Norm layers (batch RMS, training mode) keep it exact."""
    stack = SphereStack(2, 4, (4, 4, 4, 1), L, act_grid=3 * L + 2, act="square", norm=norm)
    Q = o3.rand_matrix()
    f = torch.randn(2, 2, (L + 1) ** 2)
    out, _ = stack(f)
    out_rot, _ = stack(rotate_s2(f, Q, L))
    assert _rel(out_rot, rotate_so3(out, Q, L)) < 1e-4


def test_relu_stack_exact_for_grid_symmetries_approximate_otherwise():
    n = 4 * L
    stack = SphereStack(2, 4, (4, 4, 4, 1), L, act_grid=n, act="relu")
    f = torch.randn(2, 2, (L + 1) ** 2)
    out, _ = stack(f)
    Qy = o3.matrix_y(torch.tensor(2 * math.pi * 3 / n))  # permutes the grid's alphas
    assert _rel(stack(rotate_s2(f, Qy, L))[0], rotate_so3(out, Qy, L)) < 1e-4
    Q = o3.rand_matrix()
    assert _rel(stack(rotate_s2(f, Q, L))[0], rotate_so3(out, Q, L)) < 0.1  # aliasing of ReLU


def test_relu_scale_applied_to_coefficients_equals_the_scaled_grid():
    """normalize2mom's constant (sqrt 2 for ReLU) moved past the linear quadrature: the same
    output and grid values as scaling the grid."""
    from e3nn.math import normalize2mom

    act = SO3Act(L, 4 * L, "relu")
    F = torch.randn(3, 2, so3_dim(L))
    grid = act.grid.to_grid(F)
    want_g = normalize2mom(torch.relu)(grid)       # e3nn's scaled ReLU on the grid
    out, g = act(F, return_grid=True)
    assert abs(act.cst - math.sqrt(2)) < 1e-2      # e3nn's sampled estimate of sqrt 2
    assert _rel(g, want_g) < 1e-6 and _rel(out, act.grid.from_grid(want_g)) < 1e-6
    assert _rel(act(F), out) < 1e-7


@pytest.mark.parametrize("n_beta", [2 * L + 2, 12])
def test_anisotropic_activation_grid(n_beta):
    """sphere.act_grid_beta: a (n, n_beta, n) grid keeps the exact linear round trip (n_beta >=
    2L + 2) and the exact equivariance under rotations about y that permute its alphas."""
    n = 4 * L
    F = torch.randn(2, 3, so3_dim(L), dtype=torch.float64)
    lin = SO3Act(L, n, "identity", n_beta)
    lin.grid = SO3Fourier(L, n, n_beta, n, dtype=torch.float64)
    assert lin.grid.to_grid(F).shape == (2, 3, n, n_beta, n)
    assert _rel(lin(F), F) < 1e-10
    stack = SphereStack(2, 4, (4, 4, 1), L, act_grid=n, act="relu", act_grid_beta=n_beta)
    f = torch.randn(2, 2, (L + 1) ** 2)
    out, hidden = stack(f)
    assert hidden.shape == (2, 4, n, n_beta, n)
    Qy = o3.matrix_y(torch.tensor(2 * math.pi * 5 / n))
    assert _rel(stack(rotate_s2(f, Qy, L))[0], rotate_so3(out, Qy, L)) < 1e-4


def test_stack_returns_the_last_nonlinearitys_grid():
    stack = SphereStack(2, 4, (4, 3, 1), L, act_grid=3 * L, act="relu")
    f = torch.randn(2, 2, (L + 1) ** 2)
    out, hidden = stack(f)
    F = stack.convs[0](stack.acts[0](stack.norms[0](stack.s2(f))))
    F = stack.convs[1](stack.acts[1](stack.norms[1](F)))
    F, want = stack.acts[2](stack.norms[2](F), return_grid=True)
    assert len(stack.acts) == 3 and hidden.shape == (2, 3, 3 * L, 3 * L, 3 * L)
    assert _rel(hidden, want) < 1e-6 and _rel(out, stack.convs[2](F)) < 1e-6
