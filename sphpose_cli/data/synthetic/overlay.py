"""Pose overlays: draw models at poses over an image (used by ``sphpose infer``)."""

from __future__ import annotations

import numpy as np

from sphpose_cli.data.synthetic.mesh import Mesh, mesh_from_ply
from sphpose_cli.data.synthetic.render import Light, make_renderer

PALETTE = [(0, 255, 0), (255, 64, 64), (64, 160, 255), (255, 220, 0), (255, 0, 255), (0, 255, 255),
           (255, 140, 0), (160, 255, 120)]
_CACHE: dict = {}


def _renderer(w: int, h: int):
    key = (w, h)
    if key not in _CACHE:
        _CACHE[key] = make_renderer(w, h)
    return _CACHE[key]


def render_overlay(rgb: np.ndarray, meshes: list, poses: list, K: np.ndarray, alpha: float = 0.55,
                   colors: list | None = None, outline_px: int = 1) -> np.ndarray:
    """Draw each model shaded at its pose over ``rgb``, with an outline of its silhouette.

    Args:
        rgb: (H, W, 3) uint8 RGB image.
        meshes: list of :class:`Mesh` or ``PlyData`` (vertices in metres, e.g. ``BopDataset.model``).
        poses: list of (R_m2c (3, 3), t_m2c (3,) metres), one per mesh.
        K: (3, 3) intrinsics of ``rgb``, pixels.
        alpha: opacity of the shaded model. colors: outline RGB per model (default palette).
    Returns:
        (H, W, 3) uint8 RGB, a new array.
    """
    import cv2

    from sphpose_cli.data.synthetic.render import Instance

    H, W = rgb.shape[:2]
    r = _renderer(W, H)
    insts = []
    for i, (m, (R, t)) in enumerate(zip(meshes, poses)):
        mesh = m if isinstance(m, Mesh) else mesh_from_ply(m)
        key = f"overlay{i}"
        r.add_mesh(key, mesh)
        insts.append(Instance(key, np.asarray(R, np.float64), np.asarray(t, np.float64).reshape(3)))
    out = r.render(K, insts, Light(ambient=0.45, specular=0.1), full_masks=True)
    img = rgb.astype(np.float32).copy()
    fg = out.inst >= 0
    img[fg] = (1 - alpha) * img[fg] + alpha * out.rgb[fg].astype(np.float32)
    img = np.clip(img, 0, 255).astype(np.uint8)
    for i in range(len(insts)):
        col = tuple(int(c) for c in (colors[i] if colors else PALETTE[i % len(PALETTE)]))
        contours, _ = cv2.findContours(out.full_masks[i].astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(img, contours, -1, col, outline_px)
    for i in range(len(insts)):
        r.release_mesh(f"overlay{i}")
    return img
