"""The RGB-only translation fitted to the mask (model/silhouette.py): known poses recovered from
their own silhouettes, the score's value by hand, occluders."""

import numpy as np
import pytest

from sphpose_cli.geometry.camera import project
from sphpose_cli.geometry.rotations import random_rotations
from sphpose_cli.model.silhouette import (rasterise, rasterise_mesh, silhouette_score, silhouette_translation,
                                         silhouette_verified_pose)

K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])


def box_points(n=6000, size=(0.10, 0.06, 0.04), seed=0):
    """(n, 3) metres: uniform samples of a box's surface (area-weighted faces)."""
    rng = np.random.default_rng(seed)
    sx, sy, sz = size
    areas = np.array([sy * sz, sy * sz, sx * sz, sx * sz, sx * sy, sx * sy])
    face = rng.choice(6, n, p=areas / areas.sum())
    p = (rng.random((n, 3)) - 0.5) * np.array(size)
    axis, sign = face // 2, np.where(face % 2 == 0, -0.5, 0.5)
    p[np.arange(n), axis] = sign * np.array(size)[axis]
    return p


def mask_of(pts, R, t, shape=(240, 320)):
    return rasterise(project(pts @ R.T + t, K), shape, (0, 0))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_depth_and_shift_from_own_silhouette(seed):
    rng = np.random.default_rng(seed)
    pts = box_points(seed=seed)
    R = random_rotations(1, rng)[0]
    t = np.array([0.03, -0.02, 0.6])
    mask = mask_of(pts, R, t)
    start = t * np.array([1.0, 1.0, 1.3]) + np.array([0.01, 0.008, 0.0])   # 18 cm too far, ~6 px off
    fit, score = silhouette_translation(mask, K, pts, R, start)
    assert np.linalg.norm(fit - t) < 0.006                                  # 1 % of the depth
    assert score > 0.9
    off, _ = silhouette_translation(mask, K, pts, R, start, rounds=1, steps=2)   # z at the range's ends only
    assert np.linalg.norm(off - t) > np.linalg.norm(fit - t)


def test_score_by_hand():
    """A 2 × 2 silhouette, gains padded by one pixel (4 × 4): mask pixels +2, an occluder pixel
    −0.25, background −1; of the 3 × 3 shifts the one up and left covers 2 + 2 + 2 − 0.25."""
    sil = np.ones((2, 2), bool)
    gains = -np.ones((4, 4))
    gains[:2, :2] = [[2.0, 2.0], [2.0, -0.25]]
    sc, dr, dc = silhouette_score(sil, gains, 1)
    assert (sc, dr, dc) == (pytest.approx(5.75), -1, -1)
    gains[1, 1] = 2.0                                            # now the mask is the 2 × 2 block
    assert silhouette_score(sil, gains, 1) == (pytest.approx(8.0), -1, -1)


