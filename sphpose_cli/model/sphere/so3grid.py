"""The rotation grid of the spherical head and THE mapping ``R_m2c <-> grid index``.

Conventions (docs/spherical.md):

- The *sphere frame* ``S`` is the camera frame (OpenCV: x right, y down, z forward) turned so
  that the direction towards the camera (camera ``-z``) is e3nn's pole ``+y``::

      x_s = C @ x_c,   C = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]   (det +1)

  so ``x_s = x_c``, ``y_s = -z_c``, ``z_s = y_c``. A camera-frame rotation ``R`` is
  ``g = C R C^T`` in the sphere frame.
- Grid size ``G``: ``G^3`` cells, e3nn Y-X-Y Euler angles ``g = Ry(alpha) Rx(beta) Ry(gamma)``
  with ``alpha_a = 2 pi a / G``, ``beta_j = (j + 1/2) pi / G``, ``gamma_c = 2 pi c / G``
  (the SOFT grid of Kostelec & Rockmore); flat index ``(a * G + j) * G + c``.
- Cell ``i`` stands for the rotation ``R_m2c = C^T g_i C``.

Every rotation <-> index conversion in sphpose goes through :func:`R_to_index` /
:func:`index_to_R`; nothing outside this package sees Euler angles or the +y pole.
"""

from __future__ import annotations

import math

import torch

from sphpose_cli.geometry.rotations import project_to_SO3
from sphpose_cli.model.sphere.fourier import SO3Fourier

C_CAM_TO_SPHERE = ((1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0))


def cam_to_sphere_matrix(dtype=torch.float32, device=None) -> torch.Tensor:
    """The fixed rotation ``C`` (3, 3) with ``x_sphere = C @ x_cam``."""
    return torch.tensor(C_CAM_TO_SPHERE, dtype=dtype, device=device)


def grid_angles(G: int, dtype=torch.float64) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Euler angles (radians) of the grid axes: alpha (G,), beta (G,), gamma (G,)."""
    i = torch.arange(G, dtype=dtype)
    return i * 2 * math.pi / G, (i + 0.5) * math.pi / G, i * 2 * math.pi / G


def split_index(idx: torch.Tensor, G: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Flat index (...,) long -> (a, j, c) indices of alpha, beta, gamma."""
    return idx // (G * G), (idx // G) % G, idx % G


def index_to_R(idx: torch.Tensor, G: int) -> torch.Tensor:
    """Grid index (...,) long -> ``R_m2c`` (..., 3, 3) float64 of that cell (camera frame)."""
    from e3nn.o3 import angles_to_matrix

    al, be, ga = grid_angles(G)
    a, j, c = split_index(idx.long().cpu(), G)
    g = angles_to_matrix(al[a], be[j], ga[c])
    C = cam_to_sphere_matrix(torch.float64)
    return C.T @ g @ C


def R_to_sphere_coeffs(R_m2c: torch.Tensor) -> torch.Tensor:
    """Coefficients (1) of ``f(g) = tr(g_sphere^T g)`` for ``g_sphere = C R C^T``: (B, 10).

    e3nn's ``D^1(g)`` equals the matrix ``g`` itself, so ``f`` lives in degree 1 only:
    ``F^1 = g_sphere / sqrt(3)``. Its maximum over the grid is the geodesically nearest cell
    (``angle = acos((tr - 1)/2)`` decreases with the trace).
    """
    C = cam_to_sphere_matrix(torch.float64)
    g = C @ R_m2c.to(torch.float64).cpu() @ C.T
    B = g.shape[0]
    return torch.cat([torch.zeros(B, 1, dtype=torch.float64), g.reshape(B, 9) / math.sqrt(3)], dim=1)


def R_to_index(R_m2c: torch.Tensor, G: int, beta_chunk: int = 8) -> torch.Tensor:
    """Index of the grid cell geodesically nearest to each rotation (exact, all cells scanned).

    Args:
        R_m2c: (B, 3, 3) rotation matrices, camera frame.
        G: grid size.
        beta_chunk: beta rows evaluated at once (bounds memory at B * G^2 * beta_chunk).
    Returns:
        (B,) long flat indices.
    """
    fo = _trace_fourier(G)
    F = R_to_sphere_coeffs(R_m2c)
    best_val = torch.full((F.shape[0],), -math.inf, dtype=torch.float64)
    best_idx = torch.zeros(F.shape[0], dtype=torch.long)
    with torch.no_grad():
        for j0 in range(0, G, beta_chunk):
            sl = slice(j0, min(G, j0 + beta_chunk))
            vals = fo.to_grid(F, sl)  # (B, G, nb, G) trace values
            nb = vals.shape[-2]
            v, i = vals.reshape(F.shape[0], -1).max(dim=1)
            a, jj, c = i // (nb * G), (i // G) % nb, i % G
            better = v > best_val
            best_val = torch.where(better, v, best_val)
            best_idx = torch.where(better, (a * G + jj + j0) * G + c, best_idx)
    return best_idx


