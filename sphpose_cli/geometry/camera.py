"""Pinhole camera in OpenCV/BOP conventions (docs/conventions.md).

Image axes: u to the right (column), v down (row); the centre of pixel (row r, col c) is at
(u, v) = (c, r): integer coordinates at pixel centres. Camera frame: x right, y down, z forward.
"""

from __future__ import annotations

import numpy as np


def K_from_params(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """Intrinsics matrix K (3, 3) float64 from focal lengths and principal point, pixels."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def transform_points(pts: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Rigid transform of row points: ``x' = R @ x + t``, i.e. ``pts @ R.T + t``.

    Args:
        pts: (N, 3) points. R: (3, 3); t: (3,), same unit as ``pts`` (R and t are read as float64,
            so the result is float64 for float32 or float64 points).
    Returns:
        (N, 3) float64.
    """
    return pts @ np.asarray(R, dtype=np.float64).T + np.asarray(t, dtype=np.float64).reshape(1, 3)


def project(pts_c: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Project camera-frame points to pixels.

    Args:
        pts_c: (N, 3) camera frame, z > 0.
        K: (3, 3).
    Returns:
        uv: (N, 2) pixels, (u = column, v = row).
    """
    p = pts_c @ np.asarray(K).T
    return p[:, :2] / p[:, 2:3]


def backproject(uv: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Lift pixels with depth to camera-frame points.

    Args:
        uv: (N, 2) pixels (u, v); z: (N,) depth along the optical axis, metres.
        K: (3, 3).
    Returns:
        (N, 3) camera frame, metres.
    """
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    x = (uv[:, 0] - cx) / fx * z
    y = (uv[:, 1] - cy) / fy * z
    return np.stack([x, y, z], axis=1)


def depth_to_points(depth_m: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None):
    """Back-project a depth image.

    Args:
        depth_m: (H, W) metres, 0 where invalid.
        K: (3, 3).
        mask: optional (H, W) bool; only these pixels (and valid depth) are lifted.
    Returns:
        pts_c: (N, 3) metres camera frame; rc: (N, 2) int (row, col) of each point.
    """
    valid = depth_m > 0
    if mask is not None:
        valid &= mask.astype(bool)
    rows, cols = np.nonzero(valid)
    uv = np.stack([cols, rows], axis=1).astype(np.float64)
    pts = backproject(uv, depth_m[rows, cols].astype(np.float64), K)
    return pts, np.stack([rows, cols], axis=1)


def facing_camera(normals: np.ndarray, pts_m: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(M,) bool: the model points whose outward normal faces the camera under ``(R_m2c, t_m2c)``,
    ``n · (c − p) > 0`` with ``c = −Rᵀ t`` the camera centre in the model frame (no occlusion test).

    Args:
        normals: (M, 3) unit outward normals and pts_m: (M, 3) metres, both model frame;
        R: (3, 3); t: (3,) metres.
    """
    c = -np.asarray(R, np.float64).T @ np.asarray(t, np.float64)
    return np.einsum("ij,ij->i", np.asarray(normals, np.float64), c - np.asarray(pts_m, np.float64)) > 0
