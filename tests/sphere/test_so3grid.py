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
