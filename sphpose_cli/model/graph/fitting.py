"""Pose from keypoints (paper §4.1) and optional ICP refinement.

- With depth: least-squares rigid fit (Kabsch/Umeyama without scale, with the reflection fix)
  of the model keypoints onto the voted camera-frame keypoints; robust variant: the best of all
  3-point fits by inlier count (a threshold in metres), then the refit on its inliers.
- Without depth: PnP with RANSAC (OpenCV EPnP) on the voted keypoints projected with K, then a
  Levenberg–Marquardt refit on the inliers.
- ICP point-to-point: numpy + ``cKDTree`` in the core; Open3D's when ``import open3d`` works
  (extra ``sphpose_cli[open3d]``).
"""

from __future__ import annotations

import functools

from itertools import combinations

import numpy as np
from scipy.spatial import cKDTree

from sphpose_cli.errors import SphposeError
from sphpose_cli.geometry.camera import project

_MAX_TRIPLES = 300


def kabsch(src: np.ndarray, dst: np.ndarray,
           weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid transform ``dst ≈ R @ src + t`` (Umeyama 1991 without scale).

    Args:
        src: (N, 3), dst: (N, 3), N ≥ 3 non-collinear; same unit.
        weights: optional (N,) non-negative.
    Returns:
        R (3, 3) proper rotation (det +1: the reflection fix), t (3,).
    """
    src = np.asarray(src, np.float64)
    dst = np.asarray(dst, np.float64)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, np.float64)
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    H = ((src - cs) * w[:, None]).T @ (dst - cd)                 # (3, 3) cross-covariance
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cd - R @ cs


def fit_pose(kp_model: np.ndarray, kp_cam: np.ndarray,
             inlier_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rigid pose from model keypoints to camera-frame keypoints.

    Args:
        kp_model: (K+1, 3) metres, model frame.
        kp_cam: (K+1, 3) metres, camera frame (voted).
        inlier_m: None: plain least squares on all keypoints. Else: every 3-keypoint fit (up to
            300 triples) is scored by the count of keypoints with residual < inlier_m (ties:
            smaller summed residual), and the best one's inliers are refitted.
    Returns:
        R_m2c (3, 3), t_m2c (3,) metres.
    """
    kp_model = np.asarray(kp_model, np.float64)
    kp_cam = np.asarray(kp_cam, np.float64)
    if kp_model.shape != kp_cam.shape or kp_model.shape[0] < 3:
        raise SphposeError(f"fit_pose needs matching (N≥3, 3) keypoints, got {kp_model.shape} "
                           f"and {kp_cam.shape}")
    R, t = kabsch(kp_model, kp_cam)
    if inlier_m is None:
        return R, t
    best, best_key = None, None
    triples = list(combinations(range(len(kp_model)), 3))[:_MAX_TRIPLES]
    for tri in triples:
        Ri, ti = kabsch(kp_model[list(tri)], kp_cam[list(tri)])
        res = np.linalg.norm(kp_model @ Ri.T + ti - kp_cam, axis=1)
        inl = res < inlier_m
        key = (inl.sum(), -res[inl].sum())
        if best_key is None or key > best_key:
            best, best_key = inl, key
    if best.sum() < 3:
        return R, t
    return kabsch(kp_model[best], kp_cam[best])


def fit_pose_pnp(kp_model: np.ndarray, kp_uv: np.ndarray, K: np.ndarray,
                 reproj_px: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Pose from 2D keypoints by EPnP + RANSAC (OpenCV), refined by LM on the inliers.

    Args:
        kp_model: (N, 3) metres, model frame, N ≥ 4 (9 keypoints in practice).
        kp_uv: (N, 2) pixels (u, v) of the same keypoints (voted keypoints projected with K).
        K: (3, 3) intrinsics; no distortion.
        reproj_px: RANSAC inlier threshold, pixels.
    Returns:
        R_m2c (3, 3), t_m2c (3,) metres.
    Raises:
        SphposeError: if OpenCV finds no pose.
    """
    import cv2

    obj = np.ascontiguousarray(kp_model, dtype=np.float64).reshape(-1, 1, 3)
    img = np.ascontiguousarray(kp_uv, dtype=np.float64).reshape(-1, 1, 2)
    Kd = np.asarray(K, dtype=np.float64)
    ok, rvec, tvec, inl = cv2.solvePnPRansac(obj, img, Kd, None, reprojectionError=reproj_px,
                                             iterationsCount=200, confidence=0.999,
                                             flags=cv2.SOLVEPNP_EPNP)
    if not ok or inl is None or len(inl) < 4:
        raise SphposeError("PnP failed: fewer than 4 keypoints agree")
    idx = inl.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(obj[idx], img[idx], Kd, None, rvec, tvec)
    return cv2.Rodrigues(rvec)[0], tvec.ravel()


def fit_pose_rgb(kp_model: np.ndarray, kp_cam: np.ndarray, K: np.ndarray, reproj_px: float = 4.0,
                 inlier_m: float | None = None,
                 max_depth_ratio: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """No-depth pose: PnP on the projected votes, guarded by the votes' own depth.

    PnP's depth is ill-conditioned when a few of the 2D keypoints are noisy. The voted 3D
    keypoints of the plane-initialised graph carry a depth of their own, so a PnP translation
    whose z differs from the voted centre's by more than ``max_depth_ratio``× (either way) is
    rejected for the least-squares fit of the 3D votes (:func:`fit_pose`).

    Args:
        kp_model: (N, 3) metres, model frame (the centre last); kp_cam: (N, 3) metres, voted,
            camera frame; K: (3, 3); reproj_px: PnP RANSAC threshold, pixels;
        inlier_m: :func:`fit_pose`'s inlier threshold for the fallback; max_depth_ratio: > 1.
    Returns:
        R_m2c (3, 3), t_m2c (3,) metres.
    Raises:
        SphposeError: if PnP finds no pose (the caller decides the fallback).
    """
    R, t = fit_pose_pnp(kp_model, project_keypoints(kp_cam, K), K, reproj_px)
    z_vote = float(kp_cam[-1, 2])
    if not z_vote / max_depth_ratio < t[2] < z_vote * max_depth_ratio:
        return fit_pose(kp_model, kp_cam, inlier_m=inlier_m)
    return R, t


def project_keypoints(kp_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame keypoints to (N, 2) pixels (the no-depth path's PnP input)."""
    return project(np.asarray(kp_cam, np.float64), np.asarray(K, np.float64))


@functools.lru_cache(maxsize=1)
def open3d_available() -> bool:
    """True when ``import open3d`` works (asked once: a failed import is retried on every call
    otherwise, 0.3 ms each, thousands of times in a verified pass)."""
    try:
        import open3d  # noqa: F401
    except Exception:
        return False
    return True


def icp_radii(max_corr_m: float, max_iter: int, start_corr_m: float = 0.0) -> np.ndarray:
    """The correspondence radius of each ICP iteration, metres.

    Args:
        max_corr_m: the final radius; max_iter: iterations;
        start_corr_m: the first iteration's radius; ``<= max_corr_m`` (e.g. 0) is a fixed radius.
    Returns:
        (max_iter,) float64: coarse to fine, ``start · (max/start)^(k / h)`` for the first
        ``h = max_iter // 2`` iterations (geometric), then ``max_corr_m``: a pose a few
        centimetres off finds its correspondences first, and the fine radius then keeps clutter
        and a neighbour's points out of the final fit.
    """
    n = max(int(max_iter), 0)
    if start_corr_m <= max_corr_m or n < 2:
        return np.full(n, float(max_corr_m))
    h = max(n // 2, 1)
    k = np.minimum(np.arange(n), h) / h
    return float(start_corr_m) * (float(max_corr_m) / float(start_corr_m)) ** k


def icp(src_pts: np.ndarray, dst_pts: np.ndarray, R0: np.ndarray, t0: np.ndarray,
        max_corr_m: float = 0.02, max_iter: int = 50, tol: float = 1e-8,
        backend: str = "auto", start_corr_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Point-to-point ICP refining ``dst ≈ R @ src + t`` from (R0, t0).

    Args:
        src_pts: (N, 3) model points, metres, model frame.
        dst_pts: (M, 3) observed points (depth back-projected on the mask), metres, camera frame.
        R0: (3, 3), t0: (3,) initial pose, metres.
        max_corr_m: pairs farther apart than this are ignored, metres.
        max_iter: iterations; tol: stop once the update's |ΔR|_F + |Δt| < tol (numpy path) or
            the relative fitness/RMSE change < tol (Open3D path).
        backend: ``"numpy"``, ``"open3d"``, or ``"auto"`` (Open3D if importable).
        start_corr_m: with ``start_corr_m > max_corr_m`` the radius shrinks from it to
            ``max_corr_m`` (:func:`icp_radii`; the Open3D path in three stages); the early stop
            waits for the final radius.
    Returns:
        R_m2c (3, 3), t_m2c (3,) metres.
    """
    if backend == "auto":
        backend = "open3d" if open3d_available() else "numpy"
    radii = icp_radii(max_corr_m, max_iter, start_corr_m)
    if backend == "open3d":
        R, t = np.asarray(R0, np.float64), np.asarray(t0, np.float64)
        for chunk in np.array_split(radii, 3 if radii[0] > radii[-1] else 1):
            if len(chunk):
                R, t = _icp_open3d(src_pts, dst_pts, R, t, float(chunk.min()), len(chunk), tol)
        return R, t
    if backend != "numpy":
        raise SphposeError(f"unknown ICP backend {backend!r}")
    src = np.asarray(src_pts, np.float64)
    dst = np.asarray(dst_pts, np.float64)
    tree = cKDTree(dst)
    R, t = np.asarray(R0, np.float64).copy(), np.asarray(t0, np.float64).copy()
    for r in radii:
        x = src @ R.T + t
        d, j = tree.query(x, k=1, distance_upper_bound=r)
        ok = np.isfinite(d)
        if ok.sum() < 3:         # a smaller radius finds fewer still
            break
        dR, dt = kabsch(x[ok], dst[j[ok]])
        R, t = dR @ R, dR @ t + dt
        if r <= max_corr_m and np.linalg.norm(dR - np.eye(3)) + np.linalg.norm(dt) < tol:
            break
    return R, t


def _icp_open3d(src_pts, dst_pts, R0, t0, max_corr_m, max_iter, tol):
    import open3d as o3d

    reg = o3d.pipelines.registration
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(src_pts, np.float64)))
    dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(dst_pts, np.float64)))
    T0 = np.eye(4)
    T0[:3, :3], T0[:3, 3] = R0, t0
    res = reg.registration_icp(src, dst, max_corr_m, T0,
                               reg.TransformationEstimationPointToPoint(),
                               reg.ICPConvergenceCriteria(relative_fitness=tol, relative_rmse=tol,
                                                          max_iteration=max_iter))
    T = np.asarray(res.transformation)
    return T[:3, :3].copy(), T[:3, 3].copy()
