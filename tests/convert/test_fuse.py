"""PVNet fuse composition onto VOC / SUN2012 JPEGImages backgrounds."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

import lm_fixtures as lf
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.convert.fuse import find_backgrounds
from sphpose_cli.data.convert.linemod import prepare_linemod
from sphpose_cli.data.images import read_mask, read_rgb, read_u16
from sphpose_cli.errors import InputError

N = 5


@pytest.fixture(scope="module")
def fused(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuse")
    truth = lf.make_linemod(root / "src", np.random.default_rng(7))
    bg = lf.make_backgrounds(root, "voc")
    prepare_linemod(root / "src", root / "out", backgrounds=bg, n_fuse=N, seed=3)
    return root, truth


def _records(out):
    return [json.loads((out / "fuse" / f"{i:06d}_info.json").read_text()) for i in range(N)]


def test_fuse_instances_are_exact_shifts_of_training_frames(fused):
    root, truth = fused
    ds = BopDataset(root / "out")
    assert "train_fuse" in ds.split_role("train")
    seen = 0
    for rec in _records(root / "out"):
        i = rec["im_id"]
        for p in rec["instances"]:
            obj, (br, bc) = p["obj_id"], p["begins"]
            src = truth[p["src"]]
            assert int(p["src"].split("/")[1]) % 2 == 0  # a training frame (train.txt = even ids)
            (g,) = ds.scene_gt("train_fuse", obj)[i]
            np.testing.assert_array_equal(g.R_m2c, src["R"])
            np.testing.assert_allclose(g.t_m2c, src["t_mm"] / 1000, atol=1e-12)
            K = ds.scene_camera("train_fuse", obj)[i].K
            np.testing.assert_allclose(K[0, 2] - src["K"][0, 2], bc)  # cx += begin col
            np.testing.assert_allclose(K[1, 2] - src["K"][1, 2], br)  # cy += begin row
            # a model point projects exactly `begins` away from where it was in the source frame
            x = g.R_m2c @ np.array([0.01, -0.02, 0.015]) + g.t_m2c
            uv_src, uv_new = src["K"] @ x, K @ x
            np.testing.assert_allclose(uv_new[:2] / uv_new[2] - uv_src[:2] / uv_src[2], [bc, br], atol=1e-9)
            full = read_mask(ds.mask_path("train_fuse", obj, i, 0, visib=False))
            vis = read_mask(ds.mask_path("train_fuse", obj, i, 0))
            shifted = np.zeros_like(src["mask"])
            ys, xs = np.nonzero(src["mask"])
            shifted[ys + br, xs + bc] = True
            np.testing.assert_array_equal(full, shifted)  # the pasted crop
            assert not (vis & ~full).any() and vis.sum() >= 400
            assert ds.scene_camera("train_fuse", obj)[i].depth_scale == 1.0
            depth = read_u16(ds.depth_path("train_fuse", obj, i))  # mm
            yv, xv = np.nonzero(vis)
            np.testing.assert_array_equal(depth[yv, xv], src["depth"][yv - br, xv - bc])  # depth pasted, mm
            rgb = read_rgb(ds.rgb_path("train_fuse", obj, i)).astype(int)
            inner = cv2.erode(vis.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0  # away from JPEG edges
            yi, xi = np.nonzero(inner)
            assert np.abs(rgb[yi, xi] - src["rgb"][yi - br, xi - bc]).mean() < 4
            seen += 1
    assert seen > 20


def test_small_objects_dropped_and_depth_undefined_elsewhere(fused):
    root, _ = fused
    ds = BopDataset(root / "out")
    assert lf.TINY not in ds.scene_ids("train_fuse")  # 225 px < 400: never kept
    from sphpose_cli.data.convert.common import read_any
    lab = read_any(root / "out" / "fuse" / "000000_label.png")
    assert (lab == lf.TINY).sum() == 225  # it was pasted, then dropped
    dep = read_any(root / "out" / "fuse" / "000000_depth.png")
    assert (dep[lab == 0] == 0).all() and (dep[lab > 0] > 0).mean() > 0.99


def test_deterministic_resumable_and_worker_independent(fused, tmp_path):
    root, _ = fused
    bg = lf.make_backgrounds(tmp_path, "sun")
    assert [p.name for p in find_backgrounds(bg)] == ["sun_a0000.jpg", "sun_a0001.jpg", "sun_a0002.jpg"]
    a, b = tmp_path / "a", tmp_path / "b"
    prepare_linemod(root / "src", a, backgrounds=bg, n_fuse=4, seed=1)
    prepare_linemod(root / "src", b, backgrounds=bg, n_fuse=4, seed=1, workers=2)
    ra = [json.loads((a / "fuse" / f"{i:06d}_info.json").read_text()) for i in range(4)]
    rb = [json.loads((b / "fuse" / f"{i:06d}_info.json").read_text()) for i in range(4)]
    assert ra == rb
    (a / "fuse" / "000002_info.json").unlink()
    rep = prepare_linemod(root / "src", a, backgrounds=bg, n_fuse=4, seed=1)
    assert rep.counts["fuse_images_written"] == 1
    assert json.loads((a / "fuse" / "000002_info.json").read_text()) == ra[2]
    for p in (a / "train_fuse").rglob("scene_*.json"):
        assert p.read_bytes() == (b / p.relative_to(a)).read_bytes()
    rep = prepare_linemod(root / "src", a, backgrounds=bg, n_fuse=4, seed=2)  # new seed: redone
    assert rep.counts["fuse_images_written"] == 4


def test_background_folder_errors(tmp_path):
    (tmp_path / "VOC2012" / "JPEGImages").mkdir(parents=True)
    with pytest.raises(InputError, match="no JPEG backgrounds found"):
        find_backgrounds(tmp_path / "VOC2012")
    with pytest.raises(InputError, match="backgrounds folder not found"):
        find_backgrounds(tmp_path / "nope")
