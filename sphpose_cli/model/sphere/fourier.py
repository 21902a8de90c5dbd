"""Band-limited functions on SO(3): coefficients <-> values on Euler-angle grids, separably.

A function on SO(3) band-limited to ``L`` is stored as a real vector of ``so3_dim(L) =
sum_l (2l+1)^2`` coefficients (e3nn's ``flat_wigner`` layout, blocks ``l = 0..L``, each block a
row-major ``(2l+1, 2l+1)`` matrix ``F^l``)::

    f(g) = sum_l sqrt(2l+1) * sum_{m,n} D^l_{mn}(g) F^l_{mn}          (1)

with ``D^l`` e3nn's real Wigner matrices. Under the normalised Haar measure this basis is
orthonormal, so ``int f^2 dg = |F|^2``. Left translation ``f(Q^-1 g)`` maps ``F^l -> D^l(Q) F^l``.

Grids are e3nn Y-X-Y Euler grids ``g = Ry(alpha) Rx(beta) Ry(gamma)`` with
``alpha_a = 2 pi a / n_alpha``, ``beta_j = (j + 1/2) pi / n_beta`` (Driscoll-Healy / SOFT),
``gamma_c = 2 pi c / n_gamma``. Evaluation is separable: with ``D_Y(t) = V diag(e^{ikt}) V^H``
(``V`` from the eigenvectors of the y generator), (1) becomes a 2D trigonometric polynomial in
``(alpha, gamma)`` for each ``beta``::

    f(alpha, beta_j, gamma) = Re sum_{k,q} e^{i k alpha} c_{jkq} e^{i q gamma},
    c_{jkq} = sum_l sqrt(2l+1) (V^H d^l(beta_j) V)_{kq} (V^T F^l conj(V))_{kq}

so the tables are only ``(n_beta, L+1, 2L+1, 2L+1)`` and any grid (G = 120: 1.73 M cells) is
evaluated without dense Wigner matrices. Tables are built in float64 and cached on disk
(``$SPHPOSE_CACHE/wigner`` or ``~/.cache/sphpose/wigner``), keyed by ``L`` and ``n_beta``.
"""

from __future__ import annotations

import math
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

import torch

_TABLE_VERSION = 1


def so3_dim(L: int) -> int:
    """Number of real coefficients of an SO(3) function band-limited to ``L``."""
    return sum((2 * l + 1) ** 2 for l in range(L + 1))


def s2_dim(L: int) -> int:
    """Number of real spherical-harmonic coefficients up to degree ``L``: ``(L+1)^2``."""
    return (L + 1) ** 2