_TRACE_CACHE: dict[int, SO3Fourier] = {}


def _trace_fourier(G: int) -> SO3Fourier:
    if G not in _TRACE_CACHE:
        _TRACE_CACHE[G] = SO3Fourier(1, G, G, G, dtype=torch.float64)
    return _TRACE_CACHE[G]


def grid_resolution(G: int) -> float:
    """Upper bound (radians) on the angle from any rotation to its nearest cell: ``2.5 pi / G``.

    By the triangle inequality of the bi-invariant metric, moving each Euler angle to its
    nearest grid value costs at most ``pi/G`` (alpha) + ``pi/(2G)`` (beta) + ``pi/G`` (gamma).
    """
    return 2.5 * math.pi / G


_GRID_CACHE: dict[int, torch.Tensor] = {}


def grid_rotations(G: int) -> torch.Tensor:
    """``R_m2c`` of every cell, (G^3, 3, 3) float64, flat-index order (cached per G)."""
    if G not in _GRID_CACHE:
        _GRID_CACHE[G] = index_to_R(torch.arange(G ** 3), G)
    return _GRID_CACHE[G]


def local_mean_rotation(logits: torch.Tensor, index: torch.Tensor, G: int, radius: float) -> torch.Tensor:
    """Sub-cell read-out: the probability-weighted chordal mean of the cells near the argmax.

    Args:
        logits: (B, G^3) grid logits, flat-index order; index: (B,) long, each row's chosen cell;
        G: the grid; radius: radians, the cells within this geodesic angle of the chosen one.
    Returns:
        (B, 3, 3) float64 ``R_m2c``: the rotation nearest (Frobenius) to ``sum_i p_i R_i`` over
        those cells, ``p`` the softmax of the row (the chosen cell alone when radius is 0).
    Dense over the grid: (B, G^3) float64 and the cached cell rotations (G = 120: 1.7 M cells).
    Not differentiable (an inference read-out; the projection is ``geometry.rotations.project_to_SO3``).
    """
    cells = grid_rotations(G).to(logits.device)                       # (G^3, 3, 3)
    chosen = cells[index]                                              # (B, 3, 3)
    cos = (torch.einsum("bij,nij->bn", chosen, cells) - 1) / 2         # cos of the angle to each cell
    near = cos >= math.cos(radius) - 1e-9
    w = torch.softmax(logits.double(), dim=1) * near
    M = torch.einsum("bn,nij->bij", w, cells)
    return torch.from_numpy(project_to_SO3(M.detach().cpu().numpy())).to(logits.device)


def soft_targets(R_targets: torch.Tensor, G: int, sigma: float, chunk: int = 1 << 22) -> torch.Tensor:
    """Gaussian target distribution over the grid around one rotation or a set (an orbit).

    ``q_i = exp(-d_i^2 / (2 sigma^2)) / sum_i' exp(-d_i'^2 / (2 sigma^2))`` with ``d_i`` the
    geodesic angle from cell ``i`` to the nearest target: ``d_i = min_m acos((tr(g_i^T R_m) - 1)
    / 2) = acos((max_m tr(g_i^T R_m) - 1) / 2)``, where ``tr(g_i^T R_m)`` is the dot product of
    the flattened matrices, so all G^3 x M traces are one matmul. Normalised as a softmax of
    ``-d^2 / (2 sigma^2)`` (the nearest cell's weight is 1 before normalising), so sigma -> 0
    tends to the one-hot of the nearest cell instead of underflowing.

    Args:
        R_targets: (B, M, 3, 3) target rotations (camera-frame convention of the cells), M ≥ 1.
        G: grid size. sigma: radians, > 0.
        chunk: bound on B_chunk * M * G^3 trace values evaluated at once.
    Returns:
        (B, G^3) float64, rows summing to 1.
    """
    cells = grid_rotations(G).reshape(-1, 9)                                  # (G^3, 9)
    B, M = R_targets.shape[:2]
    flat = R_targets.detach().to("cpu", torch.float64).reshape(B, M, 9)
    step = max(1, chunk // max(1, M * cells.shape[0]))
    out = []
    for b0 in range(0, B, step):
        tr = (flat[b0:b0 + step] @ cells.T).amax(dim=1)                       # (b, G^3)
        d = torch.acos(((tr - 1) / 2).clamp(-1.0, 1.0))
        out.append(torch.softmax(-d * d / (2 * sigma * sigma), dim=1))
    return torch.cat(out)


def orbit_cell_mask(R_targets: torch.Tensor, G: int) -> torch.Tensor:
    """Cells of a set of rotations: (B, M, 3, 3) -> (B, G^3) bool, True at each member's nearest
    cell (:func:`R_to_index`; members sharing a cell mark it once)."""
    B, M = R_targets.shape[:2]
    idx = R_to_index(R_targets.detach().to("cpu", torch.float64).reshape(B * M, 3, 3), G).reshape(B, M)
    return torch.zeros(B, G ** 3, dtype=torch.bool).scatter_(1, idx, True)
