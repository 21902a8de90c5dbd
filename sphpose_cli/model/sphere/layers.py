"""S2 and SO(3) correlation layers and the grid nonlinearity (Cohen et al. 2018; paper §3.1).

Signals are band-limited coefficient vectors:

- on S2: (B, C, (L+1)^2) real spherical harmonics, e3nn ``component`` normalisation
  (orthonormal under the normalised area measure), ``f(x) = sum_l f^l . Y^l(x)``;
  rotating the signal, ``f(Q^-1 x)``, maps ``f^l -> D^l(Q) f^l``.
- on SO(3): (B, C, so3_dim(L)) in the layout of :mod:`.fourier`; left translation
  ``f(Q^-1 g)`` maps ``F^l -> D^l(Q) F^l``.

Correlations act on the *right* index only, so they commute with that left action (paper
eq. 6: ``[psi * O_Q f](R) = [O_Q [psi * f]](R)``):

- S2 (paper eq. 4): ``out^l[o]_{mn} = sum_i f^l[i]_m kappa^l[i, o]_n``
- SO(3) (paper eq. 5): ``out^l[o] = sum_i F^l[i] @ K^l[i, o]``

Kernels are localised like s2cnn's: learnable weights at points near the identity, turned into
coefficients with float64-built spherical harmonics / Wigner matrices.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from sphpose_cli.model.sphere.fourier import SO3Fourier, float64_default, s2_dim, so3_dim


def s2_sh(L: int, xyz: torch.Tensor) -> torch.Tensor:
    """Real spherical harmonics (N, (L+1)^2) float64 at unit vectors xyz (N, 3), sphere frame."""
    from e3nn import o3

    irreps = o3.Irreps([(1, (l, 1)) for l in range(L + 1)])
    return o3.spherical_harmonics(irreps, xyz.to(torch.float64), normalize=True,
                                  normalization="component")


def s2_angles_to_xyz(alpha: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """e3nn sphere angles -> unit vectors (..., 3): ``(sin b sin a, cos b, sin b cos a)``."""
    alpha, beta = torch.broadcast_tensors(alpha, beta)
    return torch.stack([beta.sin() * alpha.sin(), beta.cos(), beta.sin() * alpha.cos()], dim=-1)


def dh_s2_grid(b: int, dtype=torch.float64) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Driscoll-Healy grid of bandwidth ``b``: 2b betas x 2b alphas.

    Returns:
        xyz (2b, 2b, 3) unit vectors (sphere frame, [beta, alpha] order), weights (2b, 2b) of the
        normalised area measure (sum 1; exact for band limit < b), beta (2b,) radians.
    """
    from e3nn.o3._s2grid import _quadrature_weights

    beta = (torch.arange(2 * b, dtype=dtype) + 0.5) * math.pi / (2 * b)
    alpha = torch.arange(2 * b, dtype=dtype) * math.pi / b
    w = _quadrature_weights(b, dtype=dtype) * (2 * b) ** 2 / (2 * b)
    xyz = s2_angles_to_xyz(alpha[None, :], beta[:, None])
    return xyz, w[:, None].expand(2 * b, 2 * b).contiguous(), beta


def s2_near_identity_grid(max_beta: float = math.pi / 8, n_alpha: int = 8, n_beta: int = 3) -> torch.Tensor:
    """Kernel support around the pole +y: unit vectors (n_alpha * n_beta, 3) (s2cnn's layout)."""
    beta = torch.arange(1, n_beta + 1, dtype=torch.float64) * max_beta / n_beta
    alpha = torch.arange(n_alpha, dtype=torch.float64) * 2 * math.pi / n_alpha
    return s2_angles_to_xyz(alpha[None, :], beta[:, None]).reshape(-1, 3)


def so3_near_identity_flat_wigner(L: int, max_beta: float = math.pi / 8, n_alpha: int = 8,
                                  n_beta: int = 3) -> torch.Tensor:
    """``sqrt(2l+1) D^l(g_k)`` flattened, (n_k, so3_dim) float64, at rotations near identity.

    ``g_k = Ry(a) Rx(b) Ry(-a + c)``: tilts up to ``max_beta`` in every direction, any twist
    (s2cnn's ``so3_near_identity_grid``).
    """
    from e3nn.o3 import wigner_D

    a = torch.arange(n_alpha, dtype=torch.float64) * 2 * math.pi / n_alpha
    b = torch.arange(1, n_beta + 1, dtype=torch.float64) * max_beta / n_beta
    c = torch.arange(n_alpha, dtype=torch.float64) * 2 * math.pi / n_alpha
    A, Bt, Cg = torch.meshgrid(a, b, c, indexing="ij")
    A, Bt, Cg = A.reshape(-1), Bt.reshape(-1), (Cg - A).reshape(-1)
    with float64_default():
        return torch.cat([math.sqrt(2 * l + 1) * wigner_D(l, A, Bt, Cg).flatten(-2) for l in range(L + 1)], -1)


