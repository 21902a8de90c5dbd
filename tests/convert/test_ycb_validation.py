"""prepare ycb: validation first (one line naming the file, exit 2, nothing written),
--skip-bad, resume/idempotence, workers, the CLI."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from scipy.io import loadmat, savemat
from typer.testing import CliRunner

import ycb_fixtures as yf
from sphpose_cli.cli.main import app
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.convert.ycb import prepare_ycb
from sphpose_cli.errors import InputError

SMALL = {0: 2, 48: 2}


@pytest.fixture
def src(tmp_path):
    yf.make_ycb(tmp_path / "src", np.random.default_rng(2), videos=SMALL, n_obj=2)
    return tmp_path / "src"


def _edit_meta(path, **changes):
    m = loadmat(str(path))
    m = {k: v for k, v in m.items() if not k.startswith("__")}
    m.update(changes)
    savemat(str(path), m)


def _nothing_written(out):
    return not out.exists() or not any(out.iterdir())


META = "data/0000/000001-meta.mat"


@pytest.mark.parametrize("change, message", [
    (lambda m: {"cls_indexes": np.array([[1.0], [22.0]])}, "class index 22 out of range 1..21"),
    (lambda m: {"poses": m["poses"][:, :, :1]}, r"poses of shape \(3, 4, 1\), expected \(3, 4, 2\)"),
    (lambda m: {"poses": np.concatenate([m["poses"][:, :3], m["poses"][:, 3:] * 1000], 1)},
     "looks wrong .millimetres given as metres"),
    (lambda m: {"factor_depth": np.array([[0.0]])}, "factor_depth must be one positive number"),
])
def test_bad_meta_stops_before_writing(src, tmp_path, change, message):
    meta = src / META
    _edit_meta(meta, **change(loadmat(str(meta))))
    with pytest.raises(InputError, match=message) as exc:
        prepare_ycb(src, tmp_path / "out")
    assert exc.value.path == meta
    assert _nothing_written(tmp_path / "out")


def test_label_of_wrong_size(src, tmp_path):
    cv2.imwrite(str(src / "data/0048/000002-label.png"), np.zeros((240, 320), np.uint8))
    with pytest.raises(InputError, match="image is 320x240, expected 640x480") as exc:
        prepare_ycb(src, tmp_path / "out")
    assert exc.value.path.name == "000002-label.png" and _nothing_written(tmp_path / "out")


def test_depth_all_zero(src, tmp_path):
    cv2.imwrite(str(src / "data/0000/000002-depth.png"), np.zeros((480, 640), np.uint16))
    with pytest.raises(InputError, match="depth is zero everywhere"):
        prepare_ycb(src, tmp_path / "out")
    assert not (tmp_path / "out" / "dataset.json").exists()
    assert not (tmp_path / "out" / "train_real" / "000000").exists()  # that scene not half-written


def test_missing_inputs(src, tmp_path):
    (src / "data/0048/000001-meta.mat").unlink()
    with pytest.raises(InputError, match="file missing"):
        prepare_ycb(src, tmp_path / "out")
    (src / "models/025_mug/textured_simple.obj").unlink()
    with pytest.raises(InputError, match="model mesh of 025_mug not found"):
        prepare_ycb(src, tmp_path / "out")
    (src / "image_sets/classes.txt").unlink()
    with pytest.raises(InputError, match="classes.txt not found"):
        prepare_ycb(src, tmp_path / "out")
    assert _nothing_written(tmp_path / "out")


def test_skip_bad_records_and_continues(src, tmp_path):
    _edit_meta(src / META, cls_indexes=np.array([[0.0], [3.0]]))
    rep = prepare_ycb(src, tmp_path / "out", skip_bad=True)
    assert [(b["frame"], b["file"].endswith(META)) for b in rep.bad] == [("0000/000001", True)]
    assert "out of range" in rep.bad[0]["problem"]
    saved = json.loads((tmp_path / "out" / "prepare_report.json").read_text())
    assert saved["bad_frames"] == rep.bad
    ds = BopDataset(tmp_path / "out")
    assert ds.image_ids("train_real", 0) == [2] and ds.image_ids("test", 48) == [1, 2]


def test_resume_and_idempotent(src, tmp_path):
    out = tmp_path / "out"
    prepare_ycb(src, out)
    gt_file = out / "test" / "000048" / "scene_gt.json"
    before = {p: p.read_bytes() for p in out.rglob("*.json") if p.name != "prepare_report.json"}
    mtime = gt_file.stat().st_mtime_ns
    rep = prepare_ycb(src, out)
    assert rep.counts["frames_written"] == 0 and gt_file.stat().st_mtime_ns == mtime  # nothing redone
    assert {p: p.read_bytes() for p in before} == before
    # a killed run: a scene lost and a stale partial folder left behind
    import shutil
    shutil.rmtree(out / "train_real" / "000000")
    (out / "train_real" / ".000000.partial" / "rgb").mkdir(parents=True)
    rep = prepare_ycb(src, out)
    assert rep.counts["frames_written"] == 2 and not (out / "train_real" / ".000000.partial").exists()
    assert {p: p.read_bytes() for p in before} == before
    # a changed source frame invalidates only its scene
    _edit_meta(src / "data/0048/000001-meta.mat", factor_depth=np.array([[5000.0]]))
    rep = prepare_ycb(src, out)
    assert rep.counts["frames_written"] == 2
    assert BopDataset(out).scene_camera("test", 48)[1].depth_scale == pytest.approx(0.2)


def test_workers_give_the_same_output(src, tmp_path):
    prepare_ycb(src, tmp_path / "a", workers=1)
    prepare_ycb(src, tmp_path / "b", workers=2)
    for p in (tmp_path / "a").rglob("scene_*.json"):
        assert p.read_bytes() == (tmp_path / "b" / p.relative_to(tmp_path / "a")).read_bytes()


def test_no_masks_is_metadata_and_links_only(src, tmp_path):
    prepare_ycb(src, tmp_path / "out", masks=False, splits=("keyframe",))
    scene = tmp_path / "out" / "test" / "000048"
    assert not (scene / "mask_visib").exists() and not (scene / "scene_gt_info.json").exists()
    assert sorted(p.name for p in (scene / "rgb").iterdir()) == ["000001.png", "000002.png"]
    assert not (tmp_path / "out" / "train_real").exists()


def test_hardlink_mode(src, tmp_path):
    prepare_ycb(src, tmp_path / "out", link_mode="hardlink", splits=("keyframe",))
    rgb = tmp_path / "out" / "test" / "000048" / "rgb" / "000001.png"
    assert not rgb.is_symlink() and rgb.stat().st_ino == (src / "data/0048/000001-color.png").stat().st_ino


def test_cli_success_and_one_line_error(src, tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["prepare", "ycb", "--src", str(src), "--out", str(tmp_path / "out"),
                              "--splits", "keyframe", "--workers", "2"])
    assert res.exit_code == 0, res.output
    assert BopDataset(tmp_path / "out").frames("test") == [(48, 1), (48, 2)]
    _edit_meta(src / "data/0048/000002-meta.mat", cls_indexes=np.array([[30.0], [1.0]]))
    res = runner.invoke(app, ["prepare", "ycb", "--src", str(src), "--out", str(tmp_path / "o2")])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if "error" in ln]
    assert len(lines) == 1 and "000002-meta.mat: class index 30 out of range" in lines[0]
