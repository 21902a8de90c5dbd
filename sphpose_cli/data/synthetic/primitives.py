"""Mesh primitives for the procedural objects: boxes, surfaces of revolution, swept tubes.

All sizes in metres; every primitive is built so that its vertex set is exactly invariant under
the symmetries of its shape (symmetric grids, rings of ``n_seg`` equal angles), which is what
lets the symmetry tests compare vertices one to one.
"""

from __future__ import annotations

import numpy as np

from sphpose_cli.data.synthetic.mesh import Mesh

# face order of box_mesh: +x, -x, +y, -y, +z, -z
_BOX_FACES = (
    (0, +1, 1, 2), (0, -1, 2, 1), (1, +1, 2, 0), (1, -1, 0, 2), (2, +1, 0, 1), (2, -1, 1, 0))


def _grid_faces(n_u: int, n_v: int, offset: int) -> np.ndarray:
    """Two triangles per cell of an (n_u+1) x (n_v+1) vertex grid, row-major (u fastest)."""
    i, j = np.meshgrid(np.arange(n_u), np.arange(n_v), indexing="xy")
    a = (j * (n_u + 1) + i).ravel() + offset
    b, c, d = a + 1, a + n_u + 1, a + n_u + 2
    return np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])


def box_mesh(size, face_colors=None, segments=(2, 2, 2), center=(0.0, 0.0, 0.0),
             atlas: tuple[int, int] | None = None) -> Mesh:
    """An axis-aligned box with each face a grid (vertices duplicated per face: sharp colours).

    Args:
        size: (3,) edge lengths, metres. center: (3,) metres.
        face_colors: (6, 3) uint8 per face (+x, -x, +y, -y, +z, -z) or None (white).
        segments: grid cells along x, y, z (per axis, so equal edges get equal grids).
        atlas: (cols, rows) — give each face its own cell of a texture atlas as ``uv``
            (face k in cell (k % cols, k // cols)); None: no uv.
    """
    size = np.asarray(size, dtype=np.float64)
    half = size / 2
    verts, faces, cols, uvs = [], [], [], []
    for k, (ax, sign, ua, va) in enumerate(_BOX_FACES):
        nu, nv = segments[ua], segments[va]
        su, sv = np.linspace(-1, 1, nu + 1), np.linspace(-1, 1, nv + 1)
        gu, gv = np.meshgrid(su, sv, indexing="xy")
        p = np.zeros((gu.size, 3))
        p[:, ax] = sign * half[ax]
        p[:, ua] = gu.ravel() * half[ua]
        p[:, va] = gv.ravel() * half[va]
        faces.append(_grid_faces(nu, nv, sum(len(x) for x in verts)))
        verts.append(p)
        c = (255, 255, 255) if face_colors is None else face_colors[k]
        cols.append(np.tile(np.asarray(c, np.uint8), (len(p), 1)))
        if atlas is not None:
            cu, cv = atlas
            x0, y0 = (k % cu) / cu, (k // cu) / cv
            uvs.append(np.stack([x0 + (gu.ravel() + 1) / 2 / cu, 1 - (y0 + (1 - (gv.ravel() + 1) / 2) / cv)], 1))
    v = np.concatenate(verts) + np.asarray(center, dtype=np.float64)
    return Mesh(v, np.concatenate(faces).astype(np.int64), np.concatenate(cols),
                np.concatenate(uvs) if atlas is not None else None)


def revolve(profile_rz: np.ndarray, colors: np.ndarray, n_seg: int = 64) -> Mesh:
    """Surface of revolution about the z axis.

    Args:
        profile_rz: (P, 2) (radius, z) metres, a polyline; repeat a point to start a new colour.
        colors: (P, 3) uint8 per profile point (each ring takes its point's colour).
        n_seg: ring vertices at angles 2*pi*j/n_seg (the vertex set is invariant under
            rotations by multiples of 2*pi/n_seg about z).
    Returns:
        Mesh with P * n_seg vertices.
    """
    prof = np.asarray(profile_rz, dtype=np.float64)
    ang = 2 * np.pi * np.arange(n_seg) / n_seg
    ca, sa = np.cos(ang), np.sin(ang)
    v = np.stack([prof[:, None, 0] * ca[None], prof[:, None, 0] * sa[None],
                  np.repeat(prof[:, None, 1], n_seg, 1)], -1).reshape(-1, 3)
    k, j = np.meshgrid(np.arange(len(prof) - 1), np.arange(n_seg), indexing="ij")
    a = (k * n_seg + j).ravel()
    b = (k * n_seg + (j + 1) % n_seg).ravel()
    c, d = a + n_seg, b + n_seg
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    # drop triangles that are degenerate by index or collapse onto the axis / a repeated point
    tri = v[faces]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    faces = faces[area2 > 1e-14]
    cols = np.repeat(np.asarray(colors, np.uint8), n_seg, axis=0)
    return Mesh(v, faces.astype(np.int64), cols)


def tube_arc(center, major_r: float, minor_r: float, theta0: float, theta1: float, color,
             n_major: int = 24, n_minor: int = 12) -> Mesh:
    """A tube of radius ``minor_r`` swept along an arc in the x-z plane (a torus section).

    The arc is ``center + major_r * (cos th, 0, sin th)`` for th in [theta0, theta1] radians;
    the ends are closed with flat caps.
    """
    th = np.linspace(theta0, theta1, n_major + 1)
    ph = 2 * np.pi * np.arange(n_minor) / n_minor
    T, P = np.meshgrid(th, ph, indexing="ij")
    r = major_r + minor_r * np.cos(P)
    v = np.stack([r * np.cos(T), minor_r * np.sin(P), r * np.sin(T)], -1).reshape(-1, 3)
    k, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    a = (k * n_minor + j).ravel()
    b = (k * n_minor + (j + 1) % n_minor).ravel()
    faces = [np.stack([a, b, b + n_minor], 1), np.stack([a, b + n_minor, a + n_minor], 1)]
    # caps: a centre vertex per end
    n = len(v)
    ends = np.array([[major_r * np.cos(theta0), 0, major_r * np.sin(theta0)],
                     [major_r * np.cos(theta1), 0, major_r * np.sin(theta1)]])
    ring0, ring1 = np.arange(n_minor), n_major * n_minor + np.arange(n_minor)
    faces.append(np.stack([np.full(n_minor, n), ring0[(np.arange(n_minor) + 1) % n_minor], ring0], 1))
    faces.append(np.stack([np.full(n_minor, n + 1), ring1, ring1[(np.arange(n_minor) + 1) % n_minor]], 1))
    v = np.concatenate([v, ends]) + np.asarray(center, dtype=np.float64)
    cols = np.tile(np.asarray(color, np.uint8), (len(v), 1))
    return Mesh(v, np.concatenate(faces).astype(np.int64), cols)


def maps_onto_itself(mesh: Mesh, R: np.ndarray, t=(0.0, 0.0, 0.0), tol: float = 1e-7) -> bool:
    """Whether ``x -> R @ x + t`` (R (3, 3), t (3,) metres) maps the mesh onto itself.

    True when every transformed vertex has a vertex within ``tol`` metres of the same colour
    (coincident vertices of different colours — duplicated at sharp colour edges — are all
    candidates, so the test is a true set comparison, not a nearest-only one).
    """
    from scipy.spatial import cKDTree

    v = np.asarray(mesh.vertices, dtype=np.float64)
    tree = cKDTree(v)
    d, idx = tree.query(v @ np.asarray(R).T + np.asarray(t).reshape(1, 3), k=min(8, len(v)))
    d, idx = d.reshape(len(v), -1), idx.reshape(len(v), -1)
    near = d <= tol
    if mesh.colors is not None:
        near &= np.all(mesh.colors[idx] == mesh.colors[:, None, :], axis=2)
    return bool(near.any(axis=1).all())


def find_symmetries(mesh: Mesh, candidates: list[np.ndarray], tol: float = 1e-7) -> list[np.ndarray]:
    """The candidate rotations (3, 3), identity excluded, that map the mesh onto itself."""
    return [R for R in candidates if not np.allclose(R, np.eye(3)) and maps_onto_itself(mesh, R, tol=tol)]
