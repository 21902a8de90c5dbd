"""Rotations in sphpose's conventions (docs/conventions.md).

- Column vectors: ``x_c = R_m2c @ x_m + t_m2c``.
- Quaternions are ``(w, x, y, z)``, scalar first (the YCB toolbox, DenseFusion, PoseCNN files).
  SciPy's ``Rotation.from_quat`` takes ``(x, y, z, w)``: :func:`quat_wxyz_to_R` reorders once here.
- Leading ``(...)`` dimensions broadcast.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def quat_wxyz_to_R(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) ``(w, x, y, z)`` to rotation matrices.

    Args:
        q: (..., 4) float, scalar first; normalised here. A zero quaternion raises ValueError.
    Returns:
        R: (..., 3, 3) float64 rotation matrices.
    """
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ValueError("zero quaternion")
    q = q / norm
    xyzw = np.concatenate([q[..., 1:], q[..., :1]], axis=-1)
    flat = xyzw.reshape(-1, 4)
    return Rotation.from_quat(flat).as_matrix().reshape(q.shape[:-1] + (3, 3))


def R_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Rotation matrices to unit quaternions ``(w, x, y, z)`` with ``w >= 0``.

    Args:
        R: (..., 3, 3) rotation matrices.
    Returns:
        q: (..., 4) float64, scalar first.
    """
    R = np.asarray(R, dtype=np.float64)
    xyzw = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=-1)
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(R.shape[:-2] + (4,))


def rotation_error(R: np.ndarray) -> float:
    """Largest deviation of ``R`` (3, 3) from a proper rotation: max(|R Rᵀ − I|, |det R − 1|)."""
    R = np.asarray(R, dtype=np.float64)
    ortho = np.abs(R @ R.T - np.eye(3)).max()
    return float(max(ortho, abs(np.linalg.det(R) - 1.0)))


def is_rotation(R: np.ndarray, tol: float = 1e-3) -> bool:
    """True when ``R`` (3, 3) is orthonormal with det +1 within ``tol`` (absolute, per entry)."""
    R = np.asarray(R)
    return R.shape == (3, 3) and bool(np.all(np.isfinite(R))) and rotation_error(R) <= tol


def project_to_SO3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation to ``M`` (..., 3, 3) in Frobenius norm (SVD with the reflection fix)."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=np.float64))
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones(U.shape[:-1])
    D[..., -1] = d
    return (U * D[..., None, :]) @ Vt


def angle_between(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Geodesic angle between rotations, radians: ``acos((tr(R_a R_bᵀ) − 1) / 2)``.

    Args:
        R_a, R_b: (..., 3, 3).
    Returns:
        (...) radians in [0, π]. The cosine is clipped to [-1, 1] (round-off past ±1).
    """
    tr = np.einsum("...ij,...ij->...", R_a, R_b)
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


def random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` rotations uniform on SO(3) (Haar), (n, 3, 3) float64."""
    return Rotation.random(n, random_state=rng).as_matrix()


def rotation_about(axis: str, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about the x, y or z axis."""
    c, s = np.cos(angle), np.sin(angle)
    a, b = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]  # cyclic pairs: right-handed
    R = np.eye(3)
    R[a, a], R[a, b], R[b, a], R[b, b] = c, -s, s, c
    return R


def axis_aligned_rotations() -> list[np.ndarray]:
    """The 24 rotations that permute the coordinate axes (signed permutations, det +1), identity
    first."""
    import itertools

    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            R = np.zeros((3, 3))
            for r, (c, s) in enumerate(zip(perm, signs)):
                R[r, c] = s
            if np.linalg.det(R) > 0:
                out.append(R)
    return out
