"""PoseCNN and DenseFusion .mat folders, written with scipy.io.savemat on the toy dataset."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.io import savemat

from sphpose_cli.errors import InputError
from sphpose_cli.eval.matfiles import parse_poses, read_densefusion_folder, read_posecnn_folder
from sphpose_cli.eval.scoring import compute_errors
from sphpose_cli.geometry.rotations import R_to_quat_wxyz


def _rows(gts, noise=0.0, rng=None):
    q = np.stack([R_to_quat_wxyz(g.R_m2c) for g in gts])
    t = np.stack([g.t_m2c for g in gts])
    if noise:
        t = t + rng.normal(size=t.shape) * noise
    return np.concatenate([q, t], axis=1)


def _rois(ds, gts):
    cls = [ds.obj_ids.index(g.obj_id) + 1 for g in gts]  # 1-based class in dataset order
    return np.array([[0, c, 10, 20, 110, 140, 0.9] for c in cls], dtype=np.float64).reshape(-1, 7)


def write_posecnn(ds, folder, rng, drop_frame=None, single_frame=None):
    """Frame i -> %06d.mat: poses (noisy), poses_icp (exact GT), rois."""
    folder.mkdir(parents=True, exist_ok=True)
    frames = [tuple(f) for f in ds.manifest.frame_lists["keyframe"]]
    for i, (s, im) in enumerate(frames):
        gts = ds.scene_gt("test", s)[im]
        if i == drop_frame:
            gts = []
        if i == single_frame:
            gts = gts[:1]
        savemat(folder / f"{i:06d}.mat", {"rois": _rois(ds, gts), "poses": _rows(gts, 0.01, rng) if gts else np.zeros((0, 7)),
                                          "poses_icp": _rows(gts) if gts else np.zeros((0, 7))})
    return frames


def test_posecnn_icp_selectable_and_quaternion_w_first(toy, tmp_path, rng):
    frames = write_posecnn(toy, tmp_path / "pcnn", rng, drop_frame=1, single_frame=2)
    icp, st = read_posecnn_folder(tmp_path / "pcnn", toy.obj_ids, frames, icp=True)
    assert st["files"] == len(frames) and st["failed_rows"] == 0
    rows = compute_errors(toy, icp, "test")
    found = [r for r in rows if r.found]
    assert len(rows) == 18 and len(found) == 18 - 3 - 2  # frame 1 empty, frame 2 one object
    assert max(r.add_m for r in found) < 1e-9 and max(r.re_deg for r in found) < 1e-5
    missing = [r for r in rows if not r.found]
    assert all(np.isinf(r.add_m) and np.isinf(r.adds_m) for r in missing)
    raw, _ = read_posecnn_folder(tmp_path / "pcnn", toy.obj_ids, frames, icp=False)
    noisy = [r for r in compute_errors(toy, raw, "test") if r.found]
    assert min(r.te_m for r in noisy) > 1e-4  # the other variable was read


def test_single_object_3x4_trap_and_rt_stacks(toy, tmp_path, rng):
    frames = write_posecnn(toy, tmp_path / "pcnn", rng, single_frame=0)
    g = toy.scene_gt("test", frames[0][0])[frames[0][1]][0]
    RT = np.concatenate([g.R_m2c, g.t_m2c[:, None]], axis=1)            # 3x4: what loadmat gives for K = 1
    savemat(tmp_path / "pcnn" / "000000.mat", {"rois": _rois(toy, [g]), "poses": RT, "poses_icp": RT})
    preds, _ = read_posecnn_folder(tmp_path / "pcnn", toy.obj_ids, frames, icp=True)
    p0 = [p for p in preds if (p.scene_id, p.im_id) == frames[0]]
    assert len(p0) == 1 and p0[0].obj_id == g.obj_id
    np.testing.assert_allclose(p0[0].R_m2c, g.R_m2c, atol=1e-12)
    np.testing.assert_allclose(p0[0].t_m2c, g.t_m2c)
    R, t, ok = parse_poses(np.stack([RT, np.zeros((3, 4))], axis=2), tmp_path / "x.mat", "poses")
    assert ok.tolist() == [True, False]  # an all-zero [R|t] is a lost detection


def test_densefusion_zero_quaternion_is_lost_detection(toy, tmp_path, rng):
    frames = write_posecnn(toy, tmp_path / "pcnn", rng)
    df = tmp_path / "df"
    df.mkdir()
    for i, (s, im) in enumerate(frames):
        rows = _rows(toy.scene_gt("test", s)[im])
        if i == 0:
            rows[1] = 0.0  # DenseFusion's ZeroDivisionError row
        savemat(df / f"{i:04d}.mat", {"poses": rows})
    preds, st = read_densefusion_folder(df, tmp_path / "pcnn", toy.obj_ids, frames)
    assert st["failed_rows"] == 1
    rows = compute_errors(toy, preds, "test")
    lost = [r for r in rows if not r.found]
    assert len(lost) == 1 and (lost[0].scene_id, lost[0].im_id, lost[0].obj_id) == (*frames[0], toy.obj_ids[1])
    assert max(r.adds_m for r in rows if r.found) < 1e-9


def test_bad_mat_inputs(toy, tmp_path, rng):
    frames = write_posecnn(toy, tmp_path / "pcnn", rng)
    folder = tmp_path / "pcnn"
    (folder / "000003.mat").unlink()
    with pytest.raises(InputError, match=r"000003\.mat: result file not found"):
        read_posecnn_folder(folder, toy.obj_ids, frames)
    (folder / "000003.mat").write_bytes(b"not a mat file at all" * 10)
    with pytest.raises(InputError, match=r"000003\.mat: unreadable \.mat"):
        read_posecnn_folder(folder, toy.obj_ids, frames)
    savemat(folder / "000003.mat", {"rois": _rois(toy, toy.scene_gt("test", 48)[1])})
    with pytest.raises(InputError, match="no variable 'poses'"):
        read_posecnn_folder(folder, toy.obj_ids, frames)
    gts = toy.scene_gt("test", 48)[1]
    savemat(folder / "000003.mat", {"rois": _rois(toy, gts), "poses": _rows(gts[:2])})
    with pytest.raises(InputError, match="2 pose rows but 3 rois rows"):
        read_posecnn_folder(folder, toy.obj_ids, frames)
    bad = _rois(toy, gts)
    bad[0, 1] = 22
    savemat(folder / "000003.mat", {"rois": bad, "poses": _rows(gts)})
    with pytest.raises(InputError, match=r"class 22 not in 1\.\.3"):
        read_posecnn_folder(folder, toy.obj_ids, frames)
    with pytest.raises(InputError, match="rois folder"):
        read_densefusion_folder(folder, tmp_path / "nope", toy.obj_ids, frames)
