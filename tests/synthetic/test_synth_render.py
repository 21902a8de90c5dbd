"""Renderer: projection matrix, GL against the embree ray-casting oracle, overlay."""

from __future__ import annotations

import numpy as np
import pytest

from sphpose_cli.data.synthetic.objects import build_objects
from sphpose_cli.data.synthetic.raycast import EmbreeRenderer, pixel_rays
from sphpose_cli.data.synthetic.render import Instance, egl_available, gl_projection, make_renderer
from sphpose_cli.data.synthetic.scenes import random_rotation

K = np.array([[140.0, 0, 70.3], [0, 141.0, 52.8], [0, 0, 1]])
W, H = 150, 110

needs_egl = pytest.mark.skipif(not egl_available(), reason="no EGL context (Mesa EGL missing)")


def test_gl_projection_maps_pixel_centres():
    """A camera point projecting to pixel (u, v) lands at the centre of column u, row (H-1-v) in GL."""
    P = gl_projection(K, W, H, 0.1, 10.0)
    for u, v, z in [(0, 0, 0.5), (W - 1, H - 1, 2.0), (70.3, 52.8, 1.0), (12, 99, 0.7)]:
        x = np.array([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z, 1.0])
        c = P @ x
        ndc = c[:3] / c[3]
        win_x, win_y = (ndc[0] + 1) / 2 * W, (ndc[1] + 1) / 2 * H
        assert win_x == pytest.approx(u + 0.5) and win_y == pytest.approx(H - 1 - v + 0.5)
    assert (P @ [0, 0, 0.1, 1])[2] / 0.1 == pytest.approx(-1) and (P @ [0, 0, 10, 1])[2] / 10 == pytest.approx(1)


def test_pixel_rays_through_pixel_centres():
    d = pixel_rays(K, W, H).reshape(H, W, 3)
    uv = d @ K.T
    assert np.allclose(uv[7, 3], [3, 7, 1]) and np.allclose(uv[0, 0], [0, 0, 1])


def _scene(seed=0):
    rng = np.random.default_rng(seed)
    meshes = build_objects(["bowl", "clamp", "print_box", "drill", "mug"])
    insts = [Instance(m.name, random_rotation(rng), np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.07, 0.07),
                                                             rng.uniform(0.55, 0.8)])) for m in meshes]
    return meshes, insts


@needs_egl
def test_gl_matches_embree_ray_casting():
    """Same scene, two renderers: ids, depth and full masks agree (catches cx/cy sign slips)."""
    meshes, insts = _scene()
    outs = []
    for r in (make_renderer(W, H, "gl"), EmbreeRenderer(W, H)):
        for m in meshes:
            r.add_mesh(m.name, m)
        outs.append(r.render(K, insts))
        r.close()
    a, b = outs
    assert (a.inst >= 0).sum() > 1500
    assert (a.inst == b.inst).mean() > 0.999  # only silhouette ties may differ
    both = (a.inst >= 0) & (a.inst == b.inst)
    dz = np.abs(a.depth_m - b.depth_m)[both]
    assert np.median(dz) < 1e-5 and np.percentile(dz, 99) < 5e-4
    assert (a.full_masks == b.full_masks).mean() > 0.999
    # visible masks lie inside full masks
    for i in range(len(insts)):
        assert not np.any((a.inst == i) & ~a.full_masks[i])


def test_embree_depth_is_exact_on_a_plane():
    """A fronto-parallel square at z = 0.5 m: depth 0.5 everywhere it covers, ids 0."""
    from sphpose_cli.data.synthetic.mesh import Mesh

    sq = Mesh(np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float), np.array([[0, 1, 2], [0, 2, 3]]))
    r = EmbreeRenderer(W, H)
    r.add_mesh("sq", sq)
    out = r.render(K, [Instance("sq", np.eye(3), np.array([0, 0, 0.5]))])
    assert np.all(out.inst == 0) and np.allclose(out.depth_m, 0.5, atol=1e-6)


def test_overlay_draws_model_over_image():
    from sphpose_cli.data.synthetic.overlay import render_overlay

    meshes, insts = _scene(1)
    img = np.full((H, W, 3), 20, np.uint8)
    over = render_overlay(img, meshes[:2], [(i.R_m2c, i.t_m2c) for i in insts[:2]], K)
    assert over.shape == img.shape and over.dtype == np.uint8
    changed = np.any(over != img, axis=2)
    assert 100 < changed.sum() < H * W
    # pixels far from every projected model vertex stay untouched
    from sphpose_cli.geometry.camera import project, transform_points

    uv = np.concatenate([project(transform_points(m.vertices, i.R_m2c, i.t_m2c), K) for m, i in zip(meshes[:2], insts[:2])])
    lo, hi = np.floor(uv.min(0)).astype(int) - 3, np.ceil(uv.max(0)).astype(int) + 3
    outside = np.ones((H, W), bool)
    outside[max(lo[1], 0):hi[1] + 1, max(lo[0], 0):hi[0] + 1] = False
    assert not changed[outside].any()


def test_falls_back_to_embree_with_a_note(monkeypatch, capsys):
    import sphpose_cli.data.synthetic.render as render

    def broken(*a, **k):
        raise RuntimeError("eglGetDisplay failed")

    monkeypatch.setattr(render, "GLRenderer", broken)
    monkeypatch.setattr(render, "_NOTED", False)
    monkeypatch.delenv("SPHPOSE_RENDERER", raising=False)
    r = render.make_renderer(W, H)
    assert r.name == "embree"
    assert "embree" in capsys.readouterr().err
    with pytest.raises(RuntimeError):
        render.make_renderer(W, H, "gl")