def test_occluder_costs_less_than_background():
    """Half the object hidden by a neighbour: the fit keeps the true depth instead of shrinking
    the silhouette onto the visible half, because the neighbour's pixels cost little."""
    pts = box_points()
    R, t = np.eye(3), np.array([0.0, 0.0, 0.5])
    full = mask_of(pts, R, t)
    cols = np.nonzero(full.any(0))[0]
    occ = np.zeros_like(full)
    occ[:, (cols.min() + cols.max()) // 2:] = True          # the right half is another object
    mask = full & ~occ
    fg = mask | occ
    with_fg, _ = silhouette_translation(mask, K, pts, R, t * np.array([1, 1, 1.2]), fg=fg)
    without, _ = silhouette_translation(mask, K, pts, R, t * np.array([1, 1, 1.2]), fg=None)
    assert abs(with_fg[2] - t[2]) < 0.015
    assert abs(without[2] - t[2]) > abs(with_fg[2] - t[2])


def test_empty_mask_keeps_start():
    t = np.array([0.0, 0.0, 0.5])
    out, score = silhouette_translation(np.zeros((240, 320), bool), K, box_points(), np.eye(3), t)
    assert np.array_equal(out, t) and score == -np.inf


def test_mask_verifies_rotation_hypotheses():
    """``silhouette_verified_pose``: against a wrong pipeline rotation (its translation fitted), the
    hypothesis whose silhouette is the mask's (the true one, listed second) is kept with its
    translation fitted; without hypotheses, or when none explains the mask better, the pipeline's
    pose is returned as given (index 0)."""
    rng = np.random.default_rng(3)
    pts = box_points(size=(0.12, 0.05, 0.03))
    R_true, R_wrong, R_other = random_rotations(3, rng)
    t = np.array([-0.02, 0.01, 0.7])
    mask = mask_of(pts, R_true, t)
    start = t * np.array([1.0, 1.0, 1.15])
    t_wrong, s_wrong = silhouette_translation(mask, K, pts, R_wrong, start)
    R, fit, j = silhouette_verified_pose(R_wrong, t_wrong, s_wrong, np.stack([R_other, R_true]), mask, K, pts)
    assert j == 2 and np.allclose(R, R_true)
    assert np.linalg.norm(fit - t) < 0.014                 # 2 % of the depth; the start is 10.5 cm off
    R0, t0, j0 = silhouette_verified_pose(R_wrong, t_wrong, s_wrong, np.zeros((0, 3, 3)), mask, K, pts)
    assert j0 == 0 and np.array_equal(R0, R_wrong) and np.array_equal(t0, t_wrong)
    t_true, s_true = silhouette_translation(mask, K, pts, R_true, start)
    R1, t1, j1 = silhouette_verified_pose(R_true, t_true, s_true, R_wrong[None], mask, K, pts)
    assert j1 == 0 and np.array_equal(R1, R_true) and np.array_equal(t1, t_true)


def _face_on_depth(pts, R, t, shape=(240, 320)):
    """(H, W) metres: the nearest posed point at each pixel it hits (0 elsewhere)."""
    x = pts @ R.T + t
    uv = np.rint(project(x, K)).astype(np.int64)
    depth = np.full(shape, np.inf)
    np.minimum.at(depth, (uv[:, 1], uv[:, 0]), x[:, 2])
    return np.where(np.isfinite(depth), depth, 0.0)


@pytest.mark.parametrize("icp_on", [False, True])
def test_mask_shift_slides_a_face_on_box_back_where_its_outline_is(icp_on):
    """A box seen face-on, placed 1 cm off sideways: its depth is as well explained as at the true
    place (ICP slides along the face freely), its outline is not; ``model.mask_shift`` moves it back
    at its depth, and ICP after it keeps it there."""
    from sphpose_cli.config import load_config
    from sphpose_cli.geometry.camera import depth_to_points
    from sphpose_cli.model.poses import mask_shifted_pose

    pts = box_points(n=8000)
    R, t = np.eye(3), np.array([0.0, 0.0, 0.6])
    mask = mask_of(pts, R, t)
    obs, _ = depth_to_points(_face_on_depth(pts, R, t), K, mask)
    start = t + np.array([0.01, -0.006, 0.0])                              # ~5 px and ~3 px off, along the face
    cfg = load_config("mini", overrides=["model.mask_shift=0.3", f"model.icp={str(icp_on).lower()}"])
    R1, t1 = mask_shifted_pose(mask, K, obs, pts, R, start, cfg, None)
    assert np.linalg.norm(t1 - t) < 0.0015 < 0.01
    assert abs(t1[2] - t[2]) < 0.001 and np.allclose(R1, R, atol=0.02)
    cfg.model.mask_shift = 0.01                                             # a shift cap below the offset: part way
    _, t2 = mask_shifted_pose(mask, K, obs, pts, R, start, cfg, None)
    assert np.linalg.norm(t1 - t) < np.linalg.norm(t2 - t)


def test_posenet_shifts_every_depth_detection_only_with_the_key(tiny, monkeypatch):
    """Through ``PoseNet.predict``: with ``model.mask_shift`` and depth every detection's final pose goes
    through the shift, given the segmentation's foreground (which holds its mask) and its masked depth
    points; without the key, or without depth, none does."""
    import torch

    import sphpose_cli.model.poses as poses
    from sphpose_cli.config import with_inference_overrides
    from sphpose_cli.model.network import build_model

    torch.manual_seed(0)
    net = build_model(tiny.config(), tiny.meta())
    batch = tiny.batch()
    calls = []
    real = poses.mask_shifted_pose

    def spy(mask, K, obs, model_pts, R, t, cfg, fg, model_nrm=None, mesh=None):
        assert fg is not None and fg.shape == mask.shape and fg[mask].all()
        assert obs.shape == (int(mask.sum()), 3)          # the masked depth, every pixel valid here
        calls.append(cfg.model.mask_shift)
        return real(mask, K, obs, model_pts, R, t, cfg, fg, model_nrm, mesh)

    monkeypatch.setattr(poses, "mask_shifted_pose", spy)
    for sets, depth, want in ((["model.mask_shift=0.15"], True, 4), ([], True, 0), (["model.mask_shift=0.15"], False, 0)):
        calls.clear()
        net.cfg = with_inference_overrides(tiny.config(), sets)
        net.cfg.model.oracle_masks = True
        net.predict(batch["rgb"], batch["depth"] if depth else None, batch["K"], batch["instances"])
        assert calls == [0.15] * want


# ---------------------------------------------------------------- the mesh's silhouette (session 31)


def test_rasterise_mesh_by_hand():
    """The pixel-centre rule, edges included: a square of two triangles with corners on pixel centres
    (0, 0) and (3, 2) covers those 4 × 3 centres; a triangle whose corners lie between centres covers
    exactly the centres inside it (checked by hand below); a window's origin shifts it."""
    uv = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]])
    sq = np.array([[0, 1, 2], [0, 2, 3]])
    assert rasterise_mesh(uv, sq, (4, 5), (0, 0)).astype(int).tolist() == [
        [1, 1, 1, 1, 0], [1, 1, 1, 1, 0], [1, 1, 1, 1, 0], [0, 0, 0, 0, 0]]
    # corners (0.5, 0.5), (4.5, 0.5), (0.5, 3.5): centres (c, r) with c ≥ 1, r ≥ 1, c + 4/3 r ≤ 4.5 + 2/3
    tri = np.array([[0.5, 0.5], [4.5, 0.5], [0.5, 3.5]])
    got = rasterise_mesh(tri, np.array([[0, 1, 2]]), (4, 5), (0, 0))
    want = np.zeros((4, 5), bool)
    for r in range(4):
        for c in range(5):
            want[r, c] = c >= 0.5 and r >= 0.5 and 3 * (c - 0.5) + 4 * (r - 0.5) <= 12
    assert np.array_equal(got, want) and got.sum() == 6
    shifted = rasterise_mesh(uv + [10.0, 20.0], sq, (4, 5), (20, 10))     # (row, column) origin
    assert np.array_equal(shifted, rasterise_mesh(uv, sq, (4, 5), (0, 0)))
    assert not rasterise_mesh(uv + 100.0, sq, (4, 5), (0, 0)).any()       # outside the window


