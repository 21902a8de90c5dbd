"""Every fault a user hits ends in one line, exit 2, no traceback, and leaves nothing behind
(issue #15: output paths, config values, numbers on the command line, exactly one line, the
modes of what we write). One fixture per class of fault; each case runs the real command
(typer's CliRunner, and one subprocess for output written below Python) on generated data."""

from __future__ import annotations

import errno
import os
import shutil
import stat
import subprocess
import sys
from collections import namedtuple
from pathlib import Path

import pytest
from typer.testing import CliRunner

import sphpose_cli.engine.runconfig as runconfig
import sphpose_cli.engine.train as train_mod
from sphpose_cli.cli.main import app
from tests.toy_bop import make_toy_bop

from .conftest import toy_factory

REPO = Path(__file__).resolve().parents[2]


def _snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): (p.is_dir(), p.stat().st_size if p.is_file() else 0,
                                       p.stat().st_mtime_ns) for p in root.rglob("*")}


class Workspace:
    """A folder with a toy dataset, a trained stand-in run, a predictions CSV and a plain file."""

    def __init__(self, root: Path):
        self.root = root
        self.data = make_toy_bop(root / "toy")
        self.run = root / "run"
        self.file = root / "a_file"
        self.file.write_text("x\n")
        self.rgb = self.data / "test" / "000000" / "rgb" / "000000.png"
        self.depth = self.data / "test" / "000000" / "depth" / "000000.png"
        self.preds = root / "preds.csv"
        self.new = root / "new" / "out"   # an output that does not exist yet (nor its parent)

    def invoke(self, args: list) -> "CliRunner.invoke":
        return CliRunner().invoke(app, [str(a) for a in args])

    def expect_fault(self, args: list, says: str) -> str:
        """Run ``sphpose ARGS``: exit 2, one line naming the problem, nothing written anywhere."""
        before = _snapshot(self.root)
        r = self.invoke(args)
        lines = [ln for ln in r.output.splitlines() if ln.strip()]
        assert r.exit_code == 2, r.output
        assert len(lines) == 1 and lines[0].startswith("sphpose: error: "), r.output
        assert "Traceback" not in r.output and (r.exception is None or isinstance(r.exception, SystemExit))
        assert says in lines[0], lines[0]
        after = _snapshot(self.root)
        assert after == before, sorted(set(after) ^ set(before)) or "a file changed"
        return lines[0]


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runconfig, "default_factory", toy_factory)
        mp.setattr(train_mod, "default_factory", toy_factory)
        w = Workspace(tmp_path_factory.mktemp("faults"))
        r = w.invoke(["train", "--data", w.data, "--out", w.run, "--epochs", "1", "--workers", "0",
                      "--set", "train.batch_size=4", "--no-validate"])
        assert r.exit_code == 0, r.output
        r = w.invoke(["infer", "--run", w.run, "--data", w.data, "--out", w.preds, "--oracle-masks"])
        assert r.exit_code == 0, r.output
        yield w


@pytest.fixture
def toy(ws, monkeypatch):
    monkeypatch.setattr(runconfig, "default_factory", toy_factory)
    monkeypatch.setattr(train_mod, "default_factory", toy_factory)
    return ws


def _train(w, *extra):
    return ["train", "--data", w.data, "--workers", "0", "--no-validate", "--set", "train.batch_size=4", *extra]


def _frame(w, *extra):
    return ["infer", "--run", w.run, "--rgb", w.rgb, "--K", "60,60,32,24", *extra]


def _eval(w, *extra):
    return ["eval", "--data", w.data, "--predictions", w.preds, "--table", "ycb", "--no-plots", *extra]


# --------------------------------------------------------------------------- 1. output paths


