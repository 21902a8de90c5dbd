"""Static grid, unpooling counts and 3D placement (paper §3.4, §3.5)."""

import numpy as np

from sphpose_cli.geometry.camera import project
from sphpose_cli.model.graph.grid_graph import (build_topology, delaunay_faces, faces_to_edges,
                                                fit_grid_to_points, grid_faces, lift_vertices,
                                                vertex_depths)


def expected_counts(n):
    """Triangulated n×n grid: V = n², E = 2n(n−1) + (n−1)², F = 2(n−1)²."""
    return n * n, 2 * n * (n - 1) + (n - 1) ** 2, 2 * (n - 1) ** 2


def test_grid_faces_counts_and_euler():
    for n in (2, 3, 20):
        f = grid_faces(n)
        e = faces_to_edges(f)
        V, E, F = expected_counts(n)
        assert (len(np.unique(f)), len(e), len(f)) == (V, E, F)
        assert V - E + F == 1                       # a disc


def test_paper_grid_unpooling_counts():
    levels = build_topology(20, 2)
    got = [(lv.num_vertices, len(lv.edges), len(lv.faces)) for lv in levels]
    # V' = V + E; midpoints of a triangulated n-grid form the (2n−1)-grid: 20 → 39 → 77.
    assert got == [expected_counts(20), expected_counts(39), expected_counts(77)]
    assert [g[0] for g in got] == [400, 1521, 5929]


def test_unpooled_vertices_are_edge_midpoints():
    levels = build_topology(5, 2)
    for prev, cur in zip(levels[:-1], levels[1:]):
        V = prev.num_vertices
        np.testing.assert_array_equal(cur.uv_unit[:V], prev.uv_unit)
        np.testing.assert_array_equal(cur.parents, prev.edges)
        np.testing.assert_allclose(cur.uv_unit[V:], prev.uv_unit[prev.edges].mean(axis=1))
        # Delaunay rebuilt every triangle with area 1/(2(m−1)²): no slivers, area sums to 1.
        p = cur.uv_unit[cur.faces]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        assert area.min() > 0.99 * area.max()
        np.testing.assert_allclose(area.sum(), 1.0)


def test_delaunay_faces_of_a_square():
    f = delaunay_faces(np.array([[0, 0], [1, 0], [0, 1], [1.0, 1.0], [0.5, 0.4]]))
    assert len(f) == 4 and len(np.unique(f)) == 5


def test_fit_grid_to_points_box():
    uv_unit = build_topology(3, 0)[0].uv_unit
    pts = np.array([[10, 5], [30, 45], [20, 25.0]])
    g = fit_grid_to_points(uv_unit, pts)
    np.testing.assert_allclose(g[0], [10, 5])
    np.testing.assert_allclose(g[-1], [30, 45])
    np.testing.assert_allclose(g[4], [20, 25])


def test_vertex_depths_nearest_valid_pixel_and_plane():
    mask = np.zeros((5, 5), bool)
    mask[1:4, 1:4] = True
    depth = np.zeros((5, 5))
    depth[1:4, 1:4] = 0.5
    depth[1, 1] = 0.7
    depth[3, 3] = 0.0                        # invalid pixel on the mask
    uv = np.array([[0.0, 0.0], [3.0, 3.0], [2.0, 2.0]])
    z = vertex_depths(uv, depth, mask, mean_depth_m=0.9)
    np.testing.assert_allclose(z, [0.7, 0.5, 0.5])
    np.testing.assert_allclose(vertex_depths(uv, None, mask, 0.9), [0.9] * 3)
    np.testing.assert_allclose(vertex_depths(uv, np.zeros((5, 5)), mask, 0.9), [0.9] * 3)


def test_lift_vertices_projects_back():
    K = np.array([[500.0, 0, 320], [0, 480, 240], [0, 0, 1]])
    uv = np.array([[100.0, 50.0], [320, 240], [600, 400]])
    xyz = lift_vertices(uv, np.array([0.5, 1.0, 2.0]), K)
    np.testing.assert_allclose(project(xyz, K), uv)
    np.testing.assert_allclose(xyz[:, 2], [0.5, 1.0, 2.0])
