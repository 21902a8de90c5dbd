"""`sphpose train` / `sphpose infer` end to end through typer's CliRunner, on the stand-in network."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

import sphpose_cli.engine.runconfig as runconfig
import sphpose_cli.engine.train as train_mod
from sphpose_cli.cli.main import app
from sphpose_cli.data.images import write_rgb
from sphpose_cli.eval.predictions import read_bop_csv

from sphpose_cli.data.images import read_u16
from sphpose_cli.engine.runconfig import Factory
from sphpose_cli.model.network import Detection
from tests.toy_bop import make_toy_bop

from .conftest import ToyPoseNet, toy_factory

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


def test_train_logs_the_coarse_rotation_error(toy_data, tmp_path, toy_engine):
    """The rotation head's own validation metric goes into metrics.jsonl and the epoch line
    (oracle masks: the untrained stand-in finds no object of its own)."""
    run = tmp_path / "run"
    r = runner.invoke(app, ["train", "--data", str(toy_data), "--out", str(run), "--epochs", "1", "--workers", "0",
                            "--set", "train.batch_size=4", "--set", "model.oracle_masks=true"])
    assert r.exit_code == 0, r.output
    epoch = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()
             if json.loads(line)["event"] == "epoch"][-1]
    assert f"R_coarse median {epoch['rot_coarse_med_deg']:.1f}°" in _out(r)
    assert 0 < epoch["rot_coarse_med_deg"] <= 180 and epoch["val_add_s_auc"] is not None


class ScriptedNet(ToyPoseNet):
    """The trained stand-in's weights, but ``predict`` returns known detections that encode what
    reached the network: per image one detection per object with R = rotation about z by
    0.1·obj_id, t = (0.01·obj_id, mean of the non-zero depth in metres (-1 without depth), fx),
    and score 0.75 when ``model.icp`` is on at predict time, else 0.25, plus 0.01 per
    ``model.hypotheses`` beyond one, plus 0.001 when it was given the GT instances (oracle masks)."""

    def __init__(self, cfg, meta):
        super().__init__(cfg, meta)
        self.cfg = cfg  # as PoseNet keeps it (load_run replaces it by the --set config)

    @torch.no_grad()
    def predict(self, rgb, depth, K, gt_instances=None):
        score = (0.75 if self.cfg.model.icp else 0.25) + 0.01 * (self.cfg.model.hypotheses - 1) \
            + (0.001 if gt_instances is not None else 0.0)
        out = []
        for b in range(rgb.shape[0]):
            z = float(depth[b][depth[b] > 0].mean()) if depth is not None else -1.0
            dets = []
            for o in self.meta.obj_ids:
                a = 0.1 * o
                R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
                dets.append(Detection(o, score, R, np.array([0.01 * o, z, float(K[b, 0, 0])]), np.eye(3),
                                      np.zeros(rgb.shape[2:], bool)))
            out.append(dets)
        return out


@pytest.fixture
def scripted(monkeypatch):
    """Inference builds :class:`ScriptedNet` from the run (the trained stand-in's weights)."""
    def factory():
        fx = toy_factory()
        return Factory(fx.load_config, fx.config_to_dict, fx.config_from_dict, fx.config_hash, fx.make_meta,
                       fx.meta_from_dict, ScriptedNet)

    monkeypatch.setattr(runconfig, "default_factory", factory)


def _rot_z(a):
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _mean_depth_m(path, scale_mm=0.1):
    raw = read_u16(path)
    return float(raw[raw > 0].astype(np.float64).mean() * scale_mm / 1000.0)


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
    # --jobs 2: the frames in two worker processes, the same rows in the same order
    r = runner.invoke(app, ["infer", "--run", str(trained), "--data", str(toy_data), "--out", str(tmp_path / "j2.csv"),
                            "--oracle-masks", "--jobs", "2"])
    assert r.exit_code == 0, r.output
    par = read_bop_csv(tmp_path / "j2.csv")
    assert [(p.scene_id, p.im_id, p.obj_id) for p in par] == [(p.scene_id, p.im_id, p.obj_id) for p in preds]
    for p, q in zip(preds, par):
        np.testing.assert_allclose(q.R_m2c, p.R_m2c, atol=1e-5)
        np.testing.assert_allclose(q.t_m2c, p.t_m2c, atol=1e-5)


def test_infer_split_writes_what_the_network_returns(trained, toy_data, tmp_path, scripted):
    out = tmp_path / "preds_seg.csv"
    r = runner.invoke(app, ["infer", "--run", str(trained), "--data", str(toy_data), "--split", "test",
                            "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert out.read_text().splitlines()[0] == "scene_id,im_id,obj_id,score,R,t,time"
    rows = read_bop_csv(out)
    # every test image (scene 0, images 0-2), every object, in order; t back in metres from the CSV's mm
    assert [(p.scene_id, p.im_id, p.obj_id) for p in rows] == [(0, im, o) for im in (0, 1, 2) for o in (1, 2)]
    for p in rows:
        depth = toy_data / "test" / "000000" / "depth" / f"{p.im_id:06d}.png"
        np.testing.assert_allclose(p.R_m2c, _rot_z(0.1 * p.obj_id), atol=1e-6)
        np.testing.assert_allclose(p.t_m2c, [0.01 * p.obj_id, _mean_depth_m(depth), 60.0], rtol=1e-5)
        assert p.score == 0.25  # model.icp is off in the run's config


def test_infer_one_frame_rgbd_and_rgb_only(trained, toy_data, tmp_path, scripted):
    rgb = toy_data / "test" / "000000" / "rgb" / "000000.png"
    depth = toy_data / "test" / "000000" / "depth" / "000000.png"
    z = _mean_depth_m(depth)
    for extra, name, z_seen in ((["--depth", str(depth), "--depth-scale", "0.1"], "d", z), ([], "rgb", -1.0)):
        out = tmp_path / name
        r = runner.invoke(app, ["infer", "--run", str(trained), "--rgb", str(rgb), "--K", "61,60,32,24",
                                "--out", str(out), *extra])
        assert r.exit_code == 0, r.output
        poses = json.loads((out / "poses.json").read_text())
        assert (out / "overlay.png").stat().st_size > 100
        assert [(p["object"], p["obj_id"]) for p in poses] == [("box1", 1), ("box2", 2)]
        for p in poses:
            assert set(p) == {"object", "obj_id", "R_m2c", "t_m2c", "score", "R_coarse"}
            np.testing.assert_allclose(p["R_m2c"], _rot_z(0.1 * p["obj_id"]), atol=1e-12)
            # depth in metres (raw x 0.1 mm) reached the network, or None on the RGB-only path; K's fx too
            np.testing.assert_allclose(p["t_m2c"], [0.01 * p["obj_id"], z_seen, 61.0], rtol=1e-5)
        assert not [q.name for q in out.iterdir() if q.name.startswith(".")]  # no staging left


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
    assert "--jobs must be" in _err(runner.invoke(app, base + ["--data", str(toy_data), "--jobs", "0"]))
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


def test_infer_set_takes_inference_keys_only(trained, toy_data, tmp_path, scripted):
    out = tmp_path / "p.csv"
    base = ["infer", "--run", str(trained), "--data", str(toy_data), "--out", str(out), "--oracle-masks"]
    r = runner.invoke(app, base + ["--set", "model.icp=true", "--set", "graph.vote_cap=50"])
    assert r.exit_code == 0, r.output
    assert [p.score for p in read_bop_csv(out)] == pytest.approx([0.751] * 6)  # saw model.icp = true, GT masks
    out.unlink()
    r = runner.invoke(app, base + ["--set", "model.hypotheses=3", "--set", "model.icp=true"])
    assert r.exit_code == 0, r.output
    assert [p.score for p in read_bop_csv(out)] == pytest.approx([0.771] * 6)  # saw hypotheses = 3
    out.unlink()
    # --set model.oracle_masks=true hands the GT instances to the network as --oracle-masks does
    for extra, want in ((["--set", "model.oracle_masks=true"], 0.251), ([], 0.25)):
        r = runner.invoke(app, base[:-1] + extra)
        assert r.exit_code == 0, r.output
        assert [p.score for p in read_bop_csv(out)] == pytest.approx([want] * 6)
        out.unlink()
    text = _err(runner.invoke(app, base + ["--set", "model.hypotheses=0"]))
    assert "model.hypotheses must be >= 1" in text
    text = _err(runner.invoke(app, base + ["--set", "sphere.grid=60"]))
    assert "--set sphere.grid: not an inference-time key" in text
    text = _err(runner.invoke(app, base + ["--set", "model.icp"]))
    assert "key=value" in text
    assert not out.exists()
