"""The in-memory mesh the renderer draws: metres, model frame, vertex colour and/or texture.

Convention for ``uv``: OBJ/BOP style, ``v = 0`` is the **bottom** row of the texture image
(the renderer samples row ``(1 - v) * H``). Textures are stored as (H, W, 3) uint8 RGB with
row 0 at the top, as images are.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Mesh:
    """A triangle mesh ready to render.

    vertices: (N, 3) float64 metres, model frame; faces: (M, 3) int64;
    colors: (N, 3) uint8 RGB per vertex or None (white); uv: (N, 2) float64 or None;
    texture: (Ht, Wt, 3) uint8 RGB or None (used only with ``uv``).
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None = None
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    name: str = ""
    meta: dict = field(default_factory=dict)

    @property
    def n_faces(self) -> int:
        return int(len(self.faces))

    def vertex_colors_float(self) -> np.ndarray:
        """(N, 3) float32 in [0, 1]; white when the mesh has no vertex colours."""
        if self.colors is None:
            return np.ones((len(self.vertices), 3), dtype=np.float32)
        return np.asarray(self.colors, dtype=np.float32) / 255.0

    def uv_or_zero(self) -> np.ndarray:
        """(N, 2) float32 texture coordinates (zeros when untextured)."""
        if self.uv is None or self.texture is None:
            return np.zeros((len(self.vertices), 2), dtype=np.float32)
        return np.asarray(self.uv, dtype=np.float32)

    def texture_or_white(self) -> np.ndarray:
        """(Ht, Wt, 3) uint8: the texture, or a 1x1 white image."""
        if self.texture is None or self.uv is None:
            return np.full((1, 1, 3), 255, dtype=np.uint8)
        return np.ascontiguousarray(self.texture, dtype=np.uint8)

    def transformed(self, R: np.ndarray, t: np.ndarray) -> "Mesh":
        """A copy with vertices ``R @ x + t`` (R (3, 3), t (3,) metres)."""
        v = self.vertices @ np.asarray(R).T + np.asarray(t).reshape(1, 3)
        return Mesh(v, self.faces, self.colors, self.uv, self.texture, self.name, dict(self.meta))


def concatenate(meshes: list[Mesh], name: str = "") -> Mesh:
    """Join vertex-coloured meshes into one (textures are not merged; all inputs must be untextured)."""
    if any(m.texture is not None for m in meshes):
        raise ValueError("concatenate() joins vertex-coloured meshes only")
    verts, faces, cols, off = [], [], [], 0
    for m in meshes:
        verts.append(m.vertices)
        faces.append(m.faces + off)
        cols.append(m.colors if m.colors is not None else np.full((len(m.vertices), 3), 255, np.uint8))
        off += len(m.vertices)
    return Mesh(np.concatenate(verts), np.concatenate(faces), np.concatenate(cols).astype(np.uint8), name=name)


def mesh_from_ply(ply, texture_dir: str | Path | None = None, name: str = "") -> Mesh:
    """A :class:`Mesh` from :class:`sphpose_cli.data.ply.PlyData` (vertices taken as metres).

    ``BopDataset.model(obj_id)`` returns such a PlyData already in metres; its texture file
    (``comment TextureFile``) is looked up in ``texture_dir`` when given.
    """
    from sphpose_cli.errors import InputError

    if ply.faces is None or len(ply.faces) == 0:
        raise InputError(texture_dir or ".", f"model {name or ''} has no faces")
    tex = None
    if ply.texture_file and ply.uv is not None and texture_dir is not None:
        from sphpose_cli.data.images import read_rgb

        tex = read_rgb(Path(texture_dir) / ply.texture_file)
    return Mesh(np.asarray(ply.vertices, np.float64), np.asarray(ply.faces, np.int64), ply.colors,
                ply.uv if tex is not None else None, tex, name)