@pytest.fixture
def full_disk(toy, monkeypatch):
    """Writes under ``toy.root/new`` fail as on a full disk: the final rename raises ENOSPC,
    cv2.imwrite returns False, and the file system reports no free space."""
    import cv2

    real_replace, real_usage = os.replace, shutil.disk_usage
    full = str(toy.root / "new")

    def replace(src, dst, *a, **k):
        if str(dst).startswith(full):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))
        return real_replace(src, dst, *a, **k)

    Usage = namedtuple("Usage", "total used free")
    monkeypatch.setattr(os, "replace", replace)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: Usage(1, 1, 0) if str(p).startswith(full) else real_usage(p))
    real_imwrite = cv2.imwrite
    monkeypatch.setattr(cv2, "imwrite", lambda p, *a: False if str(p).startswith(full) else real_imwrite(p, *a))
    return toy


@pytest.mark.parametrize("cmd", ["eval", "train", "infer"])
def test_out_is_an_existing_file(toy, cmd):
    args = {"eval": _eval(toy), "train": _train(toy), "infer": _frame(toy)}[cmd]
    toy.expect_fault(args + ["--out", toy.file], f"{toy.file}: --out must be a folder")
    toy.expect_fault(args + ["--out", toy.file / "sub"], f"{toy.file}: is a file")


def test_infer_split_out_is_a_folder(toy):
    toy.expect_fault(["infer", "--run", toy.run, "--data", toy.data, "--out", toy.root], "must be a file path")


@pytest.mark.parametrize("cmd", ["eval", "train", "infer", "infer-split"])
def test_disk_full_leaves_nothing(full_disk, cmd):
    w = full_disk
    args = {"eval": _eval(w), "train": _train(w, "--epochs", "1"), "infer": _frame(w),
            "infer-split": ["infer", "--run", w.run, "--data", w.data, "--oracle-masks"]}[cmd]
    out = w.new / "p.csv" if cmd == "infer-split" else w.new
    w.expect_fault(args + ["--out", out], "No space left on device")
    assert not (w.root / "new").exists()


def test_eval_removes_stale_staging_of_a_killed_run(toy, tmp_path):
    out = tmp_path / "ev"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    for name in (f".stage.{dead.pid}.abc123", ".stage.k9x_2q1z"):  # a killed run's, and the older naming
        (out / name).mkdir(parents=True)
        (out / name / "errors.csv").write_text("partial")
    r = toy.invoke(_eval(toy, "--out", out))
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == ["errors.csv", "summary.json", "table_ycb.csv",
                                                     "table_ycb.md", "table_ycb.tex"]


# --------------------------------------------------------------------------- 2. config values


@pytest.mark.parametrize("extra, says", [
    (["--device", "tpu"], "--device must be cpu, cuda or cuda:N, got 'tpu'"),
    (["--workers", "-3"], "--workers must be >= 0"),
    (["--epochs", "0"], "--epochs"),
    (["--max-steps", "-1"], "--max-steps"),
    (["--set", "train.batch_size=abc"], "batch_size"),
    (["--set", "nope.key=1"], "unknown config key"),
    (["--set", "train.lr=-1"], "config: train.lr must be > 0, got -1"),
    (["--set", "train.batch_size=0"], "config: train.batch_size must be >= 1, got 0"),
    (["--set", "data.workers=-3"], "config: data.workers must be >= 0, got -3"),
    *[(["--set", o], o.split("=")[0]) for o in ("train.lr=0", "train.lr=nan", "train.batch_size=-4")],
])
def test_train_config_values_checked_before_the_run_folder(toy, extra, says):
    toy.expect_fault(_train(toy, "--epochs", "1", "--out", toy.new, *extra), says)


@pytest.mark.parametrize("extra, says", [
    (["--device", "tpu"], "--device must be cpu, cuda or cuda:N, got 'tpu'"),
    (["--set", "model.icp=maybe"], "model.icp"),
    (["--set", "sphere.grid=60"], "not an inference-time key"),
])
def test_infer_config_values(toy, extra, says):
    toy.expect_fault(_frame(toy, "--out", toy.new, *extra), says)


# --------------------------------------------------------------------------- 5. numbers on the command line


@pytest.mark.parametrize("K, says", [
    ("nan,60,32,24", "finite"), ("60,inf,32,24", "finite"), ("60,60,nan,24", "finite"),
    ("0,60,32,24", "positive focal"), ("60,-60,32,24", "positive focal"), ("60,60,32", "four numbers"),
    ("a,b,c,d", "four numbers"),
])
def test_camera_intrinsics_finite_and_not_degenerate(toy, K, says):
    toy.expect_fault(["infer", "--run", toy.run, "--rgb", toy.rgb, "--K", K, "--out", toy.new], says)


