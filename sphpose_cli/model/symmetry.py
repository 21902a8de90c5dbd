"""Symmetry-aware training targets: the object's symmetry group, a canonical member of a pose's
orbit, and the orbit itself (``loss.sym_target``; issue #13 item 3).

A symmetry ``S = (R_s, t_s)`` maps the model onto itself: ``x ↦ R_s x + t_s`` (model frame, t in
metres). Poses ``(R, t)`` and ``(R R_s, R t_s + t)`` then render the same image, because
``R (R_s x + t_s) + t`` runs over the same surface as ``R x + t``. The *orbit* of a pose is the
set of all such poses. The group, as in BOP's ``misc.get_symmetry_transformations`` but with the
identity kept: ``{Rot(a_c, φ) D_j}`` over the discrete members ``D_j = (R_j, t_j)`` (identity
first, then ``symmetries_discrete``) and, per continuous symmetry ``(a_c, o_c)`` (axis, offset),
the rotations ``Rot(a_c, φ)`` about the line ``o_c + s a_c``, whose transform is
``x ↦ Rot (x − o_c) + o_c``; composed ``R_k = Rot R_j``, ``t_k = Rot t_j + o_c − Rot o_c``.

Canonical member (:func:`canonical_transforms`): of the pose's orbit, the member whose
*allocentric* rotation ``A R_k`` (``A = R_rayᵀ R_gt``) is closest to the identity, i.e.
``k* = argmax_k tr(A R_k)`` (geodesic angle ``acos((tr − 1)/2)`` decreases with the trace). Every
pose of one orbit has the same canonical pose, so the classifier and the keypoint head get one
target per image. For a continuous symmetry the maximum over φ is exact (no discretisation):
with ``M = R_j A``, ``tr(A Rot(a, φ) R_j) = tr(M Rot(a, φ)) = aᵀMa + cos φ (tr M − aᵀMa)
+ sin φ tr(M [a]×)`` (Rodrigues), maximal at ``φ* = atan2(tr(M [a]×), tr M − aᵀMa)`` with value
``aᵀMa + sqrt((tr M − aᵀMa)² + tr(M [a]×)²)``.

Orbit (:func:`group_members`): for the loss over all of the orbit's cells, a continuous symmetry
is discretised to ``steps`` rotations ``Rot(a, 2π i / steps)``, i = 0..steps−1, applied to the
canonical pose, so equivalent GT poses give the same member set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch


def _skew(a: torch.Tensor) -> torch.Tensor:
    """``[a]×`` (..., 3, 3) of vectors a (..., 3): ``[a]× v = a × v``."""
    z = torch.zeros_like(a[..., 0])
    return torch.stack([torch.stack([z, -a[..., 2], a[..., 1]], -1),
                        torch.stack([a[..., 2], z, -a[..., 0]], -1),
                        torch.stack([-a[..., 1], a[..., 0], z], -1)], -2)


def axis_rotation(axis: torch.Tensor, phi: torch.Tensor) -> torch.Tensor:
    """Rodrigues: ``Rot(a, φ) = cos φ I + sin φ [a]× + (1 − cos φ) a aᵀ``.

    Args:
        axis: (..., 3) unit axes; phi: (...) radians (broadcast against axis[..., 0]).
    Returns:
        (..., 3, 3) rotation matrices, dtype of ``axis``.
    """
    phi = torch.as_tensor(phi, dtype=axis.dtype)
    a = axis.expand(phi.shape + (3,)) if axis.dim() == 1 else axis
    c, s = torch.cos(phi)[..., None, None], torch.sin(phi)[..., None, None]
    eye = torch.eye(3, dtype=axis.dtype).expand(a.shape[:-1] + (3, 3))
    return c * eye + s * _skew(a) + (1 - c) * a[..., :, None] * a[..., None, :]


@dataclass
class SymmetryGroup:
    """One object's symmetries, float64 tensors, model frame, metres.

    disc_R: (D, 3, 3), disc_t: (D, 3): the discrete members, identity first (D ≥ 1).
    axes: (C, 3) unit axes and offsets: (C, 3) metres of the continuous symmetries (C may be 0).
    """

    disc_R: torch.Tensor
    disc_t: torch.Tensor
    axes: torch.Tensor
    offsets: torch.Tensor

    @classmethod
    def from_bop(cls, discrete: np.ndarray, continuous: list[dict]) -> "SymmetryGroup":
        """From :meth:`DatasetMeta.symmetries`: (S, 4, 4) transforms (t metres, identity not
        listed) and [{"axis" (3,), "offset" (3,) metres}]."""
        S = torch.as_tensor(np.asarray(discrete, np.float64).reshape(-1, 4, 4))
        eye = torch.eye(3, dtype=torch.float64)
        R = torch.cat([eye[None], S[:, :3, :3]])
        t = torch.cat([torch.zeros(1, 3, dtype=torch.float64), S[:, :3, 3]])
        ax = torch.as_tensor(np.array([c["axis"] for c in continuous], np.float64).reshape(-1, 3))
        off = torch.as_tensor(np.array([c["offset"] for c in continuous], np.float64).reshape(-1, 3))
        return cls(R, t, ax / ax.norm(dim=1, keepdim=True).clamp_min(1e-12), off)

    @property
    def trivial(self) -> bool:
        """No symmetry: the only member is the identity."""
        return self.disc_R.shape[0] == 1 and self.axes.shape[0] == 0

    def _continuous(self, c: int, Rot: torch.Tensor, j: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Members ``Rot(a_c, φ) D_j``: Rot (..., 3, 3), j (...) long -> R (..., 3, 3), t (..., 3)."""
        o = self.offsets[c]
        R = Rot @ self.disc_R[j]
        t = (Rot @ self.disc_t[j][..., None])[..., 0] + o - (Rot @ o[:, None])[..., 0]
        return R, t


