"""prepare bop: check a BOP folder, write the manifest with the protocol's symmetric set."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from sphpose_cli.cli.main import app
from sphpose_cli.data.bop import (BopDataset, CameraInfo, GtInstance, object_info_from_points, write_camera_json,
                                  write_models_info, write_scene)
from sphpose_cli.data.convert.bop_check import prepare_bop
from sphpose_cli.data.ply import PlyData, write_ply
from sphpose_cli.errors import InputError
from ycb_fixtures import rotation

K = np.array([[60.0, 0, 32.0], [0, 60.0, 24.0], [0, 0, 1]])  # small 64x48 images: BOP allows any size


def make_bop(root, n_obj, scenes=(48,), t_scale=1.0):
    """A BOP folder: cube models, BOP-style symmetries on every third object, one test scene."""
    rng = np.random.default_rng(0)
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * 0.03
    infos = []
    for i in range(1, n_obj + 1):
        write_ply(root / "models" / f"obj_{i:06d}.ply", PlyData(v * 1000))
        info = object_info_from_points(i, f"o{i}", v)
        if i % 3 == 0:
            info.symmetries_discrete = [np.diag([-1.0, -1, 1, 1])]
        infos.append(info)
    write_models_info(root, infos)
    write_camera_json(root, K, 64, 48, 1.0)
    for s in scenes:
        gt = {im: [GtInstance(1 + (im + k) % n_obj, rotation(rng), np.array([0.0, 0.01, 0.8]) * t_scale)
                   for k in range(2)] for im in (1, 2)}
        write_scene(root / "test" / f"{s:06d}", gt, {im: CameraInfo(K, 1.0) for im in gt})
        for im in gt:
            (root / "test" / f"{s:06d}" / "rgb").mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / "test" / f"{s:06d}" / "rgb" / f"{im:06d}.png"), np.zeros((48, 64, 3), np.uint8))
            (root / "test" / f"{s:06d}" / "depth").mkdir(exist_ok=True)
            cv2.imwrite(str(root / "test" / f"{s:06d}" / "depth" / f"{im:06d}.png"), np.full((48, 64), 800, np.uint16))
    (root / "test_targets_bop19.json").write_text(json.dumps(
        [{"im_id": 2, "inst_count": 1, "obj_id": 1, "scene_id": scenes[0]},
         {"im_id": 1, "inst_count": 1, "obj_id": 2, "scene_id": scenes[0]},
         {"im_id": 2, "inst_count": 1, "obj_id": 3, "scene_id": scenes[0]}]))
    return root


def test_ycbv_protocol_symmetric_and_links(tmp_path):
    src = make_bop(tmp_path / "ycbv", 21)
    (tmp_path / "kf.txt").write_text("0048/000002\n0048/000001\n0048/000007")
    rep = prepare_bop(src, tmp_path / "out", keyframes=tmp_path / "kf.txt")
    ds = BopDataset(tmp_path / "out")
    assert ds.symmetric_obj_ids == [13, 16, 19, 20, 21]  # not the models_info symmetries (3, 6, ...)
    assert ds.name(13) == "024_bowl"
    assert (tmp_path / "out" / "test").is_symlink() and not (src / "dataset.json").exists()
    man = json.loads((tmp_path / "out" / "dataset.json").read_text())
    assert man["frame_lists"]["keyframe"] == [[48, 2], [48, 1], [48, 7]]
    assert man["frame_lists"]["bop19_targets"] == [[48, 2], [48, 1]]
    assert "t_bop = 1000*t_orig - R*v" in man["model_frame"]
    assert rep.counts["images"] == {"test": 2} and "1 keyframes not in test/" in rep.warnings[0]
    prepare_bop(src, tmp_path / "out")  # idempotent over its own links


def test_lm_lmo_and_override_in_place(tmp_path):
    src = make_bop(tmp_path / "lmo", 15, scenes=(2,))
    prepare_bop(src, src)
    assert BopDataset(src).symmetric_obj_ids == [10, 11]
    prepare_bop(src, src, symmetric=[1, 2])
    assert BopDataset(src).symmetric_obj_ids == [1, 2]
    other = make_bop(tmp_path / "mine", 6)
    prepare_bop(other, other)
    assert BopDataset(other).symmetric_obj_ids == [3, 6]  # from models_info symmetries


def test_units_and_files_checked(tmp_path):
    src = make_bop(tmp_path / "lm", 4, t_scale=0.001)  # cam_t_m2c written in metres
    with pytest.raises(InputError, match="implausibly small"):
        prepare_bop(src, src)
    src = make_bop(tmp_path / "lm2", 4)
    (src / "test" / "000048" / "rgb" / "000002.png").unlink()
    with pytest.raises(InputError, match="image listed in scene_gt.json not found"):
        prepare_bop(src, src)
    assert not (src / "dataset.json").exists()


def test_cli_bop(tmp_path):
    src = make_bop(tmp_path / "lm", 15)
    cv2.imwrite(str(src / "test" / "000048" / "depth" / "000001.png"), np.zeros((48, 64), np.uint16))
    res = CliRunner().invoke(app, ["prepare", "bop", "--src", str(src), "--out", str(src)])
    assert res.exit_code == 2 and "depth is zero everywhere" in res.output
    cv2.imwrite(str(src / "test" / "000048" / "depth" / "000001.png"), np.full((48, 64), 5, np.uint16))
    res = CliRunner().invoke(app, ["prepare", "bop", "--src", str(src), "--out", str(src), "--symmetric", "4"])
    assert res.exit_code == 0, res.output
    assert BopDataset(src).symmetric_obj_ids == [4]