class _GridKernel(nn.Module):
    """A correlation kernel given by its values at n_k points near the identity.

    ``basis`` (n_k, n) holds the harmonics (S2) or flattened Wigner-D (SO(3)) at those points;
    the kernel's coefficients are ``weight @ basis / sqrt(n_k c_in)``, (c_in, c_out, n).
    """

    def __init__(self, c_in: int, c_out: int, L: int, basis: torch.Tensor):
        super().__init__()
        self.L, self.c_in, self.c_out = L, c_in, c_out
        self.register_buffer("basis", basis.float(), persistent=False)
        self.weight = nn.Parameter(torch.randn(c_in, c_out, basis.shape[0]))

    def kernel(self) -> torch.Tensor:
        """Kernel coefficients (c_in, c_out, n)."""
        return torch.einsum("iok,kn->ion", self.weight, self.basis) / math.sqrt(self.basis.shape[0] * self.c_in)


class S2Conv(_GridKernel):
    """S2 -> SO(3) correlation: (B, c_in, (L+1)^2) -> (B, c_out, so3_dim(L))."""

    def __init__(self, c_in: int, c_out: int, L: int):
        super().__init__(c_in, c_out, L, s2_sh(L, s2_near_identity_grid()))  # (n_k, (L+1)^2)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        kap = self.kernel()
        out = []
        for l in range(self.L + 1):
            s = slice(l * l, (l + 1) ** 2)
            o = torch.einsum("bim,ion->bomn", f[..., s], kap[..., s])
            out.append(o.reshape(o.shape[0], self.c_out, -1))
        return torch.cat(out, dim=-1)


class SO3Conv(_GridKernel):
    """SO(3) -> SO(3) correlation: (B, c_in, so3_dim(L)) -> (B, c_out, so3_dim(L))."""

    def __init__(self, c_in: int, c_out: int, L: int):
        super().__init__(c_in, c_out, L, so3_near_identity_flat_wigner(L))  # (n_k, so3_dim)

    def forward(self, F: torch.Tensor) -> torch.Tensor:
        K = self.kernel()
        out, i0 = [], 0
        for l in range(self.L + 1):
            d = 2 * l + 1
            s = slice(i0, i0 + d * d)
            i0 += d * d
            Fl = F[..., s].reshape(F.shape[0], self.c_in, d, d)
            Kl = K[..., s].reshape(self.c_in, self.c_out, d, d)
            o = torch.einsum("bimk,iokn->bomn", Fl, Kl) / math.sqrt(d)
            out.append(o.reshape(F.shape[0], self.c_out, d * d))
        return torch.cat(out, dim=-1)


def activation(name: str):
    """Pointwise nonlinearity by name and the factor that gives it a unit second moment under a
    standard normal input (e3nn's ``normalize2mom``; 1 for the identity): ``(f, cst)``."""
    from e3nn.math import normalize2mom

    fns = {"relu": torch.relu, "softplus": nn.functional.softplus, "square": torch.square,
           "identity": lambda x: x}
    if name not in fns:
        raise ValueError(f"unknown activation {name!r}; expected one of {sorted(fns)}")
    return (fns[name], 1.0) if name == "identity" else (fns[name], float(normalize2mom(fns[name]).cst))


class SO3Act(nn.Module):
    """Nonlinearity on a (n x n x n) SO(3) grid, brought back to the band-limited coefficients.

    Exactly equivariant for rotations that permute the grid (about y by multiples of
    ``2 pi / n``) and for polynomial activations on a fine enough grid; approximately otherwise.
    Args:
        L: bandwidth; n: grid size per Euler angle (``>= 2L + 2`` for an exact linear round trip);
        n_beta: the grid's size in beta (None: ``n``; ``>= 2L + 2`` too).
    """

    def __init__(self, L: int, n: int, act: str = "relu", n_beta: int | None = None):
        super().__init__()
        self.grid = SO3Fourier(L, n, n_beta or n, n)
        # the second-moment factor multiplies the coefficients (``from_grid`` is linear), not the
        # grid's B C n^3 values, forward and backward
        self.f, self.cst = activation(act)

    def forward(self, F: torch.Tensor, return_grid: bool = False):
        """(B, C, so3_dim) -> (B, C, so3_dim) [, grid values (B, C, n, n_beta, n) after the act]."""
        g = self.f(self.grid.to_grid(F))
        out = self.grid.from_grid(g) * self.cst
        return (out, g * self.cst) if return_grid else out