def group_members(g: SymmetryGroup, steps: int) -> tuple[torch.Tensor, torch.Tensor]:
    """All members with continuous symmetries discretised to ``steps`` angles, identity first.

    Members: the discrete ones (C = 0), else for each continuous symmetry c and discrete member j
    ``Rot(a_c, 2π i / steps) D_j``, i = 0..steps−1 (the i = 0 members listed once, for c = 0).
    Returns:
        R (M, 3, 3), t (M, 3) float64, metres; M = D, or D + C · D · (steps − 1).
    """
    if g.axes.shape[0] == 0:
        return g.disc_R.clone(), g.disc_t.clone()
    Rs, ts = [], []
    D = g.disc_R.shape[0]
    for c in range(g.axes.shape[0]):
        i0 = 0 if c == 0 else 1
        phi = torch.arange(i0, steps, dtype=torch.float64) * (2 * math.pi / steps)
        Rot = axis_rotation(g.axes[c], phi)                                  # (n, 3, 3)
        jj = torch.arange(D).repeat_interleave(len(phi))                     # j-major
        R, t = g._continuous(c, Rot.repeat(D, 1, 1), jj)
        Rs.append(R)
        ts.append(t)
    return torch.cat(Rs), torch.cat(ts)


def canonical_transforms(A: torch.Tensor, g: SymmetryGroup) -> tuple[torch.Tensor, torch.Tensor]:
    """The group member ``k* = argmax_k tr(A R_k)`` for each allocentric rotation (module doc).

    Args:
        A: (B, 3, 3) float64 allocentric GT rotations ``R_rayᵀ R_gt``.
        g: the object's group.
    Returns:
        R_k (B, 3, 3), t_k (B, 3) float64 (metres): the canonical pose is
        ``(R_gt R_k, R_gt t_k + t_gt)`` and its allocentric rotation ``A R_k``.
    """
    B, D = A.shape[0], g.disc_R.shape[0]
    M = g.disc_R[None] @ A[:, None]                                          # (B, D, 3, 3): R_j A
    trM = M.diagonal(dim1=-2, dim2=-1).sum(-1)                               # (B, D)
    if g.axes.shape[0] == 0:
        j = trM.argmax(dim=1)
        return g.disc_R[j], g.disc_t[j]
    best_s = torch.full((B,), -math.inf, dtype=A.dtype)
    best_R = torch.zeros(B, 3, 3, dtype=A.dtype)
    best_t = torch.zeros(B, 3, dtype=A.dtype)
    for c in range(g.axes.shape[0]):
        a = g.axes[c]
        aMa = torch.einsum("i,bdij,j->bd", a, M, a)
        p = trM - aMa
        q = (M @ _skew(a)).diagonal(dim1=-2, dim2=-1).sum(-1)                # tr(M [a]×)
        score = aMa + torch.sqrt(p * p + q * q)                              # (B, D)
        s, j = score.max(dim=1)
        phi = torch.atan2(q.gather(1, j[:, None])[:, 0], p.gather(1, j[:, None])[:, 0])
        R, t = g._continuous(c, axis_rotation(a, phi), j)
        better = s > best_s
        best_s = torch.where(better, s, best_s)
        best_R = torch.where(better[:, None, None], R, best_R)
        best_t = torch.where(better[:, None], t, best_t)
    return best_R, best_t


