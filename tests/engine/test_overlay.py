"""Overlay drawing: silhouettes match hand-computed projections; drawing stays on the object."""

from __future__ import annotations

import numpy as np

from sphpose_cli.data.ply import PlyData
from sphpose_cli.engine.overlay import draw_overlay, silhouette

from tests.toy_bop import box_mesh

from .conftest import Detection, ToyMeta

K = np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])


def test_cube_silhouette_is_its_front_face():
    v, f = box_mesh(0.1, 0.1, 0.1)
    m = silhouette(v, np.eye(3), np.array([0, 0, 1.0]), K, (80, 100), f)
    # front face at z = 0.95: half-width 100 * 0.05 / 0.95 = 5.26 px around (50, 40)
    rows, cols = np.nonzero(m)
    assert cols.min() == 45 and cols.max() == 55 and rows.min() == 35 and rows.max() == 45
    assert int(m.sum()) == 11 * 11  # filled, no holes where triangles overlap
    hull = silhouette(v, np.eye(3), np.array([0, 0, 1.0]), K, (80, 100))  # points only: same square
    assert np.array_equal(hull, m)
    assert not silhouette(v, np.eye(3), np.array([0, 0, -1.0]), K, (80, 100), f).any()  # behind the camera


def test_overlay_draws_only_around_the_object():
    v, f = box_mesh(0.1, 0.1, 0.1)
    meta = ToyMeta([7], ["cube"], [False], {7: v.astype(np.float32)}, {7: 0.17}, (100, 80))
    rgb = np.full((80, 100, 3), 128, np.uint8)
    det = Detection(7, 1.0, np.eye(3), np.array([0, 0, 1.0]), np.eye(3), None)
    for meshes in (None, {7: PlyData(v, f)}):
        out = draw_overlay(rgb, [det], K, meta, meshes=meshes)
        changed = np.nonzero((out != rgb).any(2))
        assert out.shape == rgb.shape and out.dtype == np.uint8 and len(changed[0]) > 50
        assert changed[1].min() >= 44 and changed[1].max() <= 72 and changed[0].min() >= 23
    # a detection behind the camera draws nothing
    back = Detection(7, 1.0, np.eye(3), np.array([0, 0, -1.0]), np.eye(3), None)
    assert np.array_equal(draw_overlay(rgb, [back], K, meta), rgb)
