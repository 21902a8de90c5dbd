"""``prepare_synthetic``: render the embedded default dataset into a BOP folder + ``dataset.json``.

Layout written under ``out``::

    models/obj_{id:06d}.ply (mm) [+ .png texture], models/models_info.json, camera.json
    train_pbr/{scene:06d}/{rgb/*.jpg, depth, mask, mask_visib, scene_gt/camera/gt_info.json}
    test/{scene:06d}/{rgb/*.png, ...}, test_targets_bop19.json, dataset.json

Resumable: a scene folder appears atomically (rendered into a hidden temporary folder, then
renamed), so a present scene is complete; a killed run re-renders only missing scenes. The
settings are recorded first in ``.sphpose_synthetic.json``; another run into the same folder
with other settings is refused. ``dataset.json`` is written last: its presence means done.
Deterministic: scene ``s`` of split ``k`` draws from ``default_rng([seed, k, s])`` alone, so
the output does not depend on ``workers`` or on resumption.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from sphpose_cli.data.bop import CameraInfo, GtInstance, load_json, save_bop_json, write_camera_json
from sphpose_cli.data.manifest import Manifest, ManifestObject
from sphpose_cli.data.synthetic.backgrounds import BackgroundSource, list_backgrounds
from sphpose_cli.data.synthetic.profiles import SyntheticProfile, get_profile
from sphpose_cli.errors import InputError
from sphpose_cli.utils.atomic import atomic_dir, removed_on_error, write_json
from sphpose_cli.utils.progress import Progress, or_null


GENERATOR = "sphpose-synthetic/1"
MARKER = ".sphpose_synthetic.json"
SPLITS = (("train_pbr", ".jpg"), ("test", ".png"))


@dataclass(frozen=True)
class SceneJob:
    split: str
    split_index: int
    scene_id: int
    n_frames: int
    rgb_ext: str
    seed: int


def _fingerprint(profile: str, seed: int, models_dir, backgrounds_dir, bg_files, limits, noise) -> dict:
    h = hashlib.sha1()
    if models_dir is not None:
        for p in sorted(Path(models_dir).iterdir()):
            if p.is_file():
                h.update(p.name.encode())
                h.update(p.read_bytes())
    return {"generator": GENERATOR, "profile": profile, "seed": int(seed),
            "models": str(Path(models_dir).resolve()) if models_dir else "builtin",
            "models_sha1": h.hexdigest() if models_dir else "",
            "backgrounds": str(Path(backgrounds_dir).resolve()) if backgrounds_dir else "procedural",
            "n_backgrounds": len(bg_files), "limits": list(limits), "noise": bool(noise)}


def check_out_folder(out: Path, fingerprint: dict) -> bool:
    """Whether ``out`` already holds (part of) this dataset. Another dataset → InputError."""
    if out.exists() and not out.is_dir():
        raise InputError(out, "output path exists and is not a folder")
    if not out.exists():
        return False
    marker = out / MARKER
    if marker.is_file():
        old = load_json(marker)
        if old != fingerprint:
            diff = ", ".join(f"{k}={old.get(k)!r} (now {v!r})" for k, v in fingerprint.items() if old.get(k) != v)
            raise InputError(out, f"holds a different synthetic dataset ({diff}); use another --out or delete it")
        return True
    if any(not p.name.startswith(".") for p in out.iterdir()):
        raise InputError(out, "output folder is not empty and holds no sphpose synthetic dataset; "
                              "use an empty or new folder")
    return False


def plan_jobs(prof: SyntheticProfile, seed: int, limit_frames: int | None, limit_scenes: int | None) -> list[SceneJob]:
    """Every scene of both splits (train first), with frame counts capped by the limits."""
    jobs = []
    for k, (split, ext) in enumerate(SPLITS):
        n_sc, n_fr = (prof.train_scenes, prof.train_frames) if k == 0 else (prof.test_scenes, prof.test_frames)
        if limit_scenes:
            n_sc = min(n_sc, limit_scenes)
        if limit_frames:
            n_fr = min(n_fr, limit_frames)
        jobs += [SceneJob(split, k, s, n_fr, ext, seed) for s in range(1, n_sc + 1)]
    return jobs


# --------------------------------------------------------------------------- per-process state

_STATE: dict = {}


def _init_worker(meshes, bg_files, prof: SyntheticProfile, noise: bool, backend: str, single_thread: bool) -> None:
    if single_thread:
        os.environ["LP_NUM_THREADS"] = "1"
        try:
            import cv2

            cv2.setNumThreads(1)
        except ImportError:  # pragma: no cover
            pass
    from sphpose_cli.data.synthetic.render import make_renderer

    r = make_renderer(prof.width, prof.height, backend)
    for i, m in enumerate(meshes):
        r.add_mesh(f"obj{i}", m)
    _STATE.update(renderer=r, meshes=meshes, bg=BackgroundSource(bg_files), prof=prof, noise=noise)


def render_scene(job: SceneJob, scene_dir: Path, frame_done: Callable[[], None] | None = None) -> int:
    """Render one scene into ``scene_dir`` (atomically). Needs :func:`_init_worker` first. Returns frames."""
    from sphpose_cli.data.synthetic.render import Instance
    from sphpose_cli.data.synthetic.scenes import (depth_noise, plane_mesh, rgb_noise, sample_arrangement,
                                                   sample_camera, sample_light)
    from sphpose_cli.data.synthetic.writer import write_frame, write_scene_files

    st = _STATE
    r, meshes, bg, prof = st["renderer"], st["meshes"], st["bg"], st["prof"]
    K, H, W = prof.K, prof.height, prof.width
    rng = np.random.default_rng([job.seed, job.split_index, job.scene_id])
    gts, cams, infos = {}, {}, {}
    with atomic_dir(scene_dir) as tmp:
        placements = []
        for im_id in range(job.n_frames):
            if im_id % prof.views_per_arrangement == 0:
                placements = sample_arrangement(rng, meshes, prof.objects_per_frame)
                r.add_mesh("table", plane_mesh(bg.sample(rng, 256, 256)))
            R_w2c, t_w2c = sample_camera(rng, prof.cam_distance_m, prof.cam_elevation_deg)
            light = sample_light(rng)
            back = bg.sample(rng, H, W)
            insts = [Instance(f"obj{p.index}", R_w2c @ p.R_m2w, R_w2c @ p.t_m2w + t_w2c) for p in placements]
            out = r.render(K, insts, light, occluders=[Instance("table", R_w2c, t_w2c)])
            keep = [i for i in range(len(insts)) if out.full_masks[i].any()]
            rgb = np.where((out.inst == -1)[..., None], back, out.rgb)
            depth = out.depth_m
            if st["noise"]:
                rgb, depth = rgb_noise(rng, rgb), depth_noise(rng, depth)
            infos[im_id] = write_frame(tmp, im_id, rgb, depth, prof.depth_scale, [out.inst == i for i in keep],
                                       [out.full_masks[i] for i in keep], job.rgb_ext)
            gts[im_id] = [GtInstance(placements[i].index + 1, insts[i].R_m2c, insts[i].t_m2c) for i in keep]
            cams[im_id] = CameraInfo(K, prof.depth_scale, {"cam_R_w2c": [float(x) for x in R_w2c.reshape(9)],
                                                           "cam_t_w2c": [float(x) * 1000 for x in t_w2c]})
            if frame_done:
                frame_done()
        write_scene_files(tmp, gts, cams, infos)
    return job.n_frames


def _render_job(args) -> tuple[str, int, int]:
    job, scene_dir = args
    return job.split, job.scene_id, render_scene(job, Path(scene_dir))


# --------------------------------------------------------------------------- the entry point


def prepare_synthetic(out: str | Path, profile: str = "mini", seed: int = 0, models_dir: str | Path | None = None,
                      backgrounds_dir: str | Path | None = None, workers: int = 1,
                      progress: Progress | None = None, limit_frames: int | None = None,
                      limit_scenes: int | None = None, noise: bool = True, backend: str = "auto",
                      warn: Callable[[str], None] | None = None) -> dict:
    """Render (or finish) the synthetic dataset in ``out``; returns a summary dict.

    Args:
        out: output folder (new, empty, or a partial/finished run of the same settings).
        profile: "mini" | "small" | "paper" (:mod:`.profiles`). seed: the random seed.
        models_dir: the user's meshes (:mod:`.user_models`) instead of the built-in set.
        backgrounds_dir: JPEG/PNG folder for backgrounds; None: procedural.
        workers: processes, each with its own GL context.
        progress: one stage "render" counting frames (:class:`~sphpose_cli.utils.progress.Progress`).
        limit_frames / limit_scenes: caps per scene / per split (tests, quick looks).
        noise: sensor noise on depth and RGB (off for exactness tests).
    Raises:
        InputError / SphposeError for bad input, before anything is written.
    """
    t0 = time.time()
    progress = or_null(progress)
    prof = get_profile(profile)
    out = Path(out)
    # ---- validate every input before writing anything
    if models_dir is not None:
        from sphpose_cli.data.synthetic.user_models import load_user_models

        meshes = load_user_models(models_dir, **({"warn": warn} if warn else {}))
    else:
        from sphpose_cli.data.synthetic.objects import build_objects

        meshes = build_objects(list(prof.objects))
    bg_files = list_backgrounds(backgrounds_dir) if backgrounds_dir is not None else []
    fp = _fingerprint(profile, seed, models_dir, backgrounds_dir, bg_files, (limit_frames, limit_scenes), noise)
    resumed = check_out_folder(out, fp)
    jobs = plan_jobs(prof, seed, limit_frames, limit_scenes)
    total = sum(j.n_frames for j in jobs)
    if resumed and (out / "dataset.json").is_file():
        progress.start(total, "render", done=total)
        return {"out": str(out), "status": "already complete", "frames": _count(jobs), "rendered_frames": 0,
                "seconds": time.time() - t0, "renderer": None}
    # ---- write; a folder this call made goes again if it fails before a scene is complete
    def scene_done() -> bool:
        return any((out / j.split / f"{j.scene_id:06d}" / "scene_gt_info.json").is_file() for j in jobs)

    with removed_on_error(out, keep=scene_done):
        # ---- models, camera, marker
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / MARKER, fp)
        if not (out / "models" / "models_info.json").is_file():
            from sphpose_cli.data.synthetic.writer import write_models

            with atomic_dir(out / "models") as tmp:
                write_models(tmp, meshes)
        write_camera_json(out, prof.K, prof.width, prof.height, prof.depth_scale)
        # ---- scenes (a killed scene's temporary folder is swept by its own atomic_dir, pid-aware)
        todo = [j for j in jobs if not (out / j.split / f"{j.scene_id:06d}" / "scene_gt_info.json").is_file()]
        done = total - sum(j.n_frames for j in todo)
        progress.start(total, "render", done=done)
        renderer_name = _run_jobs(out, todo, meshes, bg_files, prof, noise, backend, workers, progress)
        # ---- finish: targets, manifest (last)
        _write_test_targets(out, [j for j in jobs if j.split == "test"])
        _write_manifest(out, meshes, prof, seed, jobs, models_dir)
    return {"out": str(out), "status": "resumed" if resumed else "rendered", "frames": _count(jobs),
            "rendered_frames": sum(j.n_frames for j in todo), "seconds": time.time() - t0, "renderer": renderer_name}


def _count(jobs: list[SceneJob]) -> dict[str, int]:
    c: dict[str, int] = {}
    for j in jobs:
        c[j.split] = c.get(j.split, 0) + j.n_frames
    return c


def _run_jobs(out, todo, meshes, bg_files, prof, noise, backend, workers, progress: Progress) -> str | None:
    if not todo:
        return None
    args = [(j, str(out / j.split / f"{j.scene_id:06d}")) for j in todo]
    if workers <= 1 or len(todo) == 1:
        _init_worker(meshes, bg_files, prof, noise, backend, single_thread=False)
        try:
            for j, d in args:
                render_scene(j, Path(d), progress.advance)
            return _STATE["renderer"].name
        finally:
            _STATE.pop("renderer").close()
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Pool(min(workers, len(todo)), initializer=_init_worker,
                  initargs=(meshes, bg_files, prof, noise, backend, True)) as pool:
        for _split, _sid, n in pool.imap_unordered(_render_job, args):
            progress.advance(n)
    return f"{backend} x{workers} workers"


def _write_test_targets(out: Path, test_jobs: list[SceneJob]) -> None:
    targets = []
    for j in test_jobs:
        gt = load_json(out / j.split / f"{j.scene_id:06d}" / "scene_gt.json")
        for im in sorted(gt, key=int):
            ids = sorted({g["obj_id"] for g in gt[im]})
            targets += [{"im_id": int(im), "inst_count": 1, "obj_id": o, "scene_id": j.scene_id} for o in ids]
    (out / "test_targets_bop19.json").write_text(json.dumps(targets) + "\n")


def _write_manifest(out: Path, meshes, prof: SyntheticProfile, seed: int, jobs: list[SceneJob], models_dir) -> None:
    zs = []
    for j in jobs:
        if j.split != "train_pbr":
            continue
        gt = load_json(out / j.split / f"{j.scene_id:06d}" / "scene_gt.json")
        zs += [g["cam_t_m2c"][2] / 1000.0 for lst in gt.values() for g in lst]
    objs = [ManifestObject(i + 1, m.name, bool(m.meta.get("symmetric", False))) for i, m in enumerate(meshes)]
    Manifest(objects=objs, name=f"synthetic-{prof.name}",
             splits={"train": ["train_pbr"], "val": [], "test": ["test"]},
             stats={"mean_object_depth_m": float(np.mean(zs)) if zs else 0.0,
                    "frames": _count(jobs), "image_size": [prof.width, prof.height]},
             model_frame="built-in objects: bounding-box centre; user models: the file's frame, scaled to metres",
             provenance={"generator": GENERATOR, "seed": int(seed), "profile": prof.name,
                         "source": str(models_dir) if models_dir else "builtin procedural objects"}).save(out)


__all__ = ["prepare_synthetic", "render_scene", "plan_jobs", "check_out_folder", "GENERATOR", "save_bop_json"]
