"""prepare linemod: Linemod_preprocessed fixture converted and read back with BopDataset."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

import lm_fixtures as lf
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.convert.linemod import prepare_linemod
from sphpose_cli.data.images import read_mask
from sphpose_cli.data.ply import read_ply
from sphpose_cli.errors import InputError


@pytest.fixture(scope="module")
def lm(tmp_path_factory):
    root = tmp_path_factory.mktemp("lm")
    truth = lf.make_linemod(root / "src", np.random.default_rng(5))
    report = prepare_linemod(root / "src", root / "out")
    return root, truth, report


def test_round_trip(lm):
    root, truth, _ = lm
    ds = BopDataset(root / "out")
    assert ds.obj_ids == lf.USED  # 13 objects, not 3 and 7
    assert ds.scene_ids("train") == lf.USED and ds.scene_ids("test") == lf.USED
    for key, tr in truth.items():
        obj, f = (int(x) for x in key.split("/"))
        if obj not in lf.USED:
            continue
        split = "train" if f % 2 == 0 else "test"
        (g,) = ds.scene_gt(split, obj)[f]
        assert g.obj_id == obj
        np.testing.assert_array_equal(g.R_m2c, tr["R"])
        np.testing.assert_allclose(g.t_m2c, tr["t_mm"] / 1000.0, rtol=0, atol=1e-12)
        cam = ds.scene_camera(split, obj)[f]
        np.testing.assert_array_equal(cam.K, tr["K"])
        assert cam.depth_scale == 1.0
        np.testing.assert_allclose(ds.read_depth_m(split, obj, f), tr["depth"] / 1000.0, rtol=1e-6)
        np.testing.assert_array_equal(read_mask(ds.mask_path(split, obj, f, 0)), tr["mask"])  # 3-ch source
        np.testing.assert_array_equal(read_mask(ds.mask_path(split, obj, f, 0, visib=False)), tr["mask"])
        assert cv2.imread(str(ds.mask_path(split, obj, f, 0)), -1).ndim == 2  # BOP: 1-channel 0/255
        assert ds.rgb_path(split, obj, f).is_symlink()
        info = ds.scene_gt_info(split, obj)[f][0]
        y0, y1, x0, x1 = lf.mask_box(obj)
        assert info["bbox_visib"] == [x0, y0, x1 - x0, y1 - y0]
        assert info["px_count_valid"] == info["px_count_visib"] - 1  # the depth hole


def test_data02_keeps_only_benchvise(lm):
    root, truth, report = lm
    ds = BopDataset(root / "out")
    assert ds.image_ids("train", 2) == [0, 2] and ds.image_ids("test", 2) == [1]
    for split in ("train", "test"):
        for gts in ds.scene_gt(split, 2).values():
            assert [g.obj_id for g in gts] == [2]
    np.testing.assert_array_equal(ds.scene_gt("test", 2)[1][0].R_m2c, truth["02/0001"]["R"])
    assert report.counts["data_02_dropped_entries"] == 6  # 3 frames x (obj 1, obj 5)


def test_symmetric_diameters_models(lm):
    root, _, _ = lm
    ds = BopDataset(root / "out")
    assert ds.symmetric_obj_ids == [10, 11]  # eggbox, glue; not BOP's [3, 7, 10, 11]
    assert ds.name(10) == "eggbox" and ds.name(11) == "glue"
    assert ds.objects[1].diameter_m == pytest.approx(0.10209865663, abs=1e-12)  # from models_info.yml
    ply = read_ply(ds.model_path(4))
    np.testing.assert_allclose(np.abs(ply.vertices).max(), 24.0)  # mm kept
    assert ply.colors is not None and ply.normals is not None
    man = json.loads((root / "out" / "dataset.json").read_text())
    assert man["splits"]["train"] == ["train"] and "BOP 'lm'" in man["model_frame"]


def test_vcglib_header_trap(tmp_path):
    lf.vcglib_ply(tmp_path / "o.ply", np.array([[1.5, -2, 3], [4, 5, 6], [7, 8, 9.25]]), np.array([[0, 1, 2]]))
    lines = (tmp_path / "o.ply").read_text().splitlines()
    assert lines[3] == "element vertex 3" and lines[17].endswith(" ")  # DenseFusion reads line 4
    ply = read_ply(tmp_path / "o.ply")
    np.testing.assert_array_equal(ply.vertices[2], [7, 8, 9.25])
    np.testing.assert_array_equal(ply.faces, [[0, 1, 2]])


def _fresh(tmp_path):
    lf.make_linemod(tmp_path / "src", np.random.default_rng(6), frames={o: 2 for o in lf.ALL_IDS})
    return tmp_path / "src"


def test_validation_errors(tmp_path):
    src = _fresh(tmp_path)
    cv2.imwrite(str(src / "data/05/mask/0001.png"), np.zeros((240, 320, 3), np.uint8))
    with pytest.raises(InputError, match="image is 320x240, expected 640x480") as exc:
        prepare_linemod(src, tmp_path / "out")
    assert exc.value.path == src / "data/05/mask/0001.png"
    assert not (tmp_path / "out").exists()
    rep = prepare_linemod(src, tmp_path / "out", skip_bad=True)
    assert [b["frame"] for b in rep.bad] == ["05/0001"]
    assert 5 not in BopDataset(tmp_path / "out").scene_ids("test")  # its only test frame was bad


def test_gt_in_metres_and_missing_entry(tmp_path):
    src = _fresh(tmp_path)
    gt = src / "data/06/gt.yml"
    txt = gt.read_text()
    lines = txt.splitlines()
    i = next(k for k, ln in enumerate(lines) if "cam_t_m2c" in ln)
    lines[i] = "  cam_t_m2c: [0.07162781, -0.15820064, 1.05077778]"
    gt.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="implausibly small .metres given as millimetres"):
        prepare_linemod(src, tmp_path / "out")
    gt.write_text(txt.replace("1:\n", "7:\n"))
    with pytest.raises(InputError, match="no entry for frame 1"):
        prepare_linemod(src, tmp_path / "out")
    (src / "models/models_info.yml").write_text("1: {diameter: 1.0}\n")
    with pytest.raises(InputError, match="bad entry for object 1"):
        prepare_linemod(src, tmp_path / "out")


def test_cli_linemod_with_fuse(tmp_path):
    from typer.testing import CliRunner

    from sphpose_cli.cli.main import app

    src = _fresh(tmp_path)
    bg = lf.make_backgrounds(tmp_path, "voc", n=1)
    res = CliRunner().invoke(app, ["prepare", "linemod", "--src", str(src), "--out", str(tmp_path / "out"),
                                   "--backgrounds", str(bg), "--fuse", "2", "--no-masks"])
    assert res.exit_code == 0, res.output
    ds = BopDataset(tmp_path / "out")
    assert ds.split_role("train") == ["train", "train_fuse"]
    assert not (tmp_path / "out" / "train" / "000001" / "mask_visib").exists()  # --no-masks
    res = CliRunner().invoke(app, ["prepare", "linemod", "--src", str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "data folder not found" in res.output
