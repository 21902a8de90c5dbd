"""`sphpose eval` end to end (typer CliRunner and one subprocess), bad input -> one line, exit 2."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.io import savemat
from typer.testing import CliRunner

from sphpose_cli.cli.main import app
from sphpose_cli.eval.predictions import PosePrediction, write_bop_csv
from sphpose_cli.geometry.rotations import R_to_quat_wxyz

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()


@pytest.fixture(scope="module")
def preds_csv(toy, tmp_path_factory):
    rng = np.random.default_rng(3)
    preds = []
    for s, i in toy.frames("test"):
        for g in toy.scene_gt("test", s)[i]:
            if (s, i, g.obj_id) != (49, 2, 1):  # one missing instance
                preds.append(PosePrediction(s, i, g.obj_id, 1.0, g.R_m2c, g.t_m2c + rng.normal(size=3) * 0.01))
    path = tmp_path_factory.mktemp("preds") / "mine.csv"
    write_bop_csv(path, preds)
    return path


def _eval(*args):
    return runner.invoke(app, ["eval", *map(str, args)])


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_eval_ycb_end_to_end(toy_root, preds_csv, tmp_path):
    out = tmp_path / "out"
    res = _eval("--data", toy_root, "--predictions", preds_csv, "--table", "ycb", "--out", out, "--name", "Mine")
    assert res.exit_code == 0, res.output
    assert "ALL" in res.stdout and "17/18" in res.stdout
    for f in ("errors.csv", "table_ycb.csv", "table_ycb.md", "table_ycb.tex", "summary.json", "plots/ALL.png",
              "plots/000002_toy_cylinder.png"):
        assert (out / f).is_file(), f
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no staging leftovers
    err = _read_csv(out / "errors.csv")
    assert len(err) == 18 and sum(r["found"] == "0" for r in err) == 1
    tab = _read_csv(out / "table_ycb.csv")
    assert [r["object"] for r in tab] == ["toy_box", "toy_cylinder", "toy_lshape", "ALL", "MEAN"]
    assert tab[1]["symmetric"] == "1" and tab[3]["instances"] == "18"
    assert "| Mine |" in (out / "table_ycb.md").read_text()


def test_eval_linemod_and_retable_from_errors(toy_root, preds_csv, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert _eval("--data", toy_root, "--predictions", preds_csv, "--table", "linemod", "--out", a,
                 "--no-plots").exit_code == 0
    assert not (a / "plots").exists()
    assert _eval("--data", toy_root, "--predictions", preds_csv, "--table", "ycb", "--out", b).exit_code == 0
    res = _eval("--data", toy_root, "--predictions", b / "errors.csv", "--format", "errors", "--table", "linemod",
                "--out", b, "--no-plots")
    assert res.exit_code == 0, res.output
    assert (a / "table_linemod.csv").read_text() == (b / "table_linemod.csv").read_text()
    assert (b / "table_ycb.csv").is_file()  # earlier outputs in OUT_DIR are kept


def _posecnn_folder(toy, folder, zero_first=False):
    folder.mkdir()
    df = folder.parent / "df"
    df.mkdir()
    for i, (s, im) in enumerate(toy.manifest.frame_lists["keyframe"]):
        gts = toy.scene_gt("test", s)[im]
        rows = np.array([[*R_to_quat_wxyz(g.R_m2c), *g.t_m2c] for g in gts])
        rois = np.array([[0, toy.obj_ids.index(g.obj_id) + 1, 0, 0, 9, 9, 1.0] for g in gts], dtype=float)
        savemat(folder / f"{i:06d}.mat", {"rois": rois, "poses": rows + 0.01, "poses_icp": rows})
        if zero_first and i == 0:
            rows[0] = 0.0
        savemat(df / f"{i:04d}.mat", {"poses": rows})
    return folder, df


def test_eval_posecnn_and_densefusion(toy, toy_root, tmp_path):
    pc, df = _posecnn_folder(toy, tmp_path / "pcnn", zero_first=True)
    res = _eval("--data", toy_root, "--predictions", pc, "--format", "posecnn", "--posecnn-icp", "--table", "ycb",
                "--out", tmp_path / "o1", "--no-plots")
    assert res.exit_code == 0, res.output
    tab = _read_csv(tmp_path / "o1" / "table_ycb.csv")
    assert float(tab[3]["auc_add"]) == pytest.approx(100.0)   # poses_icp = GT exactly
    res = _eval("--data", toy_root, "--predictions", df, "--format", "densefusion", "--rois", pc,
                "--targets", toy_root / "keyframe.txt", "--table", "ycb", "--out", tmp_path / "o2", "--no-plots")
    assert res.exit_code == 0, res.output
    err = _read_csv(tmp_path / "o2" / "errors.csv")
    assert sum(r["found"] == "0" for r in err) == 1            # the zero row: a lost detection
    res = _eval("--data", toy_root, "--predictions", df, "--format", "densefusion", "--table", "ycb",
                "--out", tmp_path / "o3")
    assert res.exit_code == 2 and "--rois" in res.stderr


BAD_LINES = {
    "non_numeric": ("48,1,1,1.0,1 0 0 0 1 0 0 0 1,0 0 abc,-1", "mine.csv:3: t is not numeric"),
    "not_rotation": ("48,1,1,1.0,1 0 0 0 1 0 0 0 2,0 0 900,-1", "mine.csv:3: R is not a rotation"),
    "unknown_obj": ("48,1,9,1.0,1 0 0 0 1 0 0 0 1,0 0 900,-1", "mine.csv:3: unknown obj_id 9"),
    "fields": ("48,1,1,1.0", "mine.csv:3: expected 7 comma-separated fields"),
    "inf": ("48,1,1,1.0,1 0 0 0 1 0 0 0 1,0 0 inf,-1", "mine.csv:3: t has NaN or inf"),
}


def _assert_one_line_no_output(res, msg, out):
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sphpose: error: ") and msg in lines[0], res.stderr
    assert "Traceback" not in res.output
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("case", sorted(BAD_LINES))
def test_bad_csv_one_line_exit_2_no_files(toy_root, tmp_path, case):
    line, msg = BAD_LINES[case]
    p = tmp_path / "mine.csv"
    p.write_text(f"scene_id,im_id,obj_id,score,R,t,time\n48,1,2,1.0,1 0 0 0 1 0 0 0 1,0 0 900,-1\n{line}\n")
    out = tmp_path / "out"
    _assert_one_line_no_output(_eval("--data", toy_root, "--predictions", p, "--table", "ycb", "--out", out), msg, out)


def test_other_bad_inputs(toy, toy_root, preds_csv, tmp_path):
    out = tmp_path / "out"
    (tmp_path / "notbop").mkdir()
    _assert_one_line_no_output(_eval("--data", tmp_path / "notbop", "--predictions", preds_csv, "--table", "ycb",
                                     "--out", out), "not a BOP dataset", out)
    _assert_one_line_no_output(_eval("--data", toy_root, "--predictions", tmp_path / "none.csv", "--table", "ycb",
                                     "--out", out), "predictions file not found", out)
    _assert_one_line_no_output(_eval("--data", toy_root, "--predictions", preds_csv, "--table", "bop",
                                     "--out", out), "unknown --table 'bop'", out)
    pc, _ = _posecnn_folder(toy, tmp_path / "pcnn")
    (pc / "000004.mat").unlink()
    _assert_one_line_no_output(_eval("--data", toy_root, "--predictions", pc, "--format", "posecnn", "--table", "ycb",
                                     "--out", out), "000004.mat: result file not found", out)
    kf = tmp_path / "kf.txt"
    kf.write_text("0048/000001\n0048/0000x1\n")
    _assert_one_line_no_output(_eval("--data", toy_root, "--predictions", preds_csv, "--targets", kf, "--table", "ycb",
                                     "--out", out), "kf.txt:2: expected 'SSSS/FFFFFF'", out)


def test_subprocess_module_entry_and_no_torch(toy_root, preds_csv, tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "sphpose_cli", "eval", "--data", str(toy_root), "--predictions",
                          str(preds_csv), "--table", "linemod", "--out", str(out), "--no-plots"],
                         capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert res.returncode == 0, res.stderr
    assert (out / "table_linemod.csv").is_file()
    code = ("import sys\nfrom sphpose_cli.cli.main import app\n"
            "try:\n    app(sys.argv[1:])\nexcept SystemExit as e:\n    rc = e.code\n"
            "print('TORCH_LOADED' if 'torch' in sys.modules else 'NO_TORCH', rc)\n")
    res = subprocess.run([sys.executable, "-c", code, "eval", "--data", str(toy_root), "--predictions", str(preds_csv),
                          "--table", "ycb", "--out", str(tmp_path / "o2")], capture_output=True, text=True, env=env,
                         cwd=ROOT, timeout=120)
    assert res.stdout.strip().splitlines()[-1] == "NO_TORCH 0", res.stdout + res.stderr


@pytest.mark.parametrize("where", ["file", "below_file"])
def test_out_that_is_a_file_is_refused_before_scoring(toy_root, preds_csv, tmp_path, monkeypatch, where):
    import sphpose_cli.eval.run as run_mod

    def no_scoring(*a, **k):
        raise AssertionError("scored before checking --out")

    monkeypatch.setattr(run_mod, "compute_errors", no_scoring)
    monkeypatch.setattr(run_mod, "BopDataset", no_scoring)
    blocker = tmp_path / "taken"
    blocker.write_text("keep me\n")
    out = blocker if where == "file" else blocker / "sub" / "out"
    before = sorted(p.name for p in tmp_path.iterdir())
    res = _eval("--data", toy_root, "--predictions", preds_csv, "--table", "ycb", "--out", out)
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sphpose: error: ") and "taken" in lines[0], res.stderr
    assert "existing file" in lines[0] or "is a file" in lines[0]
    assert "Traceback" not in res.output
    assert blocker.read_text() == "keep me\n" and sorted(p.name for p in tmp_path.iterdir()) == before


def test_eval_reports_scoring_progress(toy, preds_csv, tmp_path):
    from sphpose_cli.eval.run import run_eval
    from tests.progress_log import ProgressLog

    log = ProgressLog()
    summary = run_eval(toy, preds_csv, table="ycb", out_dir=tmp_path / "out", plots=False, progress=log)
    starts = log.of("start")
    n_rows = len(preds_csv.read_text().strip().splitlines()) - 1     # one prediction per found instance
    names = {o.name for o in toy.objects.values()}
    assert [s[2] for s in starts] == ["score"] and starts[0][1] == summary["found"] == n_rows
    assert log.done_per_stage() == {"score": n_rows}
    assert len(log.of("advance")) == len(names)                      # one per object
    assert {a[2] for a in log.of("advance")} == names
