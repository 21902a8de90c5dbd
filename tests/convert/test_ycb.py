"""prepare ycb: a fixture in the real PoseCNN layout, converted and read back with BopDataset."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from scipy.io import loadmat, savemat

import ycb_fixtures as yf
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.convert.models import ycbv_offset_mm
from sphpose_cli.data.convert.ycb import prepare_ycb
from sphpose_cli.data.convert.ycb_source import parse_meta, read_points_xyz
from sphpose_cli.data.images import read_mask, read_rgb
from sphpose_cli.data.ply import read_ply
from sphpose_cli.errors import InputError


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    root = tmp_path_factory.mktemp("ycb")
    truth = yf.make_ycb(root / "src", np.random.default_rng(1), syn=2)
    report = prepare_ycb(root / "src", root / "out", syn=True)
    return root, truth, report


def _where(key):
    v, f = key.split("/")
    if v == "syn":
        return "train_synt", int(f) // 1000, int(f) % 1000
    return ("test" if int(v) == 48 else "train_real"), int(v), int(f)


def test_round_trip_poses_K_depth_masks(converted):
    root, truth, _ = converted
    ds = BopDataset(root / "out")
    for key, tr in truth.frames.items():
        split, scene, im = _where(key)
        gts = ds.scene_gt(split, scene)[im]
        assert [g.obj_id for g in gts] == tr["cls"]  # obj_id = classes.txt line = cls_indexes
        for g, P in zip(gts, tr["poses"]):
            np.testing.assert_array_equal(g.R_m2c, P[:, :3])
            np.testing.assert_allclose(g.t_m2c, P[:, 3], rtol=0, atol=1e-12)
        cam = ds.scene_camera(split, scene)[im]
        np.testing.assert_array_equal(cam.K, tr["K"])
        assert cam.depth_scale == pytest.approx(0.1)  # 1000 / factor_depth 10000
        np.testing.assert_allclose(ds.read_depth_m(split, scene, im), tr["depth"] / 10000.0, rtol=1e-6)
        for gid, c in enumerate(tr["cls"]):
            np.testing.assert_array_equal(read_mask(ds.mask_path(split, scene, im, gid)), tr["label"] == c)
        info = ds.scene_gt_info(split, scene)[im][0]
        assert info["px_count_visib"] == int((tr["label"] == tr["cls"][0]).sum())
        assert "visib_fract" not in info  # no amodal masks in YCB-Video: not guessed


def test_second_camera_for_videos_from_60(converted):
    root, truth, _ = converted
    cams = BopDataset(root / "out").scene_camera("train_real", 60)
    # frame 1 has no intrinsic_matrix in its meta.mat: the CMU camera K2 is used
    np.testing.assert_array_equal(cams[1].K, yf.K2)
    np.testing.assert_array_equal(BopDataset(root / "out").scene_camera("train_real", 0)[1].K, yf.K1)


def test_images_are_links_not_copies(converted):
    root, _, _ = converted
    rgb = root / "out" / "train_real" / "000000" / "rgb" / "000001.png"
    assert rgb.is_symlink()
    assert os.path.samefile(rgb, root / "src" / "data" / "0000" / "000001-color.png")
    assert (root / "out" / "train_real" / "000000" / "depth" / "000001.png").is_symlink()


def test_rgba_syn_colour_and_syn_ids(converted):
    root, truth, _ = converted
    ds = BopDataset(root / "out")
    assert ds.image_ids("train_synt", 0) == [0, 1]
    rgb = read_rgb(ds.rgb_path("train_synt", 0, 1))
    assert rgb.shape == (480, 640, 3)  # RGBA source, alpha dropped by the reader
    np.testing.assert_array_equal(rgb[..., 1], 90)  # cv2 wrote B=label*10, G=90, R=0 (BGRA)
    np.testing.assert_array_equal(rgb[..., 0], 0)
    np.testing.assert_array_equal(ds.scene_camera("train_synt", 0)[0].K, yf.K1)


def test_single_object_frames_matlab_style(converted):
    root, truth, _ = converted
    meta = loadmat(str(root / "src" / "data" / "0000" / "000003-meta.mat"))
    assert meta["poses"].shape == (3, 4)  # the trap is really in the fixture
    gts = BopDataset(root / "out").scene_gt("train_real", 0)[3]
    assert [g.obj_id for g in gts] == [13]
    np.testing.assert_array_equal(gts[0].R_m2c, truth.frames["0000/000003"]["poses"][0][:, :3])


def test_parse_meta_accepts_squeezed_fields(tmp_path):
    P = np.concatenate([np.eye(3), [[0.1], [0.0], [0.8]]], 1)
    for cls in (np.array(5), 5, np.array([[5]]), np.array([5.0])):
        c, poses, f, K = parse_meta({"cls_indexes": cls, "poses": P, "factor_depth": 10000}, tmp_path, 21)
        assert c == [5] and poses.shape == (1, 3, 4) and f == 10000 and K is None
    c, poses, _, _ = parse_meta({"cls_indexes": [[1], [2]], "poses": np.stack([P, P], 2),
                                 "factor_depth": [[10000.0]]}, tmp_path, 21)
    assert c == [1, 2] and poses.shape == (2, 3, 4)
    with pytest.raises(InputError, match=r"poses of shape \(3, 4, 2\), expected \(3, 4, 3\)"):
        parse_meta({"cls_indexes": [1, 2, 3], "poses": np.stack([P, P], 2), "factor_depth": 1e4}, tmp_path, 21)
    with pytest.raises(InputError, match="class index 22 out of range 1..21"):
        parse_meta({"cls_indexes": [22], "poses": P, "factor_depth": 1e4}, tmp_path, 21)


def test_keyframe_order_and_symmetric_set(converted):
    root, truth, _ = converted
    man = json.loads((root / "out" / "dataset.json").read_text())
    assert man["frame_lists"]["keyframe"] == [[48, 3], [48, 2], [48, 1]]  # keyframe.txt order, not sorted
    names = {o["obj_id"]: o["name"] for o in man["objects"]}
    assert [names[i] for i in man["symmetric_obj_ids"]] == list(yf.CLASSES[i - 1] for i in (13, 16, 19, 20, 21))
    assert man["symmetric_obj_ids"] == [13, 16, 19, 20, 21]  # not BOP's 8
    assert man["splits"] == {"train": ["train_real", "train_synt"], "val": [], "test": ["test"]}
    assert "t_bop = 1000*t_orig - R*v" in man["model_frame"]
    assert BopDataset(root / "out").symmetric_obj_ids == [13, 16, 19, 20, 21]


def test_missing_frame_tolerated_and_reported(converted):
    _, _, report = converted
    assert report.missing == [{"split": "train_real", "frame": "0000/000099"}]
    assert report.bad == []


def test_models_mm_and_eval_points(converted):
    root, truth, _ = converted
    ds = BopDataset(root / "out")
    for i, name in enumerate(yf.CLASSES, 1):
        pts = truth.points[name]
        got = ds.model_points(i)  # models_eval/, back in metres
        np.testing.assert_allclose(got, pts, atol=1e-6)  # the last point too (file had no final newline)
        mesh = read_ply(ds.model_path(i))
        assert np.abs(mesh.vertices).max() > 20  # mm
        assert mesh.uv is not None and mesh.texture_file == f"obj_{i:06d}.png"
    half = np.array([0.03, 0.04, 0.05])
    assert ds.objects[1].diameter_m == pytest.approx(2 * np.linalg.norm(half))  # cube mesh diagonal


def test_points_xyz_without_final_newline(tmp_path):
    p = tmp_path / "points.xyz"
    p.write_text("0.1 0.2 0.3\n0 0 0\n1 0 0\n0 1 0\n-0.012345 0.5 0.654321")
    pts = read_points_xyz(p)
    np.testing.assert_array_equal(pts[-1], [-0.012345, 0.5, 0.654321])  # DenseFusion would lose the '1'
    p.write_text("10 20 30\n0 0 0\n100 0 0\n0 100 0\n")
    with pytest.raises(InputError, match="looks like mm"):
        read_points_xyz(p)


def test_bop_ycbv_frame_relation():
    """p_bop = 1000 p + v and t_bop = 1000 t - R v give the same camera points (mm)."""
    rng = np.random.default_rng(3)
    lo, hi = [-0.02, -0.05, -0.1], [0.04, 0.03, 0.08]
    pts = np.concatenate([rng.uniform(lo, hi, (30, 3)), [lo, hi]])
    v = ycbv_offset_mm(pts)
    np.testing.assert_allclose(v, [-10.0, 10.0, 10.0], atol=1e-9)  # -(bbox centre (10, -10, -10) mm)
    R, t = yf.rotation(rng), np.array([0.1, -0.05, 0.9])
    cam_orig = 1000.0 * (pts @ R.T + t)
    cam_bop = (1000.0 * pts + v) @ R.T + (1000.0 * t - R @ v)
    np.testing.assert_allclose(cam_bop, cam_orig, atol=1e-9)
    lo, hi = (1000 * pts + v).min(0), (1000 * pts + v).max(0)
    np.testing.assert_allclose(lo + hi, 0.0, atol=1e-9)  # bbox centred, as BOP ycbv


def test_meta_reader_skips_vertmap_and_matches_scipy(tmp_path):
    from sphpose_cli.data.convert.ycb_source import load_meta

    P = np.random.default_rng(0).normal(size=(3, 4, 2))
    for compress in (True, False):
        p = tmp_path / f"m{compress}.mat"
        savemat(str(p), {"vertmap": np.ones((48, 64, 3), np.float32), "cls_indexes": np.array([[3.0], [7.0]]),
                         "poses": P, "factor_depth": np.array([[10000.0]]), "center": np.zeros((2, 2))},
                do_compression=compress)
        got, ref = load_meta(p), loadmat(str(p))
        assert "vertmap" not in got and "center" not in got
        for k in ("cls_indexes", "poses", "factor_depth"):
            np.testing.assert_array_equal(got[k], ref[k])
    (tmp_path / "bad.mat").write_bytes(b"MATLAB 5.0 MAT-file" + b"\0" * 300)
    with pytest.raises(InputError, match="cannot read MATLAB file"):
        load_meta(tmp_path / "bad.mat")


def test_fast_gt_info_equals_bop_reference():
    from sphpose_cli.data.bop import gt_info_from_masks
    from sphpose_cli.data.convert.common import gt_info_fast

    rng = np.random.default_rng(9)
    for _ in range(5):
        full = np.zeros((48, 64), bool)
        y, x = rng.integers(0, 40), rng.integers(0, 50)
        full[y:y + rng.integers(1, 8), x:x + rng.integers(1, 14)] = True
        vis = full & (rng.random(full.shape) > 0.3)
        valid = rng.random(full.shape) > 0.2
        assert gt_info_fast(full, vis, valid) == gt_info_from_masks(full, vis, valid)
    empty = np.zeros((4, 4), bool)
    assert gt_info_fast(empty, empty, None) == gt_info_from_masks(empty, empty, None)
    part = gt_info_fast(full, vis, valid, full_known=False)
    assert sorted(part) == ["bbox_visib", "px_count_valid", "px_count_visib"]  # unknown amodal fields left out
