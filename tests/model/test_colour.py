"""Colour and geometric twins in the verification (model/colour.py, model/hypotheses.py): the
albedo of surface points from vertex colours and texture, chromaticity, the joint place-and-colour
fitness, the twins of a box, and a flip that only colour resolves."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sphpose_cli.config import load_config
from sphpose_cli.data.ply import PlyData
from sphpose_cli.model.colour import chromaticity, colour_fitness, geometric_twins, surface_colours
from sphpose_cli.model.hypotheses import verified_pose
from sphpose_cli.model.meta import DatasetMeta


def test_vertex_colours_are_interpolated_barycentrically():
    tri = PlyData(vertices=np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), faces=np.array([[0, 1, 2]]),
                  colors=np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], np.uint8))
    pts = np.array([[0.0, 0, 0], [1 / 3, 1 / 3, 0], [0.5, 0, 0.01]])   # a vertex, the centroid, off the face
    c = surface_colours(tri, pts)
    np.testing.assert_allclose(c, [[1, 0, 0], [1 / 3, 1 / 3, 1 / 3], [0.5, 0.5, 0]], atol=1e-6)


def test_texture_is_read_with_v_zero_at_the_bottom_row():
    """A unit quad, uv = xy, a 2 × 2 texture: the point at uv (0.25, 0.25) reads the bottom-left
    texel, (0.75, 0.75) the top-right (image row 0), times a grey vertex colour."""
    quad = PlyData(vertices=np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]),
                   faces=np.array([[0, 1, 2], [0, 2, 3]]), colors=np.full((4, 3), 128, np.uint8),
                   uv=np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]]))
    tex = np.array([[[255, 0, 0], [0, 255, 0]],        # row 0: the top of the image (v near 1)
                    [[0, 0, 255], [255, 255, 255]]], np.uint8)
    c = surface_colours(quad, np.array([[0.25, 0.25, 0], [0.75, 0.75, 0]]), tex)
    np.testing.assert_allclose(c, [[0, 0, 128 / 255], [0, 128 / 255, 0]], atol=1e-6)


def test_chromaticity_ignores_shading_and_greys_the_dark():
    c = np.array([[0.2, 0.4, 0.4], [0.01, 0.01, 0.02]])
    np.testing.assert_allclose(chromaticity(c), [[0.2, 0.4, 0.4], [1 / 3, 1 / 3, 1 / 3]])
    np.testing.assert_allclose(chromaticity(0.5 * c[:1]), chromaticity(c[:1]))


def test_colour_fitness_counts_points_explained_in_place_and_colour():
    model = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0]])
    m_chroma = chromaticity(np.array([[1.0, 0, 0], [1, 0, 0], [0, 0, 1], [0, 0, 1]]))
    t = np.array([0.0, 0, 1.0])
    obs = model + t
    obs[3, 1] = 0.05                                                 # 5 cm off: no inlier
    o_chroma = chromaticity(np.array([[0.5, 0, 0], [0, 0.5, 0], [0, 0, 0.9], [0, 0, 1]]))
    f = colour_fitness(cKDTree(model), m_chroma, obs, o_chroma, np.eye(3), t, 0.01, 0.1)
    assert f == pytest.approx(2 / 4)                                 # rows 0 and 2
    assert colour_fitness(cKDTree(model), m_chroma, obs[:0], o_chroma[:0], np.eye(3), t, 0.01, 0.1) == 0.0


def _box(sides, n=3000, seed=0):
    rng = np.random.default_rng(seed)
    axis = rng.integers(0, 3, n)
    p = rng.uniform(-1, 1, (n, 3))
    p[np.arange(n), axis] = rng.choice([-1.0, 1.0], n)
    return p * np.asarray(sides) / 2


def _grid_box(sides, n=9):
    """Points on a regular grid over each face of a box centred at the origin: a set that the
    box's half turns map exactly onto itself."""
    g = np.linspace(-1, 1, n)
    a, b = (x.ravel() for x in np.meshgrid(g, g))
    faces = [np.stack([s * np.ones_like(a), a, b], 1)[:, np.roll(range(3), k)] for k in range(3) for s in (-1, 1)]
    return np.unique(np.concatenate(faces), axis=0) * np.asarray(sides) / 2


