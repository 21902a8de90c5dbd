"""build_graph_input: the object's graph with and without depth; config profiles."""

import numpy as np
import pytest

from sphpose_cli.errors import SphposeError
from sphpose_cli.geometry.camera import project
from sphpose_cli.model.graph import GraphConfig, build_graph_input

K = np.array([[200.0, 0, 50], [0, 200, 40], [0, 0, 1]])


def mask_and_depth():
    yy, xx = np.mgrid[:80, :100]
    mask = ((xx - 50) / 30) ** 2 + ((yy - 40) / 20) ** 2 < 1
    depth = np.where(mask, 0.5 + 0.002 * yy, 0.0)
    return mask, depth


def test_with_depth():
    cfg = GraphConfig.for_profile("mini")
    mask, depth = mask_and_depth()
    g = build_graph_input(mask, K, depth, 0.9, cfg, np.random.default_rng(0))
    assert g.samples_uv.shape == (200, 2) and g.vertices_uv.shape == (100, 2)
    assert g.vertices_xyz.shape == (100, 3) and g.has_depth
    assert len(np.unique(g.assignment)) == 100                       # bipartite: one-to-one
    np.testing.assert_allclose(project(g.vertices_xyz, K), g.vertices_uv, atol=1e-9)
    # vertices inside the mask take the depth at their pixel
    inside = g.in_mask
    rows = np.floor(g.vertices_uv[inside, 1] + 0.5).astype(int)
    np.testing.assert_allclose(g.vertices_xyz[inside, 2], 0.5 + 0.002 * rows)
    assert 0 < inside.sum() < 100            # box corners of an ellipse lie off the mask
    np.testing.assert_allclose(g.vertices_uv.min(0), g.samples_uv.min(0))
    np.testing.assert_allclose(g.vertices_uv.max(0), g.samples_uv.max(0))
    assert g.faces.shape == (162, 3) and g.edges.shape == (261, 2)


def test_without_depth_is_a_plane_and_seeded():
    cfg = GraphConfig.for_profile("mini", matching="closest")
    mask, _ = mask_and_depth()
    a = build_graph_input(mask, K, None, 0.9, cfg, np.random.default_rng(4))
    b = build_graph_input(mask, K, None, 0.9, cfg, np.random.default_rng(4))
    np.testing.assert_allclose(a.vertices_xyz[:, 2], 0.9)
    assert not a.has_depth
    assert len(np.unique(a.assignment)) < cfg.num_vertices     # closest: repeats
    bip = build_graph_input(mask, K, None, 0.9, GraphConfig.for_profile("mini"),
                            np.random.default_rng(4))
    np.testing.assert_array_equal(bip.samples_uv, a.samples_uv)  # same samples ...
    assert len(np.unique(bip.assignment)) == cfg.num_vertices   # ... bipartite: none
    np.testing.assert_array_equal(a.assignment, b.assignment)
    np.testing.assert_array_equal(a.samples_uv, b.samples_uv)


def test_stratified_sampler_builds_the_same_graph_on_its_samples():
    """``sampler="stratified"`` changes only the samples: the grid is placed on them, lifted and
    matched exactly as with Poisson-disc samples."""
    from sphpose_cli.model.graph.sampling import stratified_mask_samples

    cfg = GraphConfig.for_profile("mini")
    mask, depth = mask_and_depth()
    g = build_graph_input(mask, K, depth, 0.9, cfg, np.random.default_rng(2), "stratified")
    np.testing.assert_array_equal(g.samples_uv, stratified_mask_samples(mask, cfg.num_samples,
                                                                         np.random.default_rng(2)))
    assert g.has_depth and len(np.unique(g.assignment)) == cfg.num_vertices
    np.testing.assert_allclose(project(g.vertices_xyz, K), g.vertices_uv, atol=1e-9)
    np.testing.assert_allclose(g.vertices_uv.min(0), g.samples_uv.min(0))


def test_bad_inputs():
    cfg = GraphConfig.for_profile("mini")
    mask, depth = mask_and_depth()
    with pytest.raises(SphposeError):
        build_graph_input(mask, K, depth[:10], 0.9, cfg, np.random.default_rng(0))
    with pytest.raises(SphposeError):
        build_graph_input(mask[None], K, None, 0.9, cfg, np.random.default_rng(0))
    with pytest.raises(SphposeError, match="sampler"):
        build_graph_input(mask, K, None, 0.9, cfg, np.random.default_rng(0), "grid")


def test_profiles_and_validation():
    paper = GraphConfig.for_profile("paper")
    assert paper == GraphConfig()
    assert (paper.grid_size, paper.hidden_dim, paper.layers_per_group) == (20, 192, (2, 2, 1))
    assert GraphConfig.for_profile("mini").grid_size == 10
    assert GraphConfig.for_profile("small", top_n=4).top_n == 4
    for bad in (dict(matching="greedy"), dict(aggregation="max"), dict(num_samples=10),
                dict(layers_per_group=(1, 1))):
        with pytest.raises(SphposeError):
            GraphConfig(**bad)
    with pytest.raises(SphposeError):
        GraphConfig.for_profile("huge")
