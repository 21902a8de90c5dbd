"""Learning: the head recovers the rotation of a fixed signal; a 2-fold symmetry splits the mass."""

from __future__ import annotations

import math

import torch
from e3nn import o3

from sphpose_cli.model.sphere import SphereConfig
from sphpose_cli.model.sphere.head import SphericalHead
from sphpose_cli.model.sphere.layers import rotate_s2
from sphpose_cli.geometry.torch_rotations import geodesic_angle
from sphpose_cli.model.sphere.so3grid import cam_to_sphere_matrix, grid_resolution, index_to_R

L, G = 3, 20


def _head() -> SphericalHead:
    cfg = SphereConfig(lmax=L, grid=G, proj_channels=1, proj_bandwidth=L + 1, s2_channels=8,
                       so3_channels=(8, 1), act_grid=4 * L)
    return SphericalHead(cfg, in_channels=1)


def _batch(signal: torch.Tensor, n: int):
    """Inputs (n, 1, (L+1)^2) of the signal rotated by random g, and R_m2c = C^T g C."""
    C = cam_to_sphere_matrix()
    g = o3.rand_matrix(n)
    f = torch.stack([rotate_s2(signal, gi, L) for gi in g])[:, None]
    return f, C.T @ g @ C


def _train(head: SphericalHead, signal: torch.Tensor, steps: int) -> None:
    opt = torch.optim.Adam(head.parameters(), lr=0.03)
    for _ in range(steps):
        f, R = _batch(signal, 8)
        loss = head.loss(head.forward_coeffs(f), R)
        opt.zero_grad()
        loss.backward()
        opt.step()


def test_recovers_rotation_of_asymmetric_signal_within_one_cell():
    signal = torch.randn((L + 1) ** 2)
    head = _head()
    _train(head, signal, 60)
    f, R = _batch(signal, 16)
    with torch.no_grad():
        out = head.forward_coeffs(f)
    err = geodesic_angle(out["R"].double(), R.double())
    assert err.max() <= grid_resolution(G), err


def test_two_fold_symmetric_signal_puts_mass_on_both_cells():
    C = cam_to_sphere_matrix()
    S = o3.matrix_x(torch.tensor(math.pi))  # 180 deg about x (sphere frame)
    s = torch.randn((L + 1) ** 2)
    signal = 0.5 * (s + rotate_s2(s, S, L))  # invariant: O_S signal = signal
    assert torch.allclose(rotate_s2(signal, S, L), signal, atol=1e-5)
    head = _head()
    _train(head, signal, 60)
    f, R = _batch(signal, 4)
    with torch.no_grad():
        p = head.probabilities(head.forward_coeffs(f))  # (4, G^3)
    cells = index_to_R(torch.arange(G ** 3), G).float()
    S_cam = C.T @ S @ C
    for b in range(4):
        near_a = geodesic_angle(cells, R[b]) < grid_resolution(G)
        near_b = geodesic_angle(cells, R[b] @ S_cam) < grid_resolution(G)
        ma, mb = float(p[b, near_a].sum()), float(p[b, near_b].sum())
        # The loss sees R and R·S equally often, but how a short training splits the mass between
        # the two cells is not fixed by it: over seeds and thread counts the smaller share ranges
        # 0.18-0.5 (0.226 on one CPU failed the old 0.25). What is learned on every machine: the
        # mass sits on the two cells (their sum is ~1.0), and each holds a clear share of it.
        assert min(ma, mb) > 0.1 and ma + mb > 0.8, (ma, mb)