def symmetric_targets(R_ray: torch.Tensor, R_gt: torch.Tensor, t_gt: torch.Tensor, cls_idx: torch.Tensor,
                      groups: list[SymmetryGroup], members: list | None = None
                      ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Canonical GT poses of N objects and, with ``members``, their allocentric orbits.

    Args:
        R_ray: (N, 3, 3) viewing-ray rotations; R_gt: (N, 3, 3) ``R_m2c``; t_gt: (N, 3) metres.
        cls_idx: (N,) long, 0-based index into ``groups`` (class − 1).
        groups: per class, its :class:`SymmetryGroup`.
        members: per class, :func:`group_members` ``(R (M_c, 3, 3), t)``, or None (no orbit).
    Returns:
        R_can (N, 3, 3), t_can (N, 3) in the dtype of R_gt (objects without symmetry: R_gt, t_gt
        unchanged) and, with ``members``, the orbit's allocentric rotations
        ``R_rayᵀ R_can R_m`` (N, M_max, 3, 3), shorter orbits padded with their first member
        (the canonical one; a repeated member adds no cell and no distance), else None.
    """
    dt = R_gt.dtype
    R64, t64, ray64 = R_gt.detach().double().cpu(), t_gt.detach().double().cpu(), R_ray.detach().double().cpu()
    R_can, t_can = R64.clone(), t64.clone()
    ci = cls_idx.cpu()
    changed = False
    for c in torch.unique(ci).tolist():
        if groups[c].trivial:
            continue
        sel = (ci == c).nonzero().flatten()
        Rk, tk = canonical_transforms(ray64[sel].transpose(1, 2) @ R64[sel], groups[c])
        R_can[sel] = R64[sel] @ Rk
        t_can[sel] = (R64[sel] @ tk[..., None])[..., 0] + t64[sel]
        changed = True
    orbit = None
    if members is not None:
        allo = ray64.transpose(1, 2) @ R_can                                 # (N, 3, 3)
        n_max = max(members[c][0].shape[0] for c in ci.tolist())
        rows = []
        for n, c in enumerate(ci.tolist()):
            Rm = members[c][0]
            Rm = torch.cat([Rm, Rm[:1].expand(n_max - Rm.shape[0], 3, 3)])
            rows.append(allo[n] @ Rm)
        orbit = torch.stack(rows).to(R_gt.device, dt)
    if not changed:
        return R_gt, t_gt, orbit
    return R_can.to(R_gt.device, dt), t_can.to(R_gt.device, dt), orbit


def symmetric_angle(R_pred: torch.Tensor, R_gt: torch.Tensor, g: SymmetryGroup) -> torch.Tensor:
    """Symmetry-aware geodesic error ``min_k angle(R_pred, R_gt R_k)`` (radians), exact over a
    continuous group: with ``A = R_predᵀ R_gt``, ``max_k tr(A R_k)`` is
    :func:`canonical_transforms`' maximum, and ``angle = acos((tr − 1) / 2)``.

    Two or more non-parallel continuous axes (a sphere) make every rotation equivalent: 0.

    Args:
        R_pred, R_gt: (B, 3, 3) rotations (the same frame). g: the object's group.
    Returns:
        (B,) float64 radians.
    """
    if g.axes.shape[0] > 1 and bool(((g.axes @ g.axes[0]).abs() < 1 - 1e-6).any()):
        return torch.zeros(R_pred.shape[0], dtype=torch.float64)
    A = R_pred.detach().double().cpu().transpose(1, 2) @ R_gt.detach().double().cpu()
    Rk, _ = canonical_transforms(A, g)
    tr = (A @ Rk).diagonal(dim1=-2, dim2=-1).sum(-1)
    return torch.acos(((tr - 1) / 2).clamp(-1.0, 1.0))