@pytest.mark.parametrize("with_depth", [True, False])
@pytest.mark.parametrize("scale", ["0", "-1", "nan", "inf"])
def test_depth_scale_finite_and_positive(toy, scale, with_depth):
    depth = ["--depth", toy.depth] if with_depth else []     # a bad value is refused even when unused
    toy.expect_fault(_frame(toy, *depth, "--depth-scale", scale, "--out", toy.new), "--depth-scale")


# --------------------------------------------------------------------------- 6. exactly one line


@pytest.mark.parametrize("args, says", [
    (["train", "--epochs", "abc"], "'--epochs'"),
    (["train", "--data", "x"], "'--out'"),
    (["eval", "--bogus"], "--bogus"),
    (["infer", "--run", "r", "--out", "o", "--depth-scale", "abc"], "'--depth-scale'"),
    (["prepare", "synthetic", "--out", "o", "--workers", "0"], "'--workers'"),
    (["prepare", "ycb", "--src", "s", "--out", "o", "--workers", "abc"], "'--workers'"),
])
def test_usage_errors_are_one_line(toy, args, says):
    toy.expect_fault(args, says)


def test_missing_or_broken_images_one_line(toy):
    toy.expect_fault(["infer", "--run", toy.run, "--rgb", toy.root / "nope.png", "--K", "60,60,32,24",
                      "--out", toy.new], "colour image not found")
    toy.expect_fault(["infer", "--run", toy.run, "--rgb", toy.file, "--K", "60,60,32,24", "--out", toy.new],
                     "cannot read colour image")
    toy.expect_fault(_frame(toy, "--out", toy.new, "--depth", toy.root / "nope.png"), "depth image not found")


def test_one_line_in_a_real_process(toy):
    """What a terminal shows (OpenCV writes below Python's sys.stderr): nothing but our line."""
    env = dict(os.environ, PYTHONPATH=str(REPO), OPENCV_LOG_LEVEL="")
    env.pop("OPENCV_LOG_LEVEL")
    args = ["infer", "--run", toy.run, "--rgb", toy.root / "nope.png", "--K", "60,60,32,24", "--out", toy.new]
    r = subprocess.run([sys.executable, "-m", "sphpose_cli", *map(str, args)], env=env, cwd=toy.root,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == "", r.stdout + r.stderr
    assert len(r.stderr.splitlines()) == 1 and r.stderr.startswith("sphpose: error: "), r.stderr
    assert "colour image not found" in r.stderr
    assert not (toy.root / "new").exists()


# --------------------------------------------------------------------------- 9. files we write


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def _modes(root: Path) -> set:
    return {(p.is_dir(), stat.S_IMODE(p.stat().st_mode)) for p in [root, *root.rglob("*")] if not p.is_symlink()}


def test_outputs_are_ordinary_files_and_the_dataset_is_only_read(toy, tmp_path, umask_022):
    before = _snapshot(toy.data)
    for args, out in ((_train(toy, "--epochs", "1"), tmp_path / "run"), (_eval(toy), tmp_path / "ev"),
                      (_frame(toy), tmp_path / "fr")):
        r = toy.invoke(args + ["--out", out])
        assert r.exit_code == 0, r.output
        assert _modes(out) == {(True, 0o755), (False, 0o644)}, (out, _modes(out))
    assert _snapshot(toy.data) == before  # train wrote nothing into its input


def test_staged_and_atomic_folders_get_the_umask_mode(tmp_path, umask_022):
    from sphpose_cli.utils.atomic import atomic_dir, staged_into

    with atomic_dir(tmp_path / "models") as d:  # prepare synthetic's models/ and scenes
        (d / "a.txt").write_text("a")
    with staged_into(tmp_path / "ev") as d:
        (d / "plots").mkdir()
    assert _modes(tmp_path / "models") | _modes(tmp_path / "ev") == {(True, 0o755), (False, 0o644)}
