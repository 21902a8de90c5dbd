"""In-plane rotation augmentation: the frame as a camera rolled about its optical axis (issue #13).

Rolling the camera by ``theta`` about its z axis moves every camera-frame point by
``Rz(theta)`` and leaves its depth ``z`` unchanged, so the new image is an affine warp of the old
one about the principal point: ``p' = c + F R2(theta) F^-1 (p - c)`` with ``F = diag(fx, fy)``,
``c = (cx, cy)`` and ``R2`` the 2-D rotation (u right, v down, as x and y of the camera). The
warp is exact for a pinhole camera (up to resampling); the poses become ``Rz R_m2c`` and
``Rz t_m2c``; depth values, K and visibility are unchanged, except that pixels leave and enter
the frame (entering ones are 0: no depth, background class, black).
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def roll_rotation(theta_rad: float) -> np.ndarray:
    """``Rz(theta)`` (3, 3) float64: the camera-frame rotation of a roll by ``theta`` radians
    (x towards y, i.e. clockwise on screen with v pointing down)."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def roll_affine(K: np.ndarray, theta_rad: float) -> np.ndarray:
    """The (2, 3) pixel map ``p -> p'`` of a roll by ``theta`` for intrinsics ``K`` (3, 3) pixels
    (OpenCV's forward ``warpAffine`` matrix)."""
    f = np.diag([K[0, 0], K[1, 1]])
    c = np.array([K[0, 2], K[1, 2]])
    A = f @ roll_rotation(theta_rad)[:2, :2] @ np.linalg.inv(f)
    return np.concatenate([A, (c - A @ c)[:, None]], axis=1)


def _warp(img: np.ndarray, M: np.ndarray, nearest: bool) -> np.ndarray:
    H, W = img.shape[:2]
    flag = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.warpAffine(img, M, (W, H), flags=flag, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def roll_frame(rgb: np.ndarray, depth_m: np.ndarray, label: np.ndarray, masks: list[np.ndarray],
               poses: list[tuple[np.ndarray, np.ndarray]], K: np.ndarray, theta_rad: float):
    """A frame and its ground truth seen by the camera rolled by ``theta_rad``.

    Args:
        rgb: (H, W, 3) float32; depth_m: (H, W) float32 metres (0 invalid); label: (H, W) int64
            class map; masks: (H, W) bool visible masks; poses: ``(R_m2c (3, 3), t_m2c (3,)
            metres)`` per mask; K: (3, 3) pixels.
    Returns:
        ``(rgb, depth_m, label, masks, poses)`` of the rolled frame, same shapes and dtypes
        (depth, labels and masks resampled nearest, rgb bilinear).
    """
    M = roll_affine(K, theta_rad)
    Rz = roll_rotation(theta_rad)
    rgb2 = _warp(np.ascontiguousarray(rgb, np.float32), M, False)
    depth2 = _warp(np.ascontiguousarray(depth_m, np.float32), M, True)
    # int32: warpAffine has no int64 path; class indices are small
    label2 = _warp(label.astype(np.int32), M, True).astype(label.dtype)
    masks2 = [_warp(m.astype(np.uint8), M, True).astype(bool) for m in masks]
    poses2 = [(Rz @ np.asarray(R, np.float64), Rz @ np.asarray(t, np.float64)) for R, t in poses]
    return rgb2, depth2, label2, masks2, poses2
