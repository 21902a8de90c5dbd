"""`sphpose train` / `sphpose infer` end to end through typer's CliRunner, on the stand-in network."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import sphpose_cli.engine.runconfig as runconfig
import sphpose_cli.engine.train as train_mod
from sphpose_cli.cli.main import app
from sphpose_cli.data.images import write_rgb
from sphpose_cli.eval.predictions import read_bop_csv

from tests.toy_bop import make_toy_bop

from .conftest import toy_factory

runner = CliRunner()


@pytest.fixture
def toy_engine(monkeypatch):
    monkeypatch.setattr(runconfig, "default_factory", toy_factory)
    monkeypatch.setattr(train_mod, "default_factory", toy_factory)


@pytest.fixture
def trained(toy_data, tmp_path, toy_engine):
    run = tmp_path / "run"
    r = runner.invoke(app, ["train", "--data", str(toy_data), "--out", str(run), "--epochs", "2", "--workers", "0",
                            "--set", "train.batch_size=4", "--set", "train.lr=0.02"])
    assert r.exit_code == 0, r.output
    assert "trained 4 steps (world_size 1)" in _out(r) and "best val ADD(-S) AUC" in _out(r)
    return run


def _out(r) -> str:
    """Output with rich's line wrapping undone."""
    return " ".join(r.output.split())


def _err(r):
    assert r.exit_code == 2, r.output
    text = _out(r)
    assert text.count("sphpose: error:") == 1 and "Traceback" not in text, r.output
    return text


def test_train_then_infer_split(trained, toy_data, tmp_path):
    assert (trained / "val" / "epoch_002" / "table_ycb.csv").is_file()
    out = tmp_path / "preds.csv"
    # the oracle run detects every object of every test image, one time per image
    r = runner.invoke(app, ["infer", "--run", str(trained), "--data", str(toy_data), "--out", str(out),
                            "--oracle-masks"])
    assert r.exit_code == 0, r.output
    preds = read_bop_csv(out)
    assert len(preds) == 3 * 2 and {p.scene_id for p in preds} == {0} and {p.im_id for p in preds} <= {0, 1, 2}
    times = {}
    for p in preds:  # one time per image, shared by its rows
        times.setdefault(p.im_id, p.time_s)
        assert p.time_s == times[p.im_id] and p.time_s > 0
    # predicted masks: a barely trained net may find nothing, but the CSV is valid and in the split
    out2 = tmp_path / "preds_seg.csv"
    r = runner.invoke(app, ["infer", "--run", str(trained), "--data", str(toy_data), "--split", "test",
                            "--out", str(out2)])
    assert r.exit_code == 0, r.output
    assert out2.read_text().splitlines()[0] == "scene_id,im_id,obj_id,score,R,t,time"
    assert all(p.scene_id == 0 and p.im_id in (0, 1, 2) for p in read_bop_csv(out2))


def test_infer_one_frame_rgbd_and_rgb_only(trained, toy_data, tmp_path):
    rgb = toy_data / "test" / "000000" / "rgb" / "000000.png"
    depth = toy_data / "test" / "000000" / "depth" / "000000.png"
    for extra, name in (([ "--depth", str(depth), "--depth-scale", "0.1"], "d"), ([], "rgb")):
        out = tmp_path / name
        r = runner.invoke(app, ["infer", "--run", str(trained), "--rgb", str(rgb), "--K", "60,60,32,24",
                                "--out", str(out), *extra])
        assert r.exit_code == 0, r.output
        poses = json.loads((out / "poses.json").read_text())
        assert isinstance(poses, list) and (out / "overlay.png").stat().st_size > 100
        for p in poses:
            assert set(p) == {"object", "obj_id", "R_m2c", "t_m2c", "score", "R_coarse"}
            assert np.asarray(p["R_m2c"]).shape == (3, 3) and len(p["t_m2c"]) == 3
            assert p["object"] == f"box{p['obj_id']}"