class SO3Norm(nn.Module):
    """Equivariant batch normalisation of SO(3) signals (ours; rotated-MNIST ``sphere_norm``).

    Each channel is divided by the batch root-mean-square of its coefficients — by Parseval the
    RMS of the function over SO(3) — times a learnable gain, and a learnable bias is added to
    the ``l = 0`` coefficient (the constant function). Both commute with left translation
    (``F^l -> D^l(Q) F^l`` is norm-preserving and ``D^0 = 1``), so the layer is exactly
    equivariant. Without it the grid ReLU thresholds every signal at 0 whatever its amplitude
    (digits differ in ink), and the correlation layers learn several times slower.

    Args:
        channels: C. bias: learn the ``l = 0`` offset (before a nonlinearity).
        momentum: of the running RMS used in eval mode.
    forward: (B, C, so3_dim(L)) -> (B, C, so3_dim(L)).
    """

    def __init__(self, channels: int, bias: bool = True, momentum: float = 0.1):
        super().__init__()
        self.gain = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels)) if bias else None
        self.momentum = momentum
        self.register_buffer("running_rms", torch.ones(channels))

    def forward(self, F: torch.Tensor) -> torch.Tensor:
        if self.training:
            # + 1e-8 under the root: an all-zero channel (dead kernel) would give 0/0.
            rms = F.pow(2).mean(dim=(0, 2)).add(1e-8).sqrt()
            with torch.no_grad():
                self.running_rms.lerp_(rms.detach(), self.momentum)
        else:
            rms = self.running_rms
        F = F * (self.gain / rms)[None, :, None]
        if self.bias is None:
            return F
        return torch.cat([F[..., :1] + self.bias[None, :, None], F[..., 1:]], dim=-1)


def _wigner_blocks(L: int, R: torch.Tensor) -> list[torch.Tensor]:
    from e3nn import o3

    with float64_default():
        a, b, c = o3.matrix_to_angles(R.to(torch.float64))
        return [o3.wigner_D(l, a, b, c) for l in range(L + 1)]


def rotate_s2(f: torch.Tensor, R: torch.Tensor, L: int) -> torch.Tensor:
    """Coefficients of the rotated S2 signal ``f(R^-1 x)``: ``f^l -> D^l(R) f^l``.

    f: (..., (L+1)^2); R: (3, 3) rotation in the sphere frame.
    """
    blocks = _wigner_blocks(L, R)
    out = [f[..., l * l:(l + 1) ** 2] @ blocks[l].to(f).T for l in range(L + 1)]
    return torch.cat(out, dim=-1)


def rotate_so3(F: torch.Tensor, R: torch.Tensor, L: int) -> torch.Tensor:
    """Coefficients of the left-translated SO(3) signal ``f(R^-1 g)``: ``F^l -> D^l(R) F^l``.

    F: (..., so3_dim(L)); R: (3, 3) rotation in the sphere frame.
    """
    blocks, out, i0 = _wigner_blocks(L, R), [], 0
    for l in range(L + 1):
        d = 2 * l + 1
        Fl = F[..., i0:i0 + d * d].reshape(F.shape[:-1] + (d, d))
        out.append((blocks[l].to(F) @ Fl).flatten(-2))
        i0 += d * d
    return torch.cat(out, dim=-1)


def check_dims(x: torch.Tensor, C: int, dim: int, what: str) -> None:
    """Shape guard: raise ValueError naming expected (B, C, dim) vs actual."""
    if x.dim() != 3 or x.shape[1] != C or x.shape[2] != dim:
        raise ValueError(f"{what}: expected (B, {C}, {dim}), got {tuple(x.shape)}")


__all__ = ["S2Conv", "SO3Conv", "SO3Act", "SO3Norm", "s2_sh", "dh_s2_grid", "s2_dim", "so3_dim", "check_dims",
           "rotate_s2", "rotate_so3"]
