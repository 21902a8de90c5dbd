"""How fine the SO(3) nonlinearity's grid must be: error of ReLU on (n_alpha, n_beta, n_gamma) grids.

For random band-limited inputs ``F`` (256 signals, L = 4, float64, unit-variance coefficients), the
nonlinearity ``from_grid(relu(to_grid(F)))`` on each grid against the same on a 40³ grid (the
reference), and its equivariance error ``|act(D(Q) F) - D(Q) act(F)| / |act(F)|`` over 4 random
rotations Q, with the grid's cell count — the two GEMMs' cost is proportional to it
(docs/network.md, "Cheaper object steps"; ``sphere.act_grid`` / ``sphere.act_grid_beta``).

    .venv/bin/python benchmarks/act_grid_check.py [L]
"""
import sys

import torch
from e3nn.o3 import rand_matrix

from sphpose_cli.model.sphere.fourier import SO3Fourier, so3_dim
from sphpose_cli.model.sphere.layers import rotate_so3

GRIDS = ((16, 16, 16), (16, 12, 16), (16, 10, 16), (20, 10, 20), (14, 10, 14), (12, 12, 12), (12, 10, 12),
         (10, 10, 10))


def relu_act(L: int, grid: tuple[int, int, int], F: torch.Tensor) -> torch.Tensor:
    g = SO3Fourier(L, *grid, dtype=torch.float64)
    return g.from_grid(torch.relu(g.to_grid(F)))


def main(L: int) -> None:
    torch.manual_seed(0)
    F = torch.randn(256, so3_dim(L), dtype=torch.float64)
    ref = relu_act(L, (40, 40, 40), F)
    Qs = rand_matrix(4, dtype=torch.float64)
    print(f"L = {L}; reference 40^3\n| grid (alpha, beta, gamma) | cells | error vs 40^3 | equivariance error |")
    print("|---|---:|---:|---:|")
    for grid in GRIDS:
        out = relu_act(L, grid, F)
        err = float((out - ref).norm() / ref.norm())
        eq = sum(float((relu_act(L, grid, rotate_so3(F, Q, L)) - rotate_so3(out, Q, L)).norm() / out.norm())
                 for Q in Qs) / len(Qs)
        print(f"| {' x '.join(map(str, grid))} | {grid[0] * grid[1] * grid[2]:,} | {100 * err:.2f} % | {100 * eq:.2f} % |")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 4)