def test_a_box_of_three_sides_has_its_three_half_turns_as_twins():
    pts = _box((0.16, 0.06, 0.21))
    tw = geometric_twins(pts, float(np.linalg.norm((0.16, 0.06, 0.21))))
    assert len(tw) == 3
    assert sorted(tuple(np.diag(R).astype(int)) for R in tw) == [(-1, -1, 1), (-1, 1, -1), (1, -1, -1)]
    cube = geometric_twins(_box((0.1, 0.1, 0.1)), 0.1 * 3 ** 0.5)
    assert len(cube) == 23                                           # the whole octahedral group
    bump = np.concatenate([pts, np.random.default_rng(1).uniform((0.08, 0.02, 0.05), (0.12, 0.03, 0.08), (800, 3))])
    assert len(geometric_twins(bump, 0.27)) == 0                     # a handle breaks every turn


def test_only_colour_tells_a_box_from_its_half_turn():
    """A box of four colours by the quadrant of (x, y), seen from the camera: the pipeline's pose
    is the GT turned half about z (the same surface, the colours swapped). Depth alone keeps it (a
    tie goes to the pipeline); with colour and twins the GT pose is recovered exactly."""
    sides = (0.16, 0.06, 0.21)
    model = _grid_box(sides)
    palette = np.array([[0.8, 0.1, 0.1], [0.1, 0.2, 0.8], [0.1, 0.7, 0.2], [0.7, 0.6, 0.1]])
    quadrant = lambda p: 2 * (p[:, 0] > 0) + (p[:, 1] > 0)  # noqa: E731 (every half turn changes it)
    albedo = palette[quadrant(model)]
    R_gt, t = np.eye(3), np.array([0.0, 0.0, 0.6])
    seen = model[model[:, 2] < -sides[2] / 2 + 1e-9]                 # the face towards the camera
    obs = seen @ R_gt.T + t
    obs_rgb = 0.6 * palette[quadrant(seen)]                          # shaded
    R_flip = R_gt @ np.diag([-1.0, -1.0, 1.0])
    fit = lambda o, p, R0, t0: (R0, t0)  # noqa: E731
    twins = geometric_twins(model, float(np.linalg.norm(sides)))
    no_hyp = np.zeros((0, 3, 3))
    cfg = load_config("mini", overrides=["model.hypothesis_twins=true", "model.hypothesis_colour=0"])
    R, _, j = verified_pose((R_flip, t), no_hyp, obs, model, np.zeros(3), cfg, fit,
                            colour=(albedo, obs_rgb), twins=twins)
    assert j == 0 and np.array_equal(R, R_flip)                      # depth cannot tell
    cfg = load_config("mini", overrides=["model.hypothesis_twins=true", "model.hypothesis_colour=1"])
    R, t_out, j = verified_pose((R_flip, t), no_hyp, obs, model, np.zeros(3), cfg, fit,
                                colour=(albedo, obs_rgb), twins=twins)
    assert j > 0 and np.allclose(R, R_gt) and np.array_equal(t_out, t)
    cfg = load_config("mini", overrides=["model.hypothesis_twins=false", "model.hypothesis_colour=1"])  # no GT twin
    _, _, j = verified_pose((R_flip, t), no_hyp, obs, model, np.zeros(3), cfg, fit,
                            colour=(albedo, obs_rgb), twins=twins)
    assert j == 0


def test_meta_keeps_colours_and_reads_them_for_an_older_run(tmp_path):
    """The synthetic objects (the print box is textured): colours kept through the checkpoint's
    dict; a dict without them (an older run) reads as None, and ``with_colours`` fills the same."""
    from sphpose_cli.data.bop import BopDataset
    from sphpose_cli.data.synthetic.prepare import prepare_synthetic

    prepare_synthetic(tmp_path / "ds", "mini", seed=7, limit_frames=1, limit_scenes=1, noise=False)
    ds = BopDataset(tmp_path / "ds")
    meta = DatasetMeta.from_dataset(ds, num_points=200)
    assert set(meta.model_colours) == set(meta.obj_ids)
    for i in meta.obj_ids:
        c = meta.model_colours[i]
        assert c.shape == (200, 3) and c.dtype == np.float32 and 0 <= c.min() and c.max() <= 1
    box = meta.obj_ids[meta.names.index("print_box")]
    assert len(np.unique((meta.model_colours[box] * 4).astype(int), axis=0)) >= 6   # its six faces' colours
    back = DatasetMeta.from_dict(meta.to_dict())
    for i in meta.obj_ids:
        np.testing.assert_array_equal(back.model_colours[i], meta.model_colours[i])
    old = meta.to_dict()
    del old["model_colours"]                                         # a checkpoint from before
    old_meta = DatasetMeta.from_dict(old)
    assert old_meta.model_colours is None
    old_meta.with_colours(ds)
    for i in meta.obj_ids:
        np.testing.assert_allclose(old_meta.model_colours[i], meta.model_colours[i])
