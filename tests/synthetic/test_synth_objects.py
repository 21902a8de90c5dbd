"""Built-in objects: sizes, and that every listed symmetry is true (shape and colour) and complete."""

from __future__ import annotations

import numpy as np
import pytest

from sphpose_cli.data.synthetic.objects import CATALOGUE, build_objects
from sphpose_cli.data.synthetic.primitives import find_symmetries, maps_onto_itself
from sphpose_cli.geometry.rotations import rotation_about
from sphpose_cli.data.synthetic.profiles import PROFILES
from sphpose_cli.geometry.rotations import axis_aligned_rotations

OBJECTS = {n: f() for n, f in CATALOGUE.items()}


def test_profiles_object_counts():
    assert len(PROFILES["small"].objects) >= 8 and len(PROFILES["paper"].objects) >= 8
    assert 5 <= len(PROFILES["mini"].objects) <= 8
    kinds = {n: OBJECTS[n].meta for n in PROFILES["small"].objects}
    assert any(m["symmetries_continuous"] for m in kinds.values())
    assert any(m["symmetries_discrete"] for m in kinds.values())
    assert OBJECTS["mug"].meta["symmetric"] is False and not OBJECTS["mug"].meta["symmetries_discrete"]


@pytest.mark.parametrize("name", list(CATALOGUE))
def test_ycb_sized(name):
    m = OBJECTS[name]
    ext = m.vertices.max(0) - m.vertices.min(0)
    assert 0.05 <= ext.max() <= 0.25, ext
    assert np.allclose((m.vertices.max(0) + m.vertices.min(0)) / 2, 0, atol=1e-9)  # bbox-centred
    assert m.faces.min() >= 0 and m.faces.max() < len(m.vertices)


@pytest.mark.parametrize("name", [n for n in CATALOGUE if OBJECTS[n].meta["symmetries_discrete"]])
def test_discrete_symmetries_map_model_onto_itself(name):
    m = OBJECTS[name]
    for S in m.meta["symmetries_discrete"]:
        assert np.allclose(S[:3, :3] @ S[:3, :3].T, np.eye(3)) and np.linalg.det(S[:3, :3]) > 0
        assert maps_onto_itself(m, S[:3, :3], S[:3, 3])  # vertices and colours


@pytest.mark.parametrize("name,expected", [("block", 7), ("foam_brick", 3), ("clamp", 1), ("drill", 0), ("mug", 0)])
def test_axis_aligned_symmetry_group_is_complete(name, expected):
    """Searching all 24 axis-permuting rotations finds exactly the declared group."""
    m = OBJECTS[name]
    found = find_symmetries(m, axis_aligned_rotations())
    assert len(found) == expected == len(m.meta["symmetries_discrete"])
    declared = m.meta["symmetries_discrete"]
    for R in found:
        assert any(np.allclose(R, S[:3, :3], atol=1e-9) for S in declared)


def test_a_wrong_symmetry_is_rejected():
    # a 90 deg turn of the 5 x 7.5 x 6 cm brick does not map it onto itself
    assert not maps_onto_itself(OBJECTS["foam_brick"], rotation_about("z", np.pi / 2))
    # the clamp's 180 deg flip about x swaps the jaws' sides
    assert not maps_onto_itself(OBJECTS["clamp"], rotation_about("x", np.pi))


@pytest.mark.parametrize("name", ["bowl", "can"])
def test_continuous_symmetry(name, rng):
    import trimesh

    m = OBJECTS[name]
    (sym,) = m.meta["symmetries_continuous"]
    assert np.allclose(sym["axis"], [0, 0, 1]) and np.allclose(sym["offset"], 0)
    # exact at the ring angles: vertex set and colours map onto themselves
    for k in (1, 5, 17):
        assert maps_onto_itself(m, rotation_about("z", 2 * np.pi * k / 64), tol=1e-9)
    # at any angle the rotated vertices lie on the surface (tessellation sag < 0.2 mm) ...
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    for a in rng.uniform(0, 2 * np.pi, 3):
        pts = m.vertices[rng.choice(len(m.vertices), 300, replace=False)] @ rotation_about("z", a).T
        _, dist, _ = trimesh.proximity.closest_point(tm, pts)
        assert dist.max() < 2e-4
    # ... and the colour depends on (radius, z) only: equal within each ring
    rings = m.colors.reshape(-1, 64, 3)
    assert np.all(rings == rings[:, :1])
    # not symmetric under a flip: top and bottom differ
    assert not maps_onto_itself(m, rotation_about("x", np.pi), tol=1e-6)


def test_print_box_texture_distinguishes_faces():
    """The print box has the shape symmetries of a box, but its faces' prints all differ."""
    m = OBJECTS["print_box"]
    tex = m.texture.astype(int)
    th, tw = tex.shape[:2]
    cells = [tex[(k // 3) * th // 2:(k // 3 + 1) * th // 2, (k % 3) * tw // 3:(k % 3 + 1) * tw // 3] for k in range(6)]
    for i in range(6):
        for j in range(i + 1, 6):
            assert np.abs(cells[i] - cells[j]).mean() > 20
    # each face's print is not invariant under its own 180 deg turn
    for c in cells:
        assert np.abs(c - c[::-1, ::-1]).mean() > 10


def test_build_objects_rejects_unknown():
    with pytest.raises(KeyError):
        build_objects(["bowl", "teapot"])
