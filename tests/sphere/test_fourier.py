"""SO(3) separable transforms vs dense e3nn Wigner matrices; quadrature; the cache."""

from __future__ import annotations

import math

import torch
from e3nn import o3
from e3nn.o3._so3grid import flat_wigner

from sphpose_cli.model.sphere.fourier import SO3Fourier, cache_dir, so3_dim, y_eigenbasis


def _dense(F, L, na, nb, ng):
    a = torch.arange(na, dtype=torch.float64) * 2 * math.pi / na
    b = (torch.arange(nb, dtype=torch.float64) + 0.5) * math.pi / nb
    c = torch.arange(ng, dtype=torch.float64) * 2 * math.pi / ng
    D = flat_wigner(L, a[:, None, None], b[None, :, None], c[None, None, :])
    return torch.einsum("...i,abci->...abc", F.double(), D)


def test_so3_dim_hand_values():
    assert so3_dim(0) == 1 and so3_dim(1) == 10 and so3_dim(2) == 35


def test_y_eigenbasis_diagonalises_rotation_about_y():
    t = torch.tensor(0.7, dtype=torch.float64)
    for l in range(4):
        V = y_eigenbasis(l)
        k = torch.arange(-l, l + 1, dtype=torch.float64)
        D = (V @ torch.diag(torch.exp(1j * k * t)) @ V.conj().T).real
        assert torch.allclose(D, o3.wigner_D(l, t, torch.tensor(0.0, dtype=torch.float64), torch.tensor(0.0, dtype=torch.float64)), atol=1e-12)


def test_to_grid_matches_dense_wigner_and_odd_sizes():
    L = 3
    F = torch.randn(2, so3_dim(L))
    for na, nb, ng in ((8, 6, 10), (5, 7, 3)):  # sizes below 2L+1 alias, as the dense sum does
        got = SO3Fourier(L, na, nb, ng).to_grid(F)
        ref = _dense(F, L, na, nb, ng)
        assert torch.allclose(got.double(), ref, atol=1e-4 * ref.abs().max())


def test_constant_function_and_degree_one_is_the_matrix():
    fo = SO3Fourier(1, 4, 4, 4, dtype=torch.float64)
    F = torch.zeros(1, 10, dtype=torch.float64)
    F[0, 0] = 2.0
    assert torch.allclose(fo.to_grid(F), torch.full((1, 4, 4, 4), 2.0, dtype=torch.float64))
    # f(g) = sqrt(3) D^1_{mn}(g) F_{mn}; with F = e_{00}/sqrt(3) that is the matrix entry g[0, 0]
    F = torch.zeros(1, 10, dtype=torch.float64)
    F[0, 1] = 1 / math.sqrt(3)
    vals = fo.to_grid(F)[0]
    i = torch.arange(4, dtype=torch.float64)
    a, b, c = i * math.pi / 2, (i + 0.5) * math.pi / 4, i * math.pi / 2
    g = o3.angles_to_matrix(a[:, None, None], b[None, :, None], c[None, None, :])
    assert torch.allclose(vals, g[..., 0, 0], atol=1e-12)


def test_from_grid_inverts_to_grid_at_minimal_grid():
    L = 4
    F = torch.randn(3, so3_dim(L))
    fo = SO3Fourier(L, 2 * L + 1, 2 * L + 2, 2 * L + 1)
    assert torch.allclose(fo.from_grid(fo.to_grid(F)), F, atol=1e-5)


def test_at_cells_and_chunks_match_full_grid():
    L, G = 3, 6
    fo = SO3Fourier(L, G, G, G)
    F = torch.randn(4, so3_dim(L))
    full = fo.to_grid(F)
    assert torch.allclose(fo.to_grid(F, slice(2, 5)), full[:, :, 2:5], atol=1e-5)
    a, j, c = torch.tensor([0, 1, 5, 3]), torch.tensor([5, 0, 2, 4]), torch.tensor([2, 3, 0, 5])
    assert torch.allclose(fo.at_cells(F, a, j, c), full[torch.arange(4), a, j, c], atol=1e-5)


def test_tables_are_cached_on_disk():
    SO3Fourier(2, 4, 6, 4)
    assert any(p.name.startswith("so3fourier_L2_nb6") for p in cache_dir().iterdir())
    SO3Fourier(2, 4, 6, 4)  # second build loads the file
