"""Vertex ↔ sample assignment: bipartite (Hungarian) vs closest (paper's matching ablation)."""

import numpy as np
import pytest

from sphpose_cli.errors import SphposeError
from sphpose_cli.model.graph.matching import (assignment_cost, match, match_bipartite,
                                              match_closest, top_n_candidates)


def dedup_closest(vertices_uv, samples_uv, assign):
    """Make a closest assignment one-to-one: repeated vertices (all but the nearest) move to
    their nearest free sample, in order of distance."""
    assign = assign.copy()
    taken = set()
    order = np.argsort(np.linalg.norm(vertices_uv - samples_uv[assign], axis=1))
    moved = []
    for v in order:
        if assign[v] in taken:
            moved.append(v)
        else:
            taken.add(int(assign[v]))
    for v in moved:
        d = np.linalg.norm(samples_uv - vertices_uv[v], axis=1)
        for s in np.argsort(d):
            if int(s) not in taken:
                assign[v] = s
                taken.add(int(s))
                break
    return assign


def test_hand_computed_two_by_two():
    vertices = np.array([[0.0, 0.0], [1.0, 0.0]])
    samples = np.array([[0.4, 0.0], [3.0, 0.0]])
    np.testing.assert_array_equal(match_closest(vertices, samples), [0, 0])     # a repeat
    np.testing.assert_array_equal(match_bipartite(vertices, samples, 2), [0, 1])
    # the alternative one-to-one assignment costs 2.6 + 0.6 = 3.2 > 0.4 + 2.0
    assert assignment_cost(vertices, samples, np.array([0, 1])) == pytest.approx(2.4)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bipartite_unique_and_cheaper_than_deduplicated_closest(seed):
    rng = np.random.default_rng(seed)
    g = np.linspace(0, 100, 10)
    vertices = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    samples = rng.uniform(0, 100, size=(180, 2))
    closest = match_closest(vertices, samples)
    bip = match_bipartite(vertices, samples, top_n=8)
    # closest matching repeats samples (and so misses others within reach) ...
    assert len(np.unique(closest)) < len(vertices)
    # ... bipartite does not
    assert len(np.unique(bip)) == len(vertices)
    dedup = dedup_closest(vertices, samples, closest)
    assert len(np.unique(dedup)) == len(vertices)
    assert assignment_cost(vertices, samples, bip) <= assignment_cost(vertices, samples, dedup) + 1e-9
    assert assignment_cost(vertices, samples, closest) <= assignment_cost(vertices, samples, bip)


def test_bipartite_stays_in_top_n_when_possible():
    rng = np.random.default_rng(3)
    vertices = rng.uniform(0, 50, size=(40, 2))
    samples = np.concatenate([vertices + rng.normal(0, 0.5, size=(40, 2)),
                              rng.uniform(0, 50, size=(60, 2))])
    bip = match_bipartite(vertices, samples, top_n=6)
    _, idx = top_n_candidates(vertices, samples, 6)
    assert all(bip[v] in idx[v] for v in range(len(vertices)))


def test_fewer_samples_than_vertices_falls_back_to_nearest():
    vertices = np.array([[0.0, 0], [1, 0], [2, 0]])
    samples = np.array([[0.1, 0], [2.1, 0]])
    a = match_bipartite(vertices, samples, 2)
    assert set(a[[0, 2]]) == {0, 1} and a[1] in (0, 1)


def test_match_switch():
    v = np.array([[0.0, 0.0], [1.0, 0.0]])
    s = np.array([[0.4, 0.0], [3.0, 0.0]])
    np.testing.assert_array_equal(match(v, s, 2, "closest"), [0, 0])
    np.testing.assert_array_equal(match(v, s, 2, "bipartite"), [0, 1])
    with pytest.raises(SphposeError):
        match(v, s, 2, "greedy")
