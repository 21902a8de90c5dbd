"""`sphpose eval` on inputs as the ecosystem writes them, and on datasets broken at eval time
(issue 15, classes 4, 7, 10, 11): one fixture per class, the real command."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from scipy.io import savemat
from typer.testing import CliRunner

from sphpose_cli.cli.main import app
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.manifest import load_manifest
from sphpose_cli.eval.predictions import BOP_HEADER, PosePrediction, format_bop_line
from sphpose_cli.geometry.rotations import R_to_quat_wxyz

runner = CliRunner()


def _eval(*args):
    return runner.invoke(app, ["eval", *map(str, args)])


def _summary(out):
    return json.loads((out / "summary.json").read_text())


def _one_line(res, *msgs):
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sphpose: error: "), res.stderr
    for m in msgs:
        assert m in lines[0], lines[0]


# --------------------------------------------------------------------------- class 7: CSV dialects


@pytest.fixture(scope="module")
def exact_lines(toy):
    """Exact predictions for every GT instance of the toy test split, as CSV lines (no header)."""
    return [format_bop_line(PosePrediction(s, i, g.obj_id, 1.0, g.R_m2c, g.t_m2c))
            for s, i in toy.frames("test") for g in toy.scene_gt("test", s)[i]]


def _reorder(lines, order):
    cols = BOP_HEADER.split(",")
    idx = [cols.index(c) for c in order]
    return [",".join(order)] + [",".join(line.split(",")[k] for k in idx) for line in lines]


DIALECTS = {
    "bom_crlf": lambda lines: ("\ufeff" + "\r\n".join([BOP_HEADER] + lines) + "\r\n").encode("utf-8"),
    "any_order": lambda lines: "\n".join(_reorder(lines, ["t", "obj_id", "time", "R", "im_id", "score",
                                                          "scene_id"])).encode(),
    "no_time_extra_col": lambda lines: "\n".join(
        _reorder(lines, ["scene_id", "im_id", "obj_id", "score", "R", "t"])).replace("\n", ",x\n").encode()
        .replace(b"scene_id,im_id,obj_id,score,R,t,x", b"scene_id,im_id,obj_id,score,R,t,note"),
    "no_header": lambda lines: "\n".join(lines).encode(),
}


@pytest.mark.parametrize("dialect", sorted(DIALECTS))
def test_csv_dialects_score_the_same(toy_root, exact_lines, tmp_path, dialect):
    p = tmp_path / "preds.csv"
    p.write_bytes(DIALECTS[dialect](exact_lines))
    res = _eval("--data", toy_root, "--predictions", p, "--table", "ycb", "--out", tmp_path / "o", "--no-plots")
    assert res.exit_code == 0, res.output
    s = _summary(tmp_path / "o")
    assert s["found"] == s["instances"] == len(exact_lines) and s["ALL"]["auc_add"] == pytest.approx(100.0)
    assert s["warnings"] == []


def test_header_lacking_a_column_names_it(toy_root, exact_lines, tmp_path):
    p = tmp_path / "preds.csv"
    p.write_text("\n".join(_reorder(exact_lines, ["scene_id", "im_id", "score", "R", "t", "time"])) + "\n")
    _one_line(_eval("--data", toy_root, "--predictions", p, "--table", "ycb", "--out", tmp_path / "o"),
              "preds.csv:1", "lacks column 'obj_id'")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("text", ["", BOP_HEADER + "\n", "\ufeff" + BOP_HEADER + "\r\n"])
def test_empty_predictions_score_with_a_warning(toy_root, tmp_path, text):
    p = tmp_path / "preds.csv"
    p.write_bytes(text.encode("utf-8"))
    res = _eval("--data", toy_root, "--predictions", p, "--table", "ycb", "--out", tmp_path / "o", "--no-plots")
    assert res.exit_code == 0, res.output
    s = _summary(tmp_path / "o")
    assert s["found"] == 0 and s["instances"] == 18 and s["ALL"]["auc_adds"] == 0.0
    assert "sphpose: warning: no prediction matched any of the 18" in res.stderr


def test_rows_outside_the_targets_are_counted_and_ignored(toy_root, exact_lines, tmp_path):
    rest = exact_lines[0].split(",", 2)[2]
    extra = ["77,0," + rest, "48,999," + rest]  # a scene and an image the split does not have
    p = tmp_path / "preds.csv"
    p.write_text("\n".join([BOP_HEADER] + exact_lines + extra) + "\n")
    res = _eval("--data", toy_root, "--predictions", p, "--table", "ycb", "--out", tmp_path / "o", "--no-plots")
    assert res.exit_code == 0, res.output
    s = _summary(tmp_path / "o")
    assert s["ignored_rows"] == 2 and s["found"] == 18
    assert "2 of 20 prediction rows are for images outside the evaluated targets" in res.stderr
    # with targets: rows for the other test images are ignored too
    (tmp_path / "kf.txt").write_text("0048/000001\n")
    res = _eval("--data", toy_root, "--predictions", p, "--table", "ycb", "--out", tmp_path / "o2", "--no-plots",
                "--targets", tmp_path / "kf.txt")
    assert res.exit_code == 0, res.output
    s2 = _summary(tmp_path / "o2")
    assert s2["instances"] == s2["found"] == 3 and s2["ignored_rows"] == 17


def test_obj_id_without_a_model_stays_an_error(toy_root, exact_lines, tmp_path):
    bad = exact_lines[0].split(",")
    bad[2] = "9"
    p = tmp_path / "preds.csv"
    p.write_text("\n".join([BOP_HEADER, ",".join(bad)]) + "\n")
    _one_line(_eval("--data", toy_root, "--predictions", p, "--table", "ycb", "--out", tmp_path / "o"),
              "preds.csv:2", "unknown obj_id 9", "no model")


# --------------------------------------------------------------------------- class 4: datasets broken at eval time


def _scene_without_gt(root):
    (root / "test" / "000049" / "scene_gt.json").unlink()
    return "000049/scene_gt.json", "no ground truth"


def _object_missing_from_models_info(root):
    p = root / "models" / "models_info.json"
    info = json.loads(p.read_text())
    del info["3"]
    p.write_text(json.dumps(info))
    return "models_info.json", "no entry for obj_id 3"


@pytest.fixture
def broken_eval_dataset(toy_root, tmp_path, request):
    root = tmp_path / "toy"
    shutil.copytree(toy_root, root)
    return root, *request.param(root)


@pytest.mark.parametrize("broken_eval_dataset", [_scene_without_gt, _object_missing_from_models_info],
                         indirect=True, ids=lambda f: f.__name__.strip("_"))
def test_broken_dataset_is_a_dataset_error(broken_eval_dataset, exact_lines, tmp_path):
    root, named, what = broken_eval_dataset
    p = tmp_path / "preds.csv"
    p.write_text("\n".join([BOP_HEADER] + exact_lines) + "\n")
    res = _eval("--data", root, "--predictions", p, "--table", "ycb", "--out", tmp_path / "o")
    _one_line(res, named, what)
    assert "preds.csv" not in res.stderr  # the dataset is blamed, not the predictions
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- classes 10 + 11: YCB result folders


OFFSETS_MM = {"1": [0.5575, 1.7005, 4.805], "2": [-3.0, 2.0, 1.0], "3": [0.0, -6.5, 2.25]}


def _with_frame(toy_root, root, frame: str, offsets: bool):
    """A copy of the toy dataset whose manifest says its models are in ``frame``."""
    shutil.copytree(toy_root, root)
    man = load_manifest(root)
    man.name = "ycbv"
    man.model_frame = {"bop": "BOP 'ycbv' frame: the original YCB-Video models ...",
                       "orig": "Original YCB-Video model frame (models/<class>/points.xyz), in mm."}[frame]
    if offsets:
        man.stats = {"ycbv_offset_mm": OFFSETS_MM}
    man.save(root)
    return root


def _result_folder(ds, folder, name_fmt, shift: bool):
    """PoseCNN-style files whose poses_icp are the GT in the original frames (t_orig = t_bop + R v)."""
    folder.mkdir()
    for i, (s, im) in enumerate(ds.manifest.frame_lists["keyframe"]):
        gts = ds.scene_gt("test", s)[im]
        rows = []
        for g in gts:
            v = np.asarray(OFFSETS_MM[str(g.obj_id)]) / 1000.0
            t = g.t_m2c + (g.R_m2c @ v if shift else 0.0)
            rows.append([*R_to_quat_wxyz(g.R_m2c), *t])
        rois = np.array([[0, ds.obj_ids.index(g.obj_id) + 1, 0, 0, 9, 9, 1.0] for g in gts], dtype=float)
        rows = np.array(rows)
        savemat(folder / name_fmt.format(i), {"rois": rois, "poses": rows, "poses_icp": rows,
                                              "poses_multiview": rows, "poses_multiview_icp": rows})
    return folder


@pytest.mark.parametrize("name_fmt", ["{:06d}.mat", "{:04d}.mat"], ids=["rss2018", "toolbox_results_PoseCNN"])
def test_original_frame_results_on_bop_ycbv_are_shifted(toy_root, tmp_path, name_fmt):
    root = _with_frame(toy_root, tmp_path / "ycbv", "bop", offsets=True)
    pc = _result_folder(BopDataset(root), tmp_path / "results_PoseCNN", name_fmt, shift=True)
    res = _eval("--data", root, "--predictions", pc, "--format", "posecnn", "--posecnn-icp", "--table", "ycb",
                "--out", tmp_path / "o", "--no-plots")
    assert res.exit_code == 0, res.output
    s = _summary(tmp_path / "o")
    assert s["found"] == 18 and s["ALL"]["auc_add"] == pytest.approx(100.0, abs=1e-9)
    assert "t_bop = t_orig - R*v" in s["frame_conversion"]
    errs = (tmp_path / "o" / "errors.csv").read_text().splitlines()[1:]
    assert max(float(e.split(",")[5]) for e in errs) < 1e-9  # ADD = 0: the offset was applied exactly


def test_original_frame_results_on_bop_ycbv_without_offsets_are_refused(toy_root, tmp_path):
    root = _with_frame(toy_root, tmp_path / "ycbv", "bop", offsets=False)
    pc = _result_folder(BopDataset(root), tmp_path / "pc", "{:06d}.mat", shift=True)
    res = _eval("--data", root, "--predictions", pc, "--format", "posecnn", "--table", "ycb", "--out", tmp_path / "o")
    _one_line(res, "original YCB-Video model frames", "ycbv")
    assert not (tmp_path / "o").exists()


def test_original_frame_dataset_takes_results_unchanged(toy_root, tmp_path):
    root = _with_frame(toy_root, tmp_path / "ycb", "orig", offsets=True)
    pc = _result_folder(BopDataset(root), tmp_path / "pc", "{:04d}.mat", shift=False)
    res = _eval("--data", root, "--predictions", pc, "--format", "posecnn", "--posecnn-icp", "--table", "ycb",
                "--out", tmp_path / "o", "--no-plots")
    assert res.exit_code == 0, res.output
    s = _summary(tmp_path / "o")
    assert s["frame_conversion"] == "none" and s["ALL"]["auc_add"] == pytest.approx(100.0, abs=1e-9)


def test_result_folder_without_first_file_names_both_layouts(toy_root, tmp_path):
    (tmp_path / "empty").mkdir()
    _one_line(_eval("--data", toy_root, "--predictions", tmp_path / "empty", "--format", "posecnn", "--table", "ycb",
                    "--out", tmp_path / "o"), "000000.mat", "0000.mat")