def _cast(mesh_v, faces, shape, origin):
    """The renderers' rule by ray casting (trimesh, numpy intersector): one ray per pixel centre."""
    import trimesh
    from trimesh.ray.ray_triangle import RayMeshIntersector

    h, w = shape
    rr, cc = np.mgrid[origin[0]:origin[0] + h, origin[1]:origin[1] + w]
    d = np.stack([cc.ravel(), rr.ravel(), np.ones(cc.size)], 1) @ np.linalg.inv(K).T
    hit = RayMeshIntersector(trimesh.Trimesh(mesh_v, faces, process=False)).intersects_any(np.zeros_like(d), d)
    return hit.reshape(shape)


@pytest.mark.parametrize("shape_name", ["box", "torus"])
def test_rasterise_mesh_is_the_ray_casters_silhouette(shape_name):
    """Posed at random, a convex box and a torus (a hole through it) projected and rasterised cover
    exactly the pixels whose centre's ray hits the mesh."""
    import trimesh

    mesh = (trimesh.creation.box((0.12, 0.06, 0.04)) if shape_name == "box"
            else trimesh.creation.torus(0.05, 0.015, major_sections=24, minor_sections=12))
    rng = np.random.default_rng(4)
    for R in random_rotations(3, rng):
        v = mesh.vertices @ R.T + np.array([0.013, -0.021, 0.55])
        uv = project(v, K)
        (c0, r0), (c1, r1) = np.floor(uv.min(0)).astype(int) - 1, np.ceil(uv.max(0)).astype(int) + 1
        shape, origin = (r1 - r0 + 1, c1 - c0 + 1), (r0, c0)
        got = rasterise_mesh(uv, mesh.faces, shape, origin)
        assert got.sum() > 500
        assert np.array_equal(got, _cast(v, mesh.faces, shape, origin))


