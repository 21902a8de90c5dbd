"""Pose overlays: each object's projection at its estimated pose over the image.

With meshes (``BopDataset.model``, metres), the synthetic renderer's shaded
``render_overlay(rgb, meshes, poses, K)`` draws them; without (or when no renderer can start)
OpenCV draws: the model's projected silhouette (triangles when faces
are given, else the convex hull of the projected model points) blended in the object's colour, its
outline, and the model axes (x red, y green, z blue, a third of the diameter long).
"""

from __future__ import annotations

import numpy as np

PALETTE = [(230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180),
           (70, 240, 240), (240, 50, 230), (210, 245, 60), (250, 190, 212)]


def project_points(pts_m: np.ndarray, R_m2c: np.ndarray, t_m2c: np.ndarray, K: np.ndarray) -> tuple:
    """Project model points: (N, 3) metres model frame → (uv (N, 2) pixels, z (N,) metres)."""
    pc = pts_m @ np.asarray(R_m2c).T + np.asarray(t_m2c).reshape(1, 3)
    z = pc[:, 2]
    p = pc @ np.asarray(K).T
    uv = p[:, :2] / np.where(np.abs(p[:, 2:3]) < 1e-9, 1e-9, p[:, 2:3])
    return uv, z


def silhouette(pts_m: np.ndarray, R_m2c, t_m2c, K, hw: tuple[int, int], faces: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool projection of a model at a pose: its triangles (points in front of the camera),
    or without faces the convex hull of its projected points."""
    import cv2

    H, W = hw
    uv, z = project_points(pts_m, R_m2c, t_m2c, K)
    mask = np.zeros((H, W), np.uint8)
    if faces is not None and len(faces):
        ok = (z[faces] > 1e-6).all(1)
        tris = np.round(uv[faces[ok]]).astype(np.int32)
        tris = tris[(np.abs(tris) < 10 * max(H, W)).all((1, 2))]
        for tri in tris:  # one by one: fillPoly on a list of overlapping triangles leaves even-odd holes
            cv2.fillConvexPoly(mask, tri, 1)
        return mask.astype(bool)
    front = (z > 1e-6) & np.isfinite(uv).all(1) & (np.abs(uv) < 10 * max(H, W)).all(1)
    pix = np.round(uv[front]).astype(np.int32)
    if len(pix) >= 3:  # without faces: the convex hull of the projected points
        cv2.fillConvexPoly(mask, cv2.convexHull(pix.reshape(-1, 1, 2)), 1)
    return mask.astype(bool)


def draw_overlay(rgb: np.ndarray, detections, K: np.ndarray, meta, meshes: dict | None = None,
                 alpha: float = 0.45) -> np.ndarray:
    """Draw detections over an image.

    Args:
        rgb: (H, W, 3) uint8 RGB. detections: objects with obj_id, R_m2c (3, 3), t_m2c (3,) m.
        K: (3, 3) pixels. meta: the run's DatasetMeta (model points, diameters, obj_ids).
        meshes: optional obj_id → ``PlyData`` (vertices (N, 3) metres, faces (M, 3)).
    Returns:
        (H, W, 3) uint8 RGB.
    """
    import cv2

    dets = [d for d in detections if np.all(np.isfinite(d.t_m2c)) and float(np.asarray(d.t_m2c)[2]) > 0]
    if meshes and all(int(d.obj_id) in meshes for d in dets):
        try:
            from sphpose_cli.data.synthetic.overlay import render_overlay

            colours = [PALETTE[meta.obj_ids.index(int(d.obj_id)) % len(PALETTE)] for d in dets]
            return render_overlay(rgb, [meshes[int(d.obj_id)] for d in dets],
                                  [(np.asarray(d.R_m2c), np.asarray(d.t_m2c)) for d in dets], K, colors=colours)
        except Exception:  # no GL context / embree here: fall back to the OpenCV drawing below
            pass
    detections = dets
    out = rgb.astype(np.float32).copy()
    H, W = rgb.shape[:2]
    # far objects first, so that near ones are drawn over them
    for d in sorted(detections, key=lambda d: -float(np.asarray(d.t_m2c)[2])):
        oid = int(d.obj_id)
        colour = np.array(PALETTE[meta.obj_ids.index(oid) % len(PALETTE)] if oid in meta.obj_ids
                          else (255, 255, 255), np.float32)
        m = _silhouette_of(d, meta, meshes, K, (H, W))
        out[m] = (1 - alpha) * out[m] + alpha * colour
    img = np.clip(out, 0, 255).astype(np.uint8)
    for d in detections:
        oid = int(d.obj_id)
        colour = tuple(int(c) for c in (PALETTE[meta.obj_ids.index(oid) % len(PALETTE)]
                                        if oid in meta.obj_ids else (255, 255, 255)))
        m = _silhouette_of(d, meta, meshes, K, (H, W))
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(img, contours, -1, colour, 1, cv2.LINE_AA)
        L = meta.diameters_m.get(oid, 0.1) / 3.0
        uv, z = project_points(np.array([[0, 0, 0], [L, 0, 0], [0, L, 0], [0, 0, L]], float), d.R_m2c, d.t_m2c, K)
        if (z > 1e-6).all() and np.isfinite(uv).all() and (np.abs(uv) < 1e5).all():
            o = tuple(int(round(x)) for x in uv[0])
            for j, c in ((1, (255, 0, 0)), (2, (0, 255, 0)), (3, (0, 0, 255))):
                cv2.line(img, o, tuple(int(round(x)) for x in uv[j]), c, 1, cv2.LINE_AA)
    return img


def _silhouette_of(d, meta, meshes, K, hw) -> np.ndarray:
    oid = int(d.obj_id)
    if meshes and oid in meshes:
        return silhouette(np.asarray(meshes[oid].vertices, np.float64), d.R_m2c, d.t_m2c, K, hw, meshes[oid].faces)
    return silhouette(np.asarray(meta.model_points[oid], np.float64), d.R_m2c, d.t_m2c, K, hw)
