"""`sphpose eval` on a converted YCB-Video test split with PoseCNN / DenseFusion result files."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.io import savemat

import ycb_fixtures as yf
from sphpose_cli.data.convert.ycb import prepare_ycb

run = pytest.importorskip("sphpose_cli.eval.run", reason="the evaluator (issue #2) is not there yet")


def _results(tmp_path, truth):
    """PoseCNN files i <-> keyframe.txt line i; GT poses except two shifted by 2 and 5 cm."""
    from sphpose_cli.geometry.rotations import R_to_quat_wxyz

    order = [ln for ln in (tmp_path / "src/image_sets/keyframe.txt").read_text().splitlines() if ln]
    pc, df = tmp_path / "results_PoseCNN_RSS2018", tmp_path / "Densefusion_iterative_result"
    pc.mkdir()
    df.mkdir()
    shifts = {(0, 0): 0.02, (1, 1): 0.05}
    for i, key in enumerate(order):
        tr = truth.frames[key]
        rows, rois = [], []
        for k, (c, P) in enumerate(zip(tr["cls"], tr["poses"])):
            t = P[:, 3] + [shifts.get((i, k), 0.0), 0, 0]
            rows.append(np.concatenate([R_to_quat_wxyz(P[:, :3]), t]))
            rois.append([0, c, 10, 10, 50, 50, 1.0])
        savemat(str(pc / f"{i:06d}.mat"), {"rois": np.array(rois, float), "poses": np.array(rows),
                                           "poses_icp": np.array(rows)})
        savemat(str(df / f"{i:04d}.mat"), {"poses": np.array(rows)})
    return pc, df


def test_eval_posecnn_and_densefusion_tables(tmp_path):
    truth = yf.make_ycb(tmp_path / "src", np.random.default_rng(4), videos={0: 2, 48: 3})
    prepare_ycb(tmp_path / "src", tmp_path / "out", splits=("keyframe",))
    pc, df = _results(tmp_path, truth)
    n = sum(len(truth.frames[f"0048/{f:06d}"]["cls"]) for f in (1, 2, 3))  # 3 + 3 + 1 instances
    # VOCap closed form (evaluation spec §1): AUC = m/n - (10/n) * sum of all but the largest d
    expected = 100 * (1 - 10 * 0.02 / n)
    for fmt, pred, rois in (("posecnn", pc, None), ("densefusion", df, pc)):
        s = run.run_eval(tmp_path / "out", pred, fmt=fmt, table="ycb", out_dir=tmp_path / f"eval_{fmt}",
                         rois=rois, plots=False)
        assert s["instances"] == n and s["missing"] == 0
        assert s["ALL"]["auc_add"] == pytest.approx(expected, abs=1e-9), s["ALL"]
        assert s["ALL"]["acc_adds_2cm"] < 100  # the 5 cm shift fails ADD-S < 2 cm