def cache_dir() -> Path:
    """Folder of cached Wigner tables: ``$SPHPOSE_CACHE/wigner`` or ``~/.cache/sphpose/wigner``."""
    root = os.environ.get("SPHPOSE_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "sphpose"
    return base / "wigner"


def cached_tables(name: str, builder: Callable[[], dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Load ``<cache_dir>/<name>.pt`` or build it with ``builder()`` and save it atomically.

    A corrupt or unreadable cache file is rebuilt; an unwritable cache folder only skips saving.
    """
    path = cache_dir() / f"{name}.v{_TABLE_VERSION}.pt"
    if path.exists():
        try:
            return torch.load(path, map_location="cpu", weights_only=True)
        except Exception:  # corrupt file (killed writer on a non-atomic FS): rebuild below
            pass
    with float64_default():
        tables = builder()
    try:
        from sphpose_cli.utils.atomic import atomic_path

        with atomic_path(path) as tmp:
            torch.save(tables, tmp)
    except OSError:
        pass
    return tables


@contextmanager
def float64_default() -> Iterator[None]:
    """Make float64 torch's default dtype inside the block.

    e3nn builds its generators (so ``wigner_D``) in the default dtype: float32 would limit
    every table to ~1e-7 and grow with L (specs/model.md, pitfall 3).
    """
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        yield
    finally:
        torch.set_default_dtype(old)


def y_eigenbasis(l: int) -> torch.Tensor:
    """Unitary ``V`` (2l+1, 2l+1) complex128 with ``D^l_Y(t) = V diag(e^{ikt}) V^H``, k = -l..l.

    ``D^l_Y(t) = expm(t J_y)`` is e3nn's real Wigner matrix of a rotation by ``t`` about y;
    columns of ``V`` are ordered by ``k``.
    """
    from e3nn.o3._wigner import so3_generators

    with float64_default():
        J = so3_generators(l)[1].to(torch.float64)
    ev, V = torch.linalg.eig(J)
    order = torch.argsort(ev.imag)
    V = V[:, order]
    return V / torch.linalg.vector_norm(V, dim=0, keepdim=True)


def _build_tables(L: int, n_beta: int) -> dict[str, torch.Tensor]:
    from e3nn.o3 import wigner_D
    from e3nn.o3._s2grid import _quadrature_weights

    P = 2 * L + 1
    beta = (torch.arange(n_beta, dtype=torch.float64) + 0.5) * math.pi / n_beta
    zero = torch.zeros_like(beta)
    dc = torch.zeros(n_beta, L + 1, P, P, dtype=torch.complex128)
    Vpad = torch.zeros(L + 1, P, P, dtype=torch.complex128)
    for l in range(L + 1):
        V = y_eigenbasis(l)
        d = wigner_D(l, zero, beta, zero).to(torch.complex128)  # (n_beta, 2l+1, 2l+1)
        s = slice(L - l, L + l + 1)
        dc[:, l, s, s] = math.sqrt(2 * l + 1) * (V.conj().T @ d @ V)
        Vpad[l, s, s] = V
    if n_beta % 2 == 0:
        w = _quadrature_weights(n_beta // 2, dtype=torch.float64) * n_beta**2  # sums to 1
    else:  # no DH rule: midpoint rule in beta with the sin(beta)/2 density
        w = torch.sin(beta) * (math.pi / n_beta) / 2
        w = w / w.sum()
    return {"dc": dc, "V": Vpad, "w_beta": w, "beta": beta}


class SO3Fourier(torch.nn.Module):
    """Separable transforms between SO(3) coefficients (1) and an Euler grid.

    Args:
        L: bandwidth (max degree).
        n_alpha, n_beta, n_gamma: grid sizes (``alpha``/``gamma`` uniform on [0, 2pi),
            ``beta`` Driscoll-Healy). ``from_grid`` is exact for integrands band-limited to
            ``n_alpha - 1`` / ``n_gamma - 1`` in alpha/gamma and to ``n_beta/2 - 1`` in beta.
        dtype: float32 (the network) or float64 (exact searches).
        dense_limit: when ``cells * so3_dim`` is at most this, the grid's dense Wigner table
            (built separably in float64, cached) is used: one GEMM beats the separable path
            on small grids (the nonlinearity's); larger grids (G = 60, 120) stay separable.
    """

    def __init__(self, L: int, n_alpha: int, n_beta: int, n_gamma: int,
                 dtype: torch.dtype = torch.float32, dense_limit: int = 1 << 24):
        super().__init__()
        self._real = dtype
        self.L, self.n_alpha, self.n_beta, self.n_gamma = L, n_alpha, n_beta, n_gamma
        t = cached_tables(f"so3fourier_L{L}_nb{n_beta}", lambda: _build_tables(L, n_beta))
        # complex tables stored as real/imaginary pairs: real einsums run on BLAS, complex
        # broadcast matmuls of many tiny matrices do not (measured 20x slower)
        w = t["w_beta"] / (n_alpha * n_gamma)
        self._pair("dc", t["dc"], dtype)
        self._pair("dcw", t["dc"] * w[:, None, None, None], dtype)
        self._pair("V", t["V"], dtype)
        self.register_buffer("w_beta", t["w_beta"].to(dtype), persistent=False)
        self.register_buffer("beta", t["beta"].to(dtype), persistent=False)
        k = torch.arange(-L, L + 1, dtype=torch.float64)
        for name, n in (("Ea", n_alpha), ("Eg", n_gamma)):
            ang = torch.arange(n, dtype=torch.float64) * 2 * math.pi / n
            self._pair(name, torch.exp(1j * ang[:, None] * k[None, :]), dtype)
        rows, cols, ls = [], [], []
        for l in range(L + 1):
            m = torch.arange(-l, l + 1) + L
            rows.append(m.repeat_interleave(2 * l + 1))
            cols.append(m.repeat(2 * l + 1))
            ls.append(torch.full(((2 * l + 1) ** 2,), l))
        self.register_buffer("_flat", torch.cat(ls) * (2 * L + 1) ** 2 + torch.cat(rows) * (2 * L + 1)
                             + torch.cat(cols), persistent=False)
        self.dense = n_alpha * n_beta * n_gamma * so3_dim(L) <= dense_limit
        if self.dense:
            key = f"so3dense_L{L}_{n_alpha}x{n_beta}x{n_gamma}"
            T = cached_tables(key, lambda: {"D": self._dense_table()})["D"]
            wc = (self.w_beta.double() / (n_alpha * n_gamma))[None, :, None].expand(n_alpha, -1, n_gamma)
            self.register_buffer("D_grid", T.to(dtype), persistent=False)  # (so3_dim, cells)
            self.register_buffer("D_quad", (T * wc.reshape(1, -1)).T.contiguous().to(dtype), persistent=False)

    def _dense_table(self) -> dict:
        """``sqrt(2l+1) D^l_mn`` at every cell: (so3_dim, cells) float64, via the separable path."""
        f64 = SO3Fourier(self.L, self.n_alpha, self.n_beta, self.n_gamma, torch.float64, dense_limit=0)
        eye = torch.eye(so3_dim(self.L), dtype=torch.float64)
        return torch.cat([f64.to_grid(e).reshape(e.shape[0], -1) for e in eye.split(64)])

    def _pair(self, name: str, z: torch.Tensor, dtype: torch.dtype) -> None:
        self.register_buffer(name + "_r", z.real.to(dtype).contiguous(), persistent=False)
        self.register_buffer(name + "_i", z.imag.to(dtype).contiguous(), persistent=False)

    @property
    def size(self) -> int:
        """Number of grid cells ``n_alpha * n_beta * n_gamma``."""
        return self.n_alpha * self.n_beta * self.n_gamma

    def _pad(self, F: torch.Tensor) -> torch.Tensor:
        """(N, so3_dim) real -> (N, L+1, 2L+1, 2L+1) real, blocks centred."""
        F = F.to(self._real)
        P = 2 * self.L + 1
        out = F.new_zeros(F.shape[:-1] + ((self.L + 1) * P * P,))
        out = out.index_copy(-1, self._flat, F)
        return out.reshape(F.shape[:-1] + (self.L + 1, P, P))

    def _hat(self, F: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``V^T F^l conj(V)`` per l: (N, so3_dim) -> real, imag (N, L+1, P, P)."""
        X = self._pad(F)
        Xr = torch.einsum("lmk,Nlmn->Nlkn", self.V_r, X)
        Xi = torch.einsum("lmk,Nlmn->Nlkn", self.V_i, X)
        Hr = torch.einsum("Nlkn,lnq->Nlkq", Xr, self.V_r) + torch.einsum("Nlkn,lnq->Nlkq", Xi, self.V_i)
        Hi = torch.einsum("Nlkn,lnq->Nlkq", Xi, self.V_r) - torch.einsum("Nlkn,lnq->Nlkq", Xr, self.V_i)
        return Hr, Hi

    def spectral(self, F: torch.Tensor, beta_idx: slice | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-beta 2D Fourier coefficients ``c`` of ``F``: real, imag (N, n_b, 2L+1, 2L+1).

        Args:
            F: (N, so3_dim) coefficients (1).
            beta_idx: which beta rows (all by default).
        """
        Hr, Hi = self._hat(F)
        sl = slice(None) if beta_idx is None else beta_idx
        dr, di = self.dc_r[sl], self.dc_i[sl]
        # sum over l as broadcast products: a bmm batched over (k, q) with inner size L+1
        # is 50x slower on CPU BLAS
        cr = ci = 0
        for l in range(self.L + 1):
            hr, hi, a, b = Hr[:, None, l], Hi[:, None, l], dr[None, :, l], di[None, :, l]
            cr = cr + a * hr - b * hi
            ci = ci + a * hi + b * hr
        return cr, ci

    def to_grid(self, F: torch.Tensor, beta_idx: slice | None = None) -> torch.Tensor:
        """Evaluate (1) on the grid: (..., so3_dim) -> (..., n_alpha, n_b, n_gamma).

        ``beta_idx`` (a slice) evaluates only those beta rows (chunked evaluation).
        """
        lead = F.shape[:-1]
        if self.dense:
            f = (F.reshape(-1, F.shape[-1]).to(self._real) @ self.D_grid)
            f = f.reshape((-1, self.n_alpha, self.n_beta, self.n_gamma))
            f = f if beta_idx is None else f[:, :, beta_idx]
            return f.reshape(lead + f.shape[1:])
        cr, ci = self.spectral(F.reshape(-1, F.shape[-1]), beta_idx)  # (N, nb, P, P)
        Ar = torch.einsum("ak,Njkq->Najq", self.Ea_r, cr) - torch.einsum("ak,Njkq->Najq", self.Ea_i, ci)
        Ai = torch.einsum("ak,Njkq->Najq", self.Ea_r, ci) + torch.einsum("ak,Njkq->Najq", self.Ea_i, cr)
        f = torch.einsum("Najq,gq->Najg", Ar, self.Eg_r) - torch.einsum("Najq,gq->Najg", Ai, self.Eg_i)
        return f.reshape(lead + f.shape[1:])

    def from_grid(self, f: torch.Tensor) -> torch.Tensor:
        """Quadrature: (..., n_alpha, n_beta, n_gamma) values -> (..., so3_dim) coefficients.

        ``F_i = sum_g w(g) f(g) sqrt(2l+1) D^l_{mn}(g)`` with the DH weights (Haar measure).
        """
        lead = f.shape[:-3]
        if self.dense:
            out = f.reshape(-1, self.size).to(self._real) @ self.D_quad
            return out.reshape(lead + out.shape[-1:])
        f = f.reshape((-1,) + f.shape[-3:]).to(self._real)
        Yr = torch.einsum("Najg,gq->Najq", f, self.Eg_r)
        Yi = torch.einsum("Najg,gq->Najq", f, self.Eg_i)
        hr = torch.einsum("ak,Najq->Njkq", self.Ea_r, Yr) - torch.einsum("ak,Najq->Njkq", self.Ea_i, Yi)
        hi = torch.einsum("ak,Najq->Njkq", self.Ea_r, Yi) + torch.einsum("ak,Najq->Njkq", self.Ea_i, Yr)
        grs, gis = [], []
        for l in range(self.L + 1):
            a, b = self.dcw_r[None, :, l], self.dcw_i[None, :, l]  # (1, nb, P, P)
            grs.append((a * hr - b * hi).sum(1))
            gis.append((a * hi + b * hr).sum(1))
        gr, gi = torch.stack(grs, 1), torch.stack(gis, 1)
        Zr = torch.einsum("lmk,Nlkq->Nlmq", self.V_r, gr) - torch.einsum("lmk,Nlkq->Nlmq", self.V_i, gi)
        Zi = torch.einsum("lmk,Nlkq->Nlmq", self.V_r, gi) + torch.einsum("lmk,Nlkq->Nlmq", self.V_i, gr)
        Fp = torch.einsum("Nlmq,lnq->Nlmn", Zr, self.V_r) + torch.einsum("Nlmq,lnq->Nlmn", Zi, self.V_i)
        out = Fp.flatten(-3).index_select(-1, self._flat)
        return out.reshape(lead + out.shape[-1:])

    def at_cells(self, F: torch.Tensor, a: torch.Tensor, j: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """Values of (1) at one grid cell per sample: F (B, so3_dim), a/j/c (B,) long -> (B,)."""
        Hr, Hi = self._hat(F)  # (B, L+1, P, P)
        dr, di = self.dc_r[j], self.dc_i[j]
        cr = (dr * Hr - di * Hi).sum(1)
        ci = (dr * Hi + di * Hr).sum(1)  # (B, P, P)
        ar, ai, gr, gi = self.Ea_r[a], self.Ea_i[a], self.Eg_r[c], self.Eg_i[c]
        Ar = torch.einsum("bk,bkq->bq", ar, cr) - torch.einsum("bk,bkq->bq", ai, ci)
        Ai = torch.einsum("bk,bkq->bq", ar, ci) + torch.einsum("bk,bkq->bq", ai, cr)
        return (Ar * gr - Ai * gi).sum(-1)
