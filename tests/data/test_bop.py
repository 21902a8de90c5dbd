"""BOP reader/writer round trips: mm at the boundary, metres inside."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sphpose_cli.data.bop import (BopDataset, CameraInfo, GtInstance, dumps_bop_json, gt_info_from_masks,
                                  object_info_from_points, write_camera_json, write_models_info, write_scene)
from sphpose_cli.data.manifest import Manifest, ManifestObject
from sphpose_cli.data.ply import PlyData, read_ply, write_ply
from sphpose_cli.errors import InputError
from sphpose_cli.geometry.rotations import random_rotations


def _cube(size_m=0.1):
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64) * size_m / 2
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, f


def make_dataset(root, rng, manifest=True):
    v, f = _cube()
    write_ply(root / "models" / "obj_000001.ply", PlyData(v * 1000.0, f))
    write_ply(root / "models" / "obj_000002.ply", PlyData(v * 2000.0, f), binary=False)
    infos = [object_info_from_points(1, "cube", v), object_info_from_points(2, "big", v * 2)]
    infos[0].symmetries_discrete = [np.diag([-1.0, -1.0, 1.0, 1.0])]
    write_models_info(root, infos)
    K = np.array([[500.0, 0, 80], [0, 500.0, 60], [0, 0, 1]])
    write_camera_json(root, K, 160, 120, 0.1)
    Rs = random_rotations(3, rng)
    gt = {0: [GtInstance(1, Rs[0], np.array([0.01, -0.02, 0.7])), GtInstance(2, Rs[1], np.array([0.0, 0.05, 0.9]))],
          3: [GtInstance(2, Rs[2], np.array([0.1, 0.0, 1.1]))]}
    write_scene(root / "test" / "000048", gt, {0: CameraInfo(K, 0.1), 3: CameraInfo(K, 0.1)})
    if manifest:
        Manifest([ManifestObject(2, "big"), ManifestObject(1, "cube", True)], name="t").save(root)
    return gt, K


def test_round_trip_metres_and_mm(tmp_path, rng):
    gt, K = make_dataset(tmp_path, rng)
    raw = json.loads((tmp_path / "test" / "000048" / "scene_gt.json").read_text())
    assert raw["0"][0]["cam_t_m2c"] == pytest.approx([10.0, -20.0, 700.0])  # mm in the file
    ds = BopDataset(tmp_path)
    assert ds.obj_ids == [2, 1]  # manifest order
    assert ds.name(1) == "cube" and ds.symmetric_obj_ids == [1]
    got = ds.scene_gt("test", 48)
    assert list(got) == [0, 3]
    np.testing.assert_allclose(got[0][0].t_m2c, gt[0][0].t_m2c, atol=1e-12)
    np.testing.assert_allclose(got[0][1].R_m2c, gt[0][1].R_m2c, atol=1e-12)
    cam = ds.scene_camera("test", 48)[3]
    np.testing.assert_allclose(cam.K, K)
    assert cam.depth_scale == 0.1
    np.testing.assert_allclose(ds.model_points(1).max(0), [0.05, 0.05, 0.05], atol=1e-7)
    np.testing.assert_allclose(ds.model_points(2).max(0), [0.1, 0.1, 0.1], atol=1e-6)  # ascii ply
    assert ds.objects[1].diameter_m == pytest.approx(np.sqrt(3) * 0.1)
    np.testing.assert_allclose(ds.objects[1].symmetries_discrete[0], np.diag([-1.0, -1, 1, 1]))
    assert ds.frames("test") == [(48, 0), (48, 3)]


def test_plain_bop_without_manifest(tmp_path, rng):
    make_dataset(tmp_path, rng, manifest=False)
    ds = BopDataset(tmp_path)
    assert ds.obj_ids == [1, 2] and ds.name(2) == "obj_000002"
    assert ds.symmetric_obj_ids == [1]  # from symmetries_discrete
    assert ds.split_role("test") == ["test"] and ds.split_role("train") == []


def test_models_eval_preferred(tmp_path, rng):
    make_dataset(tmp_path, rng)
    pts = rng.normal(size=(50, 3)) * 10.0
    write_ply(tmp_path / "models_eval" / "obj_000001.ply", PlyData(pts))
    ds = BopDataset(tmp_path)
    np.testing.assert_allclose(ds.model_points(1), pts / 1000.0, atol=1e-6)


def test_not_bop_is_input_error(tmp_path):
    with pytest.raises(InputError, match="not a BOP dataset"):
        BopDataset(tmp_path)
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "models_info.json").write_text("{\n  \"1\": {\"diameter\": 1.0},\n oops")
    with pytest.raises(InputError, match=r"models_info.json:3"):
        BopDataset(tmp_path)


def test_bop_json_style_one_line_per_key():
    text = dumps_bop_json({"10": [1, 2], "2": {"a": 1.5}})
    assert text.splitlines() == ["{", '  "2": {"a": 1.5},', '  "10": [1, 2]', "}"]


def test_gt_info_from_masks():
    full = np.zeros((10, 12), bool)
    full[2:6, 3:9] = True
    vis = full.copy()
    vis[2:4, :] = False
    valid = np.ones_like(full)
    valid[5, 3] = False
    info = gt_info_from_masks(full, vis, valid)
    assert info["bbox_obj"] == [3, 2, 6, 4] and info["bbox_visib"] == [3, 4, 6, 2]
    assert info["px_count_all"] == 24 and info["px_count_visib"] == 12 and info["px_count_valid"] == 11
    assert info["visib_fract"] == 0.5
    assert gt_info_from_masks(full & False, full & False)["bbox_visib"] == [-1, -1, -1, -1]


def test_ply_linemod_style_ascii(tmp_path):
    text = ("ply\nformat ascii 1.0\ncomment VCGLIB generated\nelement vertex 3\nproperty float x\n"
            "property float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\n"
            "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
            "1.5 2 3 0 0 1 255 0 0 255 \n4 5 6 0 0 1 0 255 0 255 \n7 8 9 0 0 1 0 0 255 255 \n3 0 1 2 \n")
    p = tmp_path / "obj_01.ply"
    p.write_text(text)
    ply = read_ply(p)
    np.testing.assert_allclose(ply.vertices[0], [1.5, 2, 3])
    assert ply.faces.tolist() == [[0, 1, 2]] and ply.colors[1].tolist() == [0, 255, 0]


def test_ply_polygons_become_triangle_fans(tmp_path):
    """A quad and a triangle in one face list: the quad as the fan (0, 1, 2), (0, 2, 3), the triangle as
    it is (what the mesh silhouette, ``meta.model_meshes``, relies on)."""
    text = ("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
            "0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 2 0\n4 0 1 2 3\n3 2 3 4\n")
    p = tmp_path / "quad.ply"
    p.write_text(text)
    assert read_ply(p).faces.tolist() == [[0, 1, 2], [0, 2, 3], [2, 3, 4]]


def test_atomic_write_mode_follows_umask(tmp_path):
    import os

    from sphpose_cli.utils.atomic import write_text

    old = os.umask(0o022)
    try:
        write_text(tmp_path / "a.json", "{}")
    finally:
        os.umask(old)
    # the mode is fixed at import from the process umask; it must not be mkstemp's 0600
    assert (tmp_path / "a.json").stat().st_mode & 0o044


def test_scene_gt_info_is_read_once_and_checked(tmp_path, rng, monkeypatch):
    """The loader asks for scene_gt_info.json every frame: it is parsed once per dataset; a scene
    without it reads as {}; an entry that is not a list is an InputError naming the file."""
    import sphpose_cli.data.bop as bop

    make_dataset(tmp_path, rng)
    scene = tmp_path / "test" / "000048"
    (scene / "scene_gt_info.json").write_text(json.dumps({"0": [{"visib_fract": 0.5}, {"visib_fract": 1.0}],
                                                          "3": [{"visib_fract": 0.25}]}))
    calls = []
    real = bop.load_json
    monkeypatch.setattr(bop, "load_json", lambda p: calls.append(p.name) or real(p))
    ds = BopDataset(tmp_path)
    calls.clear()
    for _ in range(3):
        info = ds.scene_gt_info("test", 48)
    assert info[3][0]["visib_fract"] == 0.25 and len(info[0]) == 2
    assert calls == ["scene_gt_info.json"]
    (scene / "scene_gt_info.json").write_text(json.dumps({"0": {"visib_fract": 0.5}}))
    with pytest.raises(InputError, match="scene_gt_info.json.*expected a list per image, got dict"):
        BopDataset(tmp_path).scene_gt_info("test", 48)
    (scene / "scene_gt_info.json").unlink()
    ds = BopDataset(tmp_path)
    assert ds.scene_gt_info("test", 48) == {}
    assert ds._cache[("info", "test", 48)] == {}     # the absence is cached too: no stat a frame
