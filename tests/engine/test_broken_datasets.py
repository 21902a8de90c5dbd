"""Datasets broken at training time (issue 15, class 3): `sphpose prepare bop` flags each one, and
`sphpose train` (DataLoader workers included) ends in the one sphpose line naming the file."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

import sphpose_cli.engine.runconfig as runconfig
import sphpose_cli.engine.train as train_mod
from sphpose_cli.cli.main import app

from .conftest import make_toy_bop, toy_factory

runner = CliRunner()
SCENE = Path("train") / "000000"


def _random_bytes_depth(root):
    (root / SCENE / "depth" / "000001.png").write_bytes(np.random.default_rng(0).bytes(3000))
    return SCENE / "depth" / "000001.png"


def _eight_bit_depth(root):
    cv2.imwrite(str(root / SCENE / "depth" / "000001.png"), np.full((48, 64), 40, np.uint8))
    return SCENE / "depth" / "000001.png"


def _rgb_not_matching_K(root):
    cv2.imwrite(str(root / SCENE / "rgb" / "000002.png"), np.zeros((60, 80, 3), np.uint8))
    return SCENE / "rgb" / "000002.png"


def _truncated_jpeg(root):
    png = root / SCENE / "rgb" / "000001.png"
    ok, buf = cv2.imencode(".jpg", cv2.imread(str(png)))
    png.unlink()
    (root / SCENE / "rgb" / "000001.jpg").write_bytes(buf.tobytes()[: len(buf) // 2])
    return SCENE / "rgb" / "000001.jpg"


def _truncated_png(root):
    p = root / SCENE / "rgb" / "000003.png"
    p.write_bytes(p.read_bytes()[:-40])
    return p.relative_to(root)


def _missing_depth_folder(root):
    shutil.rmtree(root / SCENE / "depth")
    return SCENE / "depth"


def _missing_mask_folder(root):
    shutil.rmtree(root / SCENE / "mask_visib")
    return SCENE / "mask_visib"


def _frame_missing_from_camera(root):
    p = root / SCENE / "scene_camera.json"
    cams = json.loads(p.read_text())
    del cams["2"]
    p.write_text(json.dumps(cams))
    return SCENE / "scene_camera.json"


TRAIN_TIME = [_random_bytes_depth, _eight_bit_depth, _rgb_not_matching_K, _truncated_jpeg, _truncated_png,
              _missing_depth_folder, _missing_mask_folder, _frame_missing_from_camera]


def _missing_scene_gt(root):
    (root / "train" / "000001" / "scene_gt.json").unlink()
    return Path("train") / "000001" / "scene_gt.json"


def _truncated_ply(root):
    p = root / "models" / "obj_000001.ply"
    p.write_bytes(p.read_bytes()[:-30])
    return Path("models") / "obj_000001.ply"


def _ascii_header_binary_body(root):
    p = root / "models" / "obj_000002.ply"
    p.write_bytes(p.read_bytes().replace(b"format binary_little_endian 1.0", b"format ascii 1.0"))
    return Path("models") / "obj_000002.ply"


CHECKER_ONLY = [_missing_scene_gt, _truncated_ply, _ascii_header_binary_body]


@pytest.fixture(scope="module")
def clean_bop(tmp_path_factory):
    return make_toy_bop(tmp_path_factory.mktemp("broken") / "toy", train_scenes=2, train_images=4, test_images=2)


@pytest.fixture
def broken(clean_bop, tmp_path, request):
    """A copy of the toy dataset with one fault; yields (root, the faulty path relative to it)."""
    root = tmp_path / "toy"
    shutil.copytree(clean_bop, root)
    return root, request.param(root)


@pytest.fixture
def toy_engine(monkeypatch):
    monkeypatch.setattr(runconfig, "default_factory", toy_factory)
    monkeypatch.setattr(train_mod, "default_factory", toy_factory)


def _one_line(res, named: Path):
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()  # stdout may hold the progress bar of the steps before the fault
    assert len(err.splitlines()) == 1 and err.startswith("sphpose: error:"), err
    assert str(named) in err, err
    assert "Traceback" not in err and "Premature end" not in err
    return err


def test_clean_dataset_passes_the_checker(clean_bop, tmp_path):
    root = tmp_path / "toy"
    shutil.copytree(clean_bop, root)
    res = runner.invoke(app, ["prepare", "bop", "--src", str(root), "--out", str(root)])
    assert res.exit_code == 0, res.output
    assert "0 bad" in res.output


@pytest.mark.parametrize("broken", TRAIN_TIME + CHECKER_ONLY, indirect=True, ids=lambda f: f.__name__.strip("_"))
def test_checker_flags_it(broken):
    root, rel = broken
    manifest = root / "dataset.json"
    before = manifest.read_bytes() if manifest.exists() else None
    res = runner.invoke(app, ["prepare", "bop", "--src", str(root), "--out", str(root)])
    _one_line(res, rel)
    assert (manifest.read_bytes() if manifest.exists() else None) == before   # nothing written


@pytest.mark.parametrize("broken,workers", [(f, 2) for f in TRAIN_TIME + [_missing_scene_gt]]
                         + [(_eight_bit_depth, 0), (_frame_missing_from_camera, 0)], indirect=["broken"],
                         ids=lambda v: v.__name__.strip("_") if callable(v) else f"workers{v}")
def test_train_ends_in_one_line(broken, workers, tmp_path, toy_engine):
    root, rel = broken
    res = runner.invoke(app, ["train", "--data", str(root), "--out", str(tmp_path / "run"), "--epochs", "1",
                              "--workers", str(workers), "--set", "train.batch_size=2", "--no-validate"])
    _one_line(res, rel)


def _children(pid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                fields = (p / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(p.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killed_train_leaves_no_worker(clean_bop, tmp_path):
    driver = ("import sys; sys.path.insert(0, %r); import sphpose_cli.engine.runconfig as rc, "
              "sphpose_cli.engine.train as tm; from tests.engine.conftest import toy_factory; "
              "rc.default_factory = tm.default_factory = toy_factory; from sphpose_cli.cli.main import app; "
              "app()" % str(Path(__file__).resolve().parents[2]))
    proc = subprocess.Popen([sys.executable, "-c", driver, "train", "--data", str(clean_bop), "--out",
                             str(tmp_path / "run"), "--epochs", "100000", "--workers", "2", "--set",
                             "train.batch_size=2", "--no-validate"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])})
    try:
        deadline, workers = time.time() + 120, []
        while time.time() < deadline and len(workers) < 2:
            time.sleep(0.2)
            assert proc.poll() is None, "train exited early"
            workers = _children(proc.pid)
        assert len(workers) >= 2, "no DataLoader workers appeared"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    # The workers get the parent's death signal at once; the deadline only bounds a loaded machine.
    deadline = time.time() + 30
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.05)
    left = [w for w in workers if _alive(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left, f"orphan workers {left}"


def test_infer_split_needs_no_masks(clean_bop, tmp_path, toy_engine):
    """A scoring split without mask_visib/ still infers (masks are only GT for --oracle-masks)."""
    root = tmp_path / "toy"
    shutil.copytree(clean_bop, root)
    run = tmp_path / "run"
    res = runner.invoke(app, ["train", "--data", str(root), "--out", str(run), "--epochs", "1", "--workers", "0",
                              "--set", "train.batch_size=4", "--no-validate"])
    assert res.exit_code == 0, res.output
    shutil.rmtree(root / "test" / "000000" / "mask_visib")
    res = runner.invoke(app, ["infer", "--run", str(run), "--data", str(root), "--out", str(tmp_path / "p.csv")])
    assert res.exit_code == 0, res.output
