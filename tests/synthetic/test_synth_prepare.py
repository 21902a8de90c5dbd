"""prepare_synthetic: BOP layout, exact depth/mask/pose agreement, determinism, resume, bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sphpose_cli.data.bop import BopDataset, gt_info_from_masks
from sphpose_cli.data.images import read_mask, read_u16
from sphpose_cli.data.synthetic.prepare import prepare_synthetic
from sphpose_cli.errors import InputError, SphposeError
from tests.progress_log import ProgressLog

ANNOT = ("scene_gt.json", "scene_camera.json", "scene_gt_info.json")


def _annotations(root: Path) -> dict[str, bytes]:
    files = [p for p in root.rglob("*.json") if not p.name.startswith(".")]
    return {str(p.relative_to(root)): p.read_bytes() for p in files if p.name != "dataset.json"} | {
        "models_info": (root / "models" / "models_info.json").read_bytes()}


def test_layout_and_manifest(tiny_dataset):
    root = tiny_dataset
    for p in ("camera.json", "dataset.json", "models/models_info.json", "models/obj_000001.ply",
              "test_targets_bop19.json", "train_pbr/000001/rgb/000000.jpg", "test/000002/rgb/000002.png",
              "test/000001/depth/000000.png", "test/000001/mask/000000_000000.png",
              "test/000001/mask_visib/000000_000000.png"):
        assert (root / p).is_file(), p
    ds = BopDataset(root)
    man = json.loads((root / "dataset.json").read_text())
    assert [o["name"] for o in man["objects"]] == ["bowl", "foam_brick", "clamp", "print_box", "drill", "mug"]
    assert man["symmetric_obj_ids"] == [1, 2, 3] and ds.symmetric_obj_ids == [1, 2, 3]
    assert man["splits"]["train"] == ["train_pbr"] and man["splits"]["test"] == ["test"]
    assert man["provenance"]["seed"] == 7 and man["provenance"]["profile"] == "mini"
    assert man["provenance"]["generator"].startswith("sphpose-synthetic")
    zs = [g.t_m2c[2] for s in ds.scene_ids("train_pbr") for gts in ds.scene_gt("train_pbr", s).values() for g in gts]
    assert man["stats"]["mean_object_depth_m"] == pytest.approx(np.mean(zs), abs=1e-9)
    assert ds.frames("test") == [(s, i) for s in (1, 2) for i in range(3)]
    cam = ds.camera_json()
    assert (cam["width"], cam["height"]) == (160, 120)
    info = ds.objects[1]
    assert info.symmetries_continuous and np.allclose(info.symmetries_continuous[0]["axis"], [0, 0, 1])
    assert len(ds.objects[2].symmetries_discrete) == 3 and len(ds.objects[3].symmetries_discrete) == 1
    assert not ds.objects[6].symmetries_discrete and not ds.objects[6].symmetric
    # diameter equals the largest vertex distance of the written model
    from scipy.spatial.distance import pdist

    v = ds.model(2).vertices
    assert info.diameter_m > 0 and ds.objects[2].diameter_m == pytest.approx(pdist(v).max(), abs=1e-6)


def test_depth_inside_visible_masks_lies_on_model_surface(tiny_dataset):
    """Back-project every visible depth pixel, map it into the model frame by the GT pose: on the surface."""
    import trimesh

    from sphpose_cli.geometry.camera import depth_to_points

    ds = BopDataset(tiny_dataset)
    meshes = {i: trimesh.Trimesh(ds.model(i).vertices, ds.model(i).faces, process=False) for i in ds.obj_ids}
    n_checked = 0
    for split in ("test", "train_pbr"):
        for scene, im in ds.frames(split)[:4]:
            depth = ds.read_depth_m(split, scene, im)
            K = ds.scene_camera(split, scene)[im].K
            for gt_id, g in enumerate(ds.scene_gt(split, scene)[im]):
                mask = read_mask(ds.mask_path(split, scene, im, gt_id))
                pts_c, _ = depth_to_points(depth, K, mask)
                if len(pts_c) == 0:
                    continue
                pts_m = (pts_c - g.t_m2c) @ g.R_m2c  # R^T (x_c - t)
                _, dist, _ = trimesh.proximity.closest_point(meshes[g.obj_id], pts_m)
                assert np.percentile(dist, 99.5) < 1e-3 and dist.max() < 3e-3, (split, scene, im, gt_id, dist.max())
                n_checked += len(pts_c)
    assert n_checked > 5000


def test_gt_info_agrees_with_masks(tiny_dataset):
    ds = BopDataset(tiny_dataset)
    for split in ("train_pbr", "test"):
        for scene in ds.scene_ids(split):
            infos = ds.scene_gt_info(split, scene)
            for im, gts in ds.scene_gt(split, scene).items():
                raw = read_u16(ds.depth_path(split, scene, im))
                assert len(infos[im]) == len(gts) >= 1
                for gt_id, info in enumerate(infos[im]):
                    full = read_mask(ds.mask_path(split, scene, im, gt_id, visib=False))
                    vis = read_mask(ds.mask_path(split, scene, im, gt_id))
                    assert not np.any(vis & ~full)
                    assert info == gt_info_from_masks(full, vis, raw > 0)
                    assert info["px_count_all"] == full.sum() > 0
                    ys, xs = np.nonzero(vis)
                    if len(xs):
                        assert info["bbox_visib"] == [xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1]
                    assert info["visib_fract"] == pytest.approx(vis.sum() / full.sum())


def test_deterministic_and_worker_independent(tiny_dataset, tmp_path):
    out = tmp_path / "again"
    prepare_synthetic(out, "mini", seed=7, limit_frames=3, limit_scenes=2, noise=False, workers=2)
    assert _annotations(out) == _annotations(tiny_dataset)
    other = tmp_path / "seed8"
    prepare_synthetic(other, "mini", seed=8, limit_frames=3, limit_scenes=1, noise=False)
    assert (other / "test/000001/scene_gt.json").read_bytes() != (tiny_dataset / "test/000001/scene_gt.json").read_bytes()


def test_resume_after_kill_and_no_redo(tiny_dataset, tmp_path):
    out = tmp_path / "ds"
    shutil.copytree(tiny_dataset, out)
    # a killed run: the manifest not yet written, one scene missing, a half-written temp scene left
    (out / "dataset.json").unlink()
    shutil.rmtree(out / "test" / "000002")
    (out / "test" / ".000002.abc.tmp").mkdir()
    (out / "test" / ".000002.abc.tmp" / "junk").write_text("x")
    before = (out / "train_pbr/000001/scene_gt.json").stat().st_mtime_ns
    log = ProgressLog()
    s = prepare_synthetic(out, "mini", seed=7, limit_frames=3, limit_scenes=2, noise=False, progress=log)
    assert s["rendered_frames"] == 3 and s["status"] == "resumed"
    assert log.of("start") == [("start", 12, "render", 9)] and log.done_per_stage() == {"render": 12}
    assert (out / "train_pbr/000001/scene_gt.json").stat().st_mtime_ns == before
    assert not list((out / "test").glob(".*"))
    assert _annotations(out) == _annotations(tiny_dataset)
    s = prepare_synthetic(out, "mini", seed=7, limit_frames=3, limit_scenes=2, noise=False)
    assert s["status"] == "already complete" and s["rendered_frames"] == 0


def test_out_folder_with_other_dataset_is_refused(tiny_dataset, tmp_path):
    before = sorted(p.name for p in tiny_dataset.rglob("*"))
    with pytest.raises(InputError, match="different synthetic dataset"):
        prepare_synthetic(tiny_dataset, "mini", seed=8, limit_frames=3, limit_scenes=2, noise=False)
    assert sorted(p.name for p in tiny_dataset.rglob("*")) == before
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty"):
        prepare_synthetic(foreign, "mini", limit_frames=1, limit_scenes=1)
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]


def test_bad_backgrounds_and_profile(tmp_path):
    empty = tmp_path / "bg"
    empty.mkdir()
    (empty / "readme.txt").write_text("no images")
    with pytest.raises(InputError, match="no JPEG/PNG") as e:
        prepare_synthetic(tmp_path / "o", "mini", backgrounds_dir=empty, limit_frames=1, limit_scenes=1)
    assert str(empty) in str(e.value)
    (empty / "a.jpg").write_bytes(np.random.default_rng(0).bytes(500))  # only unreadable images
    (empty / "b.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"cut short")
    with pytest.raises(InputError, match="none of the 2 images in the backgrounds folder is readable"):
        prepare_synthetic(tmp_path / "o", "mini", backgrounds_dir=empty, limit_frames=1, limit_scenes=1)
    with pytest.raises(SphposeError, match="unknown profile"):
        prepare_synthetic(tmp_path / "o", "huge")
    assert not (tmp_path / "o").exists()


def test_backgrounds_folder_is_used(tmp_path):
    """A VOC-like folder: its (single, flat magenta) image shows where no object or table is."""
    from sphpose_cli.data.images import read_rgb, write_rgb

    bg = tmp_path / "VOC" / "JPEGImages"
    write_rgb(bg / "a.png", np.tile(np.array([255, 0, 255], np.uint8), (60, 80, 1)))
    out = tmp_path / "o"
    prepare_synthetic(out, "mini", seed=1, backgrounds_dir=bg.parent, limit_frames=2, limit_scenes=1, noise=False)
    ds = BopDataset(out)
    rgb = read_rgb(ds.rgb_path("test", 1, 0)).astype(int)
    magenta = (rgb[..., 0] > rgb[..., 1] + 40) & (rgb[..., 2] > rgb[..., 1] + 40)
    assert magenta.mean() > 0.2  # table and backdrop both come from the folder


def test_folders_are_ordinary_under_umask_022(tmp_path):
    """Every folder prepare writes is 0755 under umask 022 (a temporary folder is 0700)."""
    import os
    import stat

    old = os.umask(0o022)
    try:
        prepare_synthetic(tmp_path / "o", "mini", seed=2, limit_frames=1, limit_scenes=1, noise=False)
    finally:
        os.umask(old)
    modes = {p: stat.S_IMODE(p.stat().st_mode) for p in [tmp_path / "o", *(tmp_path / "o").rglob("*")]
             if p.is_dir() and not p.is_symlink()}
    assert modes and all(m == 0o755 for m in modes.values()), {str(p): oct(m) for p, m in modes.items() if m != 0o755}
