"""Colour and geometric twins for hypothesis verification (ours, issue #13; inference only).

Depth alone cannot tell a box from the box turned 180° about one of its axes: both explain the
same points. The model's colours can (the synthetic print box has a different colour on every
face; YCB's boxes are printed). This module gives

- :func:`surface_colours`: the albedo of model surface points, from the mesh's vertex colours
  and texture, as the renderer combines them (``vertex colour × texture(u, 1 − v)``);
- :func:`chromaticity`: ``rgb / (r + g + b)``, which a diffuse shading factor does not change;
- :func:`colour_fitness`: the fraction of observed points that a pose explains in both place and
  colour;
- :func:`geometric_twins`: the rotations of the model's bounding-box axes (the octahedral group)
  that map its surface onto itself within a tolerance — the poses depth cannot separate, which
  colour verification then can.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from sphpose_cli.geometry.rotations import axis_aligned_rotations

#: chromaticity of a black point is undefined: below this channel sum (rgb in [0, 1]) it is grey
DARK_SUM = 0.05


def surface_colours(mesh, pts: np.ndarray, texture: np.ndarray | None = None) -> np.ndarray:
    """The albedo at surface points of a mesh.

    Args:
        mesh: :class:`~sphpose_cli.data.ply.PlyData` (vertices in the units of ``pts``; faces,
            optional ``colors`` (V, 3) uint8 and ``uv`` (V, 2), BOP's ``v = 0`` at the bottom row).
        pts: (N, 3) points on (or next to) its surface, same units and frame.
        texture: (Ht, Wt, 3) uint8 RGB image of ``mesh.texture_file``, or None.
    Returns:
        (N, 3) float32 RGB in [0, 1]: the colour of the nearest surface point, vertex colours
        interpolated barycentrically, times the texture's nearest texel; white where the mesh
        has neither (or has no faces: then the nearest vertex's colour).
    """
    import trimesh

    V = np.asarray(mesh.vertices, np.float64)
    pts = np.asarray(pts, np.float64)
    vcol = (np.ones((len(V), 3)) if mesh.colors is None else np.asarray(mesh.colors, np.float64)[:, :3] / 255.0)
    if mesh.faces is None or not len(mesh.faces):
        return vcol[cKDTree(V).query(pts)[1]].astype(np.float32)
    F = np.asarray(mesh.faces, np.int64)
    tm = trimesh.Trimesh(V, F, process=False)
    closest, _, tri = trimesh.proximity.closest_point(tm, pts)
    bary = trimesh.triangles.points_to_barycentric(tm.triangles[tri], closest)
    bary = np.clip(np.nan_to_num(bary, nan=1.0 / 3), 0.0, 1.0)
    bary /= bary.sum(1, keepdims=True)
    idx = F[tri]                                                     # (N, 3) vertex ids
    col = np.einsum("nk,nkc->nc", bary, vcol[idx])
    if texture is not None and mesh.uv is not None:
        uv = np.einsum("nk,nkc->nc", bary, np.asarray(mesh.uv, np.float64)[idx])
        H, W = texture.shape[:2]
        col_px = np.clip(np.floor(uv[:, 0] % 1.0 * W), 0, W - 1).astype(np.int64)
        row_px = np.clip(np.floor((1.0 - uv[:, 1] % 1.0) * H), 0, H - 1).astype(np.int64)
        col = col * (np.asarray(texture, np.float64)[row_px, col_px, :3] / 255.0)
    return np.clip(col, 0.0, 1.0).astype(np.float32)


def read_texture(model_path: str | Path, texture_file: str | None) -> np.ndarray | None:
    """The RGB uint8 texture named by a PLY (relative to its folder), as the renderer reads it
    (:func:`~sphpose_cli.data.images.read_rgb`: a missing or broken file is an InputError), or
    None when the PLY names none."""
    if not texture_file:
        return None
    from sphpose_cli.data.images import read_rgb

    return read_rgb(Path(model_path).parent / texture_file)


def chromaticity(rgb: np.ndarray) -> np.ndarray:
    """``rgb / (r + g + b)``: (N, 3) float in [0, 1] → (N, 3), rows summing to 1 (grey, 1/3 each,
    where the sum is under :data:`DARK_SUM`)."""
    rgb = np.asarray(rgb, np.float64)
    s = rgb.sum(1, keepdims=True)
    return np.where(s > DARK_SUM, rgb / np.maximum(s, 1e-12), 1.0 / 3)


def colour_fitness(tree: cKDTree, model_chroma: np.ndarray, obs: np.ndarray, obs_chroma: np.ndarray,
                   R: np.ndarray, t: np.ndarray, inlier_m: float, tol: float) -> float:
    """The fraction of observed points that the pose explains in place and in colour.

    Args:
        tree: KD-tree of the model's surface points (M, 3), metres, model frame.
        model_chroma: (M, 3) their :func:`chromaticity`. obs: (N, 3) observed points, metres,
            camera frame; obs_chroma: (N, 3) their image colours' chromaticity.
        R: (3, 3), t: (3,) metres, ``R_m2c, t_m2c``. inlier_m: metres. tol: the largest
            Euclidean chromaticity difference that still matches.
    Returns:
        The fraction of the N points whose nearest posed model point is within ``inlier_m`` and
        whose chromaticity is within ``tol`` of that point's (0 without points).
    """
    if not len(obs):
        return 0.0
    d, j = tree.query((np.asarray(obs, np.float64) - t) @ R)
    ok = (d <= inlier_m) & (np.linalg.norm(obs_chroma - model_chroma[j], axis=1) <= tol)
    return float(ok.mean())


def geometric_twins(pts: np.ndarray, diameter_m: float, tol: float = 0.02) -> np.ndarray:
    """Rotations about the model origin that map its surface onto itself, identity excluded.

    Args:
        pts: (M, 3) surface points, metres, model frame (origin at the bounding-box centre, as
            BOP's and the synthetic models are). diameter_m: the model's diameter.
        tol: the largest mean distance from a rotated point to the nearest model point, in
            diameters, for the rotation to count.
    Returns:
        (S, 3, 3) float64 ``R_sym`` among the 23 non-identity axis rotations (the model's
        bounding-box axes): a pose ``(R, t)`` and ``(R · R_sym, t)`` then place the same surface.
        A box of three different sides has 3 (the half turns about its axes); a mug none.
    """
    pts = np.asarray(pts, np.float64)
    tree = cKDTree(pts)
    # by decreasing trace (the smallest turns first): candidates are tried, and ties broken, in this order
    turns = sorted((R for R in axis_aligned_rotations() if not np.array_equal(R, np.eye(3))),
                   key=lambda R: -np.trace(R))
    keep = [R for R in turns if tree.query(pts @ R.T)[0].mean() <= tol * diameter_m]
    return np.stack(keep) if keep else np.zeros((0, 3, 3))