def test_bad_inputs_one_line(trained, toy_data, tmp_path):
    rgb = toy_data / "test" / "000000" / "rgb" / "000000.png"
    base = ["infer", "--run", str(trained), "--out", str(tmp_path / "o")]
    # K for another resolution: principal point outside the 64x48 image
    assert "principal point (320, 240) lies outside" in _err(runner.invoke(app, base + ["--rgb", str(rgb),
                                                                                  "--K", "600,600,320,240"]))
    big = tmp_path / "big.png"
    write_rgb(big, np.zeros((96, 128, 3), np.uint8))
    assert "takes 64x48" in _err(runner.invoke(app, base + ["--rgb", str(big), "--K", "60,60,32,24"]))
    d8 = tmp_path / "d8.png"
    write_rgb(d8, np.zeros((48, 64, 3), np.uint8))
    assert "16-bit" in _err(runner.invoke(app, base + ["--rgb", str(rgb), "--K", "60,60,32,24", "--depth", str(d8)]))
    assert "--K must be" in _err(runner.invoke(app, base + ["--rgb", str(rgb), "--K", "60,60"]))
    assert "either --rgb" in _err(runner.invoke(app, base))
    assert "config.json is missing" in _err(runner.invoke(app, ["infer", "--run", str(tmp_path), "--data",
                                                                str(toy_data), "--out", "x.csv"]))
    (tmp_path / "config.json").write_text("{}")
    assert "checkpoint not found" in _err(runner.invoke(app, ["infer", "--run", str(tmp_path), "--data",
                                                              str(toy_data), "--out", "x.csv"]))
    other = make_toy_bop(tmp_path / "other", obj_ids=(1, 3), train_scenes=1, name="other")
    assert "objects [1, 2]" in _err(runner.invoke(app, ["infer", "--run", str(trained), "--data", str(other),
                                                        "--out", str(tmp_path / "p.csv")]))
    assert "split 'nope' not found" in _err(runner.invoke(app, ["infer", "--run", str(trained), "--data",
                                                                str(toy_data), "--split", "nope", "--out",
                                                                str(tmp_path / "p.csv")]))
    same = make_toy_bop(tmp_path / "same", train_scenes=1, test_images=1)
    (same / "test" / "000000" / "scene_gt.json").write_text("{}")
    assert "split 'test' holds no frames" in _err(runner.invoke(app, ["infer", "--run", str(trained), "--data",
                                                                      str(same), "--out", str(tmp_path / "p.csv")]))
    ck = trained / "checkpoints"
    (ck / "best.pt").write_bytes(b"garbage")
    assert "cannot read checkpoint" in _err(runner.invoke(app, base + ["--rgb", str(rgb), "--K", "60,60,32,24"]))


def test_train_errors_one_line(toy_data, tmp_path, toy_engine):
    assert "unknown config key" in _err(runner.invoke(app, ["train", "--data", str(toy_data), "--out",
                                                            str(tmp_path / "r"), "--set", "nope=1"]))
    assert "not a BOP dataset" in _err(runner.invoke(app, ["train", "--data", str(tmp_path), "--out",
                                                           str(tmp_path / "r")]))
    empty = make_toy_bop(tmp_path / "e", train_scenes=0, name="e")
    assert "split 'train' not found" in _err(runner.invoke(app, ["train", "--data", str(empty), "--out",
                                                           str(tmp_path / "r2")]))


def test_interrupt_then_resume_via_cli(toy_data, tmp_path, toy_engine):
    run = tmp_path / "r"
    args = ["train", "--data", str(toy_data), "--out", str(run), "--epochs", "2", "--workers", "0",
            "--set", "train.batch_size=4", "--no-validate"]
    r = runner.invoke(app, args + ["--stop-after-steps", "1"])
    assert r.exit_code == 0 and "stopped after step 1" in _out(r), r.output
    r = runner.invoke(app, args)
    assert "already holds a run" in _err(r)
    r = runner.invoke(app, args + ["--resume"])
    assert r.exit_code == 0 and "trained 4 steps" in _out(r), r.output


def test_infer_set_takes_inference_keys_only(trained, toy_data, tmp_path):
    out = tmp_path / "p.csv"
    base = ["infer", "--run", str(trained), "--data", str(toy_data), "--out", str(out), "--oracle-masks"]
    r = runner.invoke(app, base + ["--set", "model.icp=true", "--set", "graph.vote_cap=50"])
    assert r.exit_code == 0, r.output
    assert len(read_bop_csv(out)) == 6
    out.unlink()
    text = _err(runner.invoke(app, base + ["--set", "sphere.grid=60"]))
    assert "--set sphere.grid: not an inference-time key" in text
    text = _err(runner.invoke(app, base + ["--set", "model.icp"]))
    assert "key=value" in text
    assert not out.exists()
