"""The rotation grid: index <-> R_m2c round trips, exact nearest-cell search, conventions."""

from __future__ import annotations

import math

import pytest
import torch
from e3nn import o3

from sphpose_cli.errors import SphposeError
from sphpose_cli.model.sphere import SphereConfig
from sphpose_cli.geometry.torch_rotations import geodesic_angle
from sphpose_cli.model.sphere.so3grid import (R_to_index, cam_to_sphere_matrix,
                                              grid_resolution, index_to_R)


def test_cam_to_sphere_sends_view_direction_to_pole():
    C = cam_to_sphere_matrix(torch.float64)
    assert torch.allclose(C @ torch.tensor([0.0, 0, -1], dtype=torch.float64), torch.tensor([0.0, 1, 0], dtype=torch.float64))
    assert torch.det(C) == pytest.approx(1.0)


def test_index_to_R_hand_value_first_cell():
    # cell 0: alpha = 0, beta = pi/(2G), gamma = 0 -> Rx(pi/(2G)) in the sphere frame
    G = 10
    C = cam_to_sphere_matrix(torch.float64)
    g = o3.matrix_x(torch.tensor(math.pi / (2 * G), dtype=torch.float64))
    assert torch.allclose(index_to_R(torch.tensor([0]), G)[0], C.T @ g @ C, atol=1e-12)


def test_every_cell_round_trips_to_itself():
    G = 10
    idx = torch.arange(G ** 3)
    assert torch.equal(R_to_index(index_to_R(idx, G), G), idx)


@pytest.mark.parametrize("G", [10, 20, 60])
def test_random_rotation_lands_within_grid_resolution(G):
    R = o3.rand_matrix(64, dtype=torch.float64)
    back = index_to_R(R_to_index(R, G), G)
    assert geodesic_angle(R, back).max() <= grid_resolution(G)


def test_nearest_cell_is_exact_against_brute_force():
    G = 10
    cells = index_to_R(torch.arange(G ** 3), G)  # (1000, 3, 3)
    R = o3.rand_matrix(50, dtype=torch.float64)
    brute = geodesic_angle(R[:, None], cells[None]).argmin(dim=1)
    assert torch.equal(R_to_index(R, G), brute)


def test_g120_nearest_cell_runs_in_chunks():
    R = o3.rand_matrix(2, dtype=torch.float64)
    back = index_to_R(R_to_index(R, 120, beta_chunk=16), 120)
    assert geodesic_angle(R, back).max() <= grid_resolution(120)


def test_config_rejects_other_grid_sizes():
    with pytest.raises(SphposeError, match="sphere.grid"):
        SphereConfig(grid=30)
    assert SphereConfig().grid == 20


def test_local_mean_readout_finds_the_peak_between_cells():
    from sphpose_cli.model.sphere.so3grid import grid_rotations, local_mean_rotation

    G = 20
    cells = grid_rotations(G)
    torch.manual_seed(0)
    R0 = o3.rand_matrix(50, dtype=torch.float64)
    logits = 20 * torch.einsum("bij,nij->bn", R0, cells)      # a broad peak at off-grid R0
    idx = logits.argmax(1)
    err_cell = geodesic_angle(cells[idx], R0)
    err_mean = geodesic_angle(local_mean_rotation(logits, idx, G, math.radians(30)), R0)
    assert math.degrees(err_cell.median()) > 5 and math.degrees(err_mean.median()) < 2.5
    assert torch.allclose(torch.linalg.det(local_mean_rotation(logits, idx, G, 0.5)), torch.ones(50, dtype=torch.float64))


def test_local_mean_readout_hand_cases():
    from sphpose_cli.model.sphere.so3grid import grid_rotations, local_mean_rotation

    G = 10
    cells = grid_rotations(G)
    logits = torch.randn(3, G ** 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    idx = torch.tensor([5, 123, 999])
    assert torch.allclose(local_mean_rotation(logits, idx, G, 1e-3), cells[idx], atol=1e-12)   # the cell alone
    # two neighbouring cells (alpha steps of 36°) of equal probability, the rest far below: the midpoint
    a, b = 0 * G * G + 4 * G + 0, 1 * G * G + 4 * G + 0            # (a, j, c) flat: (a * G + j) * G + c
    lg = torch.full((1, G ** 3), -1e3, dtype=torch.float64)
    lg[0, a] = lg[0, b] = 0.0
    Rm = local_mean_rotation(lg, torch.tensor([a]), G, math.radians(40))[0]
    half = geodesic_angle(cells[a], cells[b]) / 2
    assert float(geodesic_angle(Rm, cells[a])) == pytest.approx(float(half), abs=1e-9)
    assert float(geodesic_angle(Rm, cells[b])) == pytest.approx(float(half), abs=1e-9)
