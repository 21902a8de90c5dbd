"""The static mesh graph (paper §3.4, §3.5): a regular grid, its unpoolings, its 3D placement.

The topology is static (the paper's "static graph"): a ``n × n`` grid on the unit square,
triangulated explicitly (a square grid is co-circular, so Qhull's choice of diagonals is
arbitrary and a jittered Qhull adds boundary slivers), then ``num_unpool`` unpoolings that each
add one vertex at every edge midpoint and rebuild the faces by Delaunay (``scipy.spatial``) on
the 2D positions. Midpoints of a triangulated n×n grid form the (2n−1)×(2n−1) grid, so the
counts are V' = V + E: 400 → 1,521 → 5,929 for n = 20 (the paper reports 3,652 / 16,147,
which this rule cannot give; docs/graph.md). Per object the unit grid is mapped onto the
bounding box of the object's samples by an axis-aligned scaling; such a scaling keeps every
grid cell's four corners co-circular, so the unit-square Delaunay faces stay Delaunay and the
topology is computed once per grid size (cached).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from sphpose_cli.errors import SphposeError
from sphpose_cli.geometry.camera import backproject


def grid_faces(n: int) -> np.ndarray:
    """Explicit triangulation of an ``n × n`` grid indexed row-major (``i = row·n + col``).

    Each cell (r, c) is split along its main diagonal into (a, b, d) and (a, d, c') with
    a=(r,c), b=(r,c+1), c'=(r+1,c), d=(r+1,c+1); counter-clockwise in (u right, v down) is not
    needed by anything here.
    Returns:
        (2(n−1)², 3) int64 vertex indices.
    """
    r, c = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (r * n + c).ravel()
    b, cc, d = a + 1, a + n, a + n + 1
    return np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, cc], 1)]).astype(np.int64)


def faces_to_edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges of a triangle mesh.

    Args:
        faces: (F, 3) int vertex indices.
    Returns:
        (E, 2) int64, ``i < j`` per row, rows sorted lexicographically.
    """
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0).astype(np.int64)


def delaunay_faces(uv: np.ndarray) -> np.ndarray:
    """Delaunay triangles of 2D points (Qhull); raises if Qhull dropped any point.

    Args:
        uv: (N, 2) float positions (any unit).
    Returns:
        (F, 3) int64 indices; every point is a vertex of some triangle.
    """
    tri = Delaunay(uv)
    if len(tri.coplanar) or len(np.unique(tri.simplices)) != len(uv):
        raise SphposeError(f"Delaunay dropped {len(uv) - len(np.unique(tri.simplices))} points")
    return tri.simplices.astype(np.int64)


@dataclass(frozen=True)
class GraphLevel:
    """One resolution of the static graph.

    uv_unit: (V, 2) float64 positions on the unit square (u right, v down).
    faces: (F, 3) int64; edges: (E, 2) int64 (i < j).
    parents: (V − V_prev, 2) int64 indices into the previous level of the two ends of the edge
        each new vertex splits (vertices [0, V_prev) are the previous level's, in order);
        None at level 0.
    """

    uv_unit: np.ndarray
    faces: np.ndarray
    edges: np.ndarray
    parents: np.ndarray | None

    @property
    def num_vertices(self) -> int:
        return len(self.uv_unit)


def unpool_level(level: GraphLevel) -> GraphLevel:
    """Graph unpooling: a vertex at every edge midpoint, faces rebuilt by Delaunay.

    V' = V + E. New vertex k (index V + k) sits at the midpoint of ``level.edges[k]``.
    """
    mid = level.uv_unit[level.edges].mean(axis=1)
    uv = np.concatenate([level.uv_unit, mid], axis=0)
    faces = delaunay_faces(uv)
    return GraphLevel(uv, faces, faces_to_edges(faces), level.edges.copy())


@lru_cache(maxsize=16)
def build_topology(grid_size: int, num_unpool: int) -> tuple[GraphLevel, ...]:
    """The static graph at every level, cached: level 0 is the explicit ``n × n`` grid.

    Returns:
        ``num_unpool + 1`` levels; arrays are shared (do not modify).
    """
    g = np.linspace(0.0, 1.0, grid_size)
    vv, uu = np.meshgrid(g, g, indexing="ij")
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    faces = grid_faces(grid_size)
    levels = [GraphLevel(uv, faces, faces_to_edges(faces), None)]
    for _ in range(num_unpool):
        levels.append(unpool_level(levels[-1]))
    for lv in levels:
        for a in (lv.uv_unit, lv.faces, lv.edges, lv.parents):
            if a is not None:
                a.setflags(write=False)
    return tuple(levels)


def fit_grid_to_points(uv_unit: np.ndarray, points_uv: np.ndarray) -> np.ndarray:
    """Map unit-square grid positions onto the bounding box of 2D points (axis-aligned).

    Args:
        uv_unit: (V, 2) in [0, 1]².
        points_uv: (P, 2) pixels (u, v), P ≥ 1.
    Returns:
        (V, 2) pixels; the grid's corners are the box corners of ``points_uv``.
    """
    lo = points_uv.min(axis=0)
    hi = points_uv.max(axis=0)
    return lo + uv_unit * (hi - lo)


def vertex_depths(uv: np.ndarray, depth_m: np.ndarray | None, mask: np.ndarray,
                  mean_depth_m: float) -> np.ndarray:
    """Depth of each vertex: the nearest valid depth pixel of the object, else the plane.

    Args:
        uv: (V, 2) pixels (u, v).
        depth_m: (H, W) metres (0 = invalid) or None.
        mask: (H, W) bool object mask.
        mean_depth_m: plane depth used when there is no depth map or no valid depth pixel on
            the mask, metres.
    Returns:
        (V,) metres along the optical axis.
    """
    if depth_m is not None:
        valid = mask & (depth_m > 0)
        rows, cols = np.nonzero(valid)
        if len(rows):
            tree = cKDTree(np.stack([cols, rows], axis=1).astype(np.float64))
            _, idx = tree.query(uv, k=1)
            return depth_m[rows[idx], cols[idx]].astype(np.float64)
    return np.full(len(uv), float(mean_depth_m))


def lift_vertices(uv: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Back-project vertices with depths to the camera frame.

    Args:
        uv: (V, 2) pixels; z: (V,) metres; K: (3, 3).
    Returns:
        (V, 3) metres, camera frame.
    """
    return backproject(uv, z, np.asarray(K, dtype=np.float64))