@pytest.mark.parametrize("seed", [0, 1])
def test_mesh_silhouette_recovers_the_pose_the_points_miss(seed):
    """A box's mask drawn as a renderer draws it (its mesh, pixel centres): the fit that draws the mesh
    the same way puts the translation within 2 mm (0.3 % of the depth); the surface points' pixels,
    one point per pixel centre's square, cover a larger silhouette and miss by more."""
    import trimesh

    mesh = trimesh.creation.box((0.10, 0.06, 0.04))
    rng = np.random.default_rng(seed)
    R = random_rotations(1, rng)[0]
    t = np.array([0.03, -0.02, 0.6])
    uv = project(mesh.vertices @ R.T + t, K)
    mask = rasterise_mesh(uv, mesh.faces, (240, 320), (0, 0))
    start = t * np.array([1.0, 1.0, 1.3]) + np.array([0.01, 0.008, 0.0])
    fit_mesh, score = silhouette_translation(mask, K, mesh.vertices, R, start, faces=mesh.faces)
    fit_pts, _ = silhouette_translation(mask, K, box_points(size=(0.10, 0.06, 0.04), seed=seed), R, start)
    assert np.linalg.norm(fit_mesh - t) < 0.002 and score > 0.97
    assert np.linalg.norm(fit_pts - t) > np.linalg.norm(fit_mesh - t)


def test_meta_reads_meshes_from_the_dataset_never_from_a_checkpoint(tmp_path):
    """The synthetic objects' meshes are in a dataset's meta (metres, triangles, as the reader gives them),
    not in its checkpoint dict: read back, a meta has none until ``with_meshes`` reads the same from the
    dataset; a point cloud has no triangles, and no mesh."""
    from types import SimpleNamespace

    from sphpose_cli.data.bop import BopDataset
    from sphpose_cli.data.synthetic.prepare import prepare_synthetic
    from sphpose_cli.model.meta import DatasetMeta, model_meshes

    prepare_synthetic(tmp_path / "ds", "mini", seed=7, limit_frames=1, limit_scenes=1, noise=False)
    ds = BopDataset(tmp_path / "ds")
    meta = DatasetMeta.from_dataset(ds, num_points=100)
    for i in meta.obj_ids:
        v, f = meta.mesh(i)
        np.testing.assert_allclose(v, ds.model(i).vertices, atol=1e-6)      # metres, as the reader's
        assert f.dtype == np.int32 and np.array_equal(f, ds.model(i).faces)
    assert "model_meshes" not in meta.to_dict()
    back = DatasetMeta.from_dict(meta.to_dict())
    assert back.mesh(meta.obj_ids[0]) is None
    assert back.with_meshes(ds) is back
    for i in meta.obj_ids:
        assert np.array_equal(back.mesh(i)[0], meta.mesh(i)[0]) and np.array_equal(back.mesh(i)[1], meta.mesh(i)[1])
    cloud = SimpleNamespace(vertices=np.eye(3), faces=None)
    fake = SimpleNamespace(obj_ids=[2], model=lambda i: cloud)
    assert model_meshes(fake)[2][1].shape == (0, 3)
    assert DatasetMeta(obj_ids=[2], names=["c"], symmetric=[False], model_points={}, keypoints={}, diameters_m={},
                       mean_depth_m=0.5, image_size=(4, 4), model_meshes=model_meshes(fake)).mesh(2) is None


def test_posenet_draws_the_mesh_only_with_the_key(tiny, monkeypatch):
    """Through ``PoseNet.predict`` without depth: with ``model.silhouette_raster=mesh`` every fit to the
    mask draws the object's mesh (its vertices and triangles handed over), with ``points`` none does,
    and a meta without meshes falls back to the points."""
    import torch
    import trimesh

    import sphpose_cli.model.poses as poses
    from sphpose_cli.config import with_inference_overrides
    from sphpose_cli.model.network import build_model

    torch.manual_seed(0)
    meta = tiny.meta()
    net = build_model(tiny.config(), meta)
    boxes = {i: trimesh.creation.box(2 * np.abs(meta.model_points[i]).max(0)) for i in meta.obj_ids}
    batch = tiny.batch()
    calls = []
    real = poses.silhouette_translation

    def spy(mask, K, pts, R, t, fg=None, faces=None, **kw):
        calls.append(None if faces is None else (len(pts), len(faces)))
        return real(mask, K, pts, R, t, fg=fg, faces=faces, **kw)

    monkeypatch.setattr(poses, "silhouette_translation", spy)
    for raster, meshes, want in (("mesh", True, (8, 12)), ("points", True, None), ("mesh", False, None)):
        calls.clear()
        meta.model_meshes = {i: (b.vertices.astype(np.float32), b.faces.astype(np.int32))
                             for i, b in boxes.items()} if meshes else None
        net.cfg = with_inference_overrides(tiny.config(), ["model.rgb_translation=silhouette", "model.use_depth=false",
                                                           f"model.silhouette_raster={raster}"])
        net.cfg.model.oracle_masks = True
        net.predict(batch["rgb"], None, batch["K"], batch["instances"])
        assert calls == [want] * 4
