"""``sphpose prepare linemod``: DenseFusion's Linemod_preprocessed -> BOP folder + ``dataset.json``.

Output (BOP ``lm`` conventions): ``scene_id`` = object id, ``im_id`` = frame number; splits
``train`` (train.txt), ``test`` (test.txt), ``train_fuse`` (PVNet fuse, :mod:`.fuse`, with
backgrounds). The 13 objects (not 3, 7); eggbox (10) and glue (11) symmetric; diameters from
``models_info.yml``; model frame = LINEMOD's = BOP ``lm``'s. rgb/depth are links; ``mask`` and
``mask_visib`` are the 3-channel source masks as BOP 0/255 PNGs (the source masks are renderings
at the GT pose, so full = visible). ``data/02``: only benchvise's own annotation is kept.
"""

from __future__ import annotations

import functools
import json
import shutil
from pathlib import Path

import numpy as np

from sphpose_cli.data.bop import write_camera_json, write_models_info, write_scene
from sphpose_cli.data.convert import fuse as fuse_mod
from sphpose_cli.data.convert import pipeline
from sphpose_cli.data.convert.common import (Report, check_link_mode, chunks, file_stats, fingerprint,
                                             run_tasks)
from sphpose_cli.data.convert.linemod_source import (OBJECTS, SPLITS, SYMMETRIC, frame_files, load_yaml_dict,
                                                     read_key, read_split)
from sphpose_cli.data.convert.models import linemod_object_info, parse_models_info_yml
from sphpose_cli.data.manifest import Manifest, ManifestObject
from sphpose_cli.data.ply import PlyData, read_ply, write_ply
from sphpose_cli.errors import InputError
from sphpose_cli.utils.progress import Progress, or_null

VERSION = 1
LM_K = np.array([[572.4114, 0.0, 325.2611], [0.0, 573.57043, 242.04899], [0.0, 0.0, 1.0]])
MODEL_FRAME = "LINEMOD's original model frame, mm; identical to BOP 'lm' (same models_info values)."


def _read_models(src: Path) -> tuple[dict[int, PlyData], list]:
    yml = parse_models_info_yml(src / "models" / "models_info.yml")
    plys, infos = {}, []
    for obj, name in OBJECTS.items():
        if obj not in yml:
            raise InputError(src / "models" / "models_info.yml", f"no entry for object {obj} ({name})")
        path = src / "models" / f"obj_{obj:02d}.ply"
        ply = read_ply(path)
        if np.abs(ply.vertices).max() < 1.0:
            raise InputError(path, "vertex coordinates look like metres; LINEMOD models are mm")
        plys[obj] = ply
        infos.append(linemod_object_info(obj, name, yml[obj]))
    return plys, infos


def _jobs(src: Path, options: dict) -> tuple[list[pipeline.SceneJob], int]:
    """Scene jobs of train/test, and the number of other-object entries dropped from data/02."""
    jobs, dropped = [], 0
    for split in SPLITS:
        for obj in OBJECTS:
            d = src / "data" / f"{obj:02d}"
            if not d.is_dir():
                raise InputError(d, f"object folder of {OBJECTS[obj]} not found")
            frames = list(dict.fromkeys(read_split(src, obj, split)))
            keys = [f"{obj:02d}/{f:04d}" for f in frames]
            stats = file_stats([d / "gt.yml", d / "info.yml"] + [frame_files(src, obj, f)[2] for f in frames])
            jobs.append(pipeline.SceneJob(split, obj, keys, fingerprint([VERSION, options, split, keys, stats])))
            if obj == 2:
                gt = load_yaml_dict(d / "gt.yml")
                dropped += sum(sum(1 for e in (gt.get(f) or []) if int(e.get("obj_id", 2)) != 2) for f in frames)
    return jobs, dropped


def prepare_linemod(src: str | Path, out: str | Path, backgrounds: str | Path | None = None, n_fuse: int = 0,
                    seed: int = 0, workers: int = 1, masks: bool = True, link_mode: str = "symlink",
                    skip_bad: bool = False, progress: Progress | None = None) -> Report:
    """Convert Linemod_preprocessed ``src`` into a BOP folder ``out``.

    Args:
        backgrounds: VOC2012 / SUN2012pascalformat folder (its ``JPEGImages``) for ``train_fuse``.
        n_fuse: number of composed images (needs ``backgrounds``).
        seed: composition seed (image i uses ``default_rng([seed, i])``).
        masks, link_mode, skip_bad, workers, progress: as :func:`..ycb.prepare_ycb`.
    Returns: the :class:`Report` (also ``out/prepare_report.json``).
    """
    src, out = Path(src), Path(out)
    check_link_mode(link_mode)
    if not (src / "data").is_dir():
        raise InputError(src / "data", "data folder not found (is this Linemod_preprocessed?)")
    plys, infos = _read_models(src)
    bgs = fuse_mod.find_backgrounds(Path(backgrounds)) if backgrounds is not None and n_fuse > 0 else []
    options = {"masks": masks, "link": link_mode, "skip_bad": skip_bad}
    jobs, dropped = _jobs(src, options)
    report = Report()
    reader = functools.partial(read_key, src=str(src.resolve()))
    frames = pipeline.validate(out, jobs, reader, workers, skip_bad, report, progress)

    for obj, ply in plys.items():
        write_ply(out / "models" / f"obj_{obj:06d}.ply", ply)
    write_models_info(out, infos)
    n = pipeline.write(out, jobs, frames, masks, link_mode, workers, progress, full_is_visible=True)
    write_camera_json(out, LM_K, 640, 480, 1.0)
    n_fused = _fuse(out, n_fuse, seed, bgs, reader, workers, progress) if bgs else 0
    train = ["train"] + ([fuse_mod.SPLIT] if n_fused else [])
    Manifest(objects=[ManifestObject(i.obj_id, i.name, i.obj_id in SYMMETRIC) for i in infos], name="lm-densefusion",
             symmetric_obj_ids=list(SYMMETRIC), splits={"train": train, "val": [], "test": ["test"]},
             model_frame=MODEL_FRAME,
             provenance={"generator": "sphpose prepare linemod", "source": str(src.resolve()),
                         "objects": "13 (bowl 3 and cup 7 left out)", "masks": masks, "link": link_mode,
                         "data_02": f"only obj_id 2 kept; {dropped} Occlusion-LINEMOD entries of other "
                                    "objects dropped (use `prepare bop` on BOP lmo for those)",
                         "fuse": {"images": n_fuse if bgs else 0, "seed": seed, "recipe": "PVNet fuse",
                                  "backgrounds": str(Path(backgrounds).resolve()) if bgs else None}}).save(out)
    report.counts = {"frames_written": n, "fuse_images_written": n_fused, "bad": len(report.bad),
                     "missing": len(report.missing), "data_02_dropped_entries": dropped}
    report.save(out)
    return report


def _train_sources(out: Path) -> dict[int, list[str]]:
    """Training frames actually converted (bad ones skipped), as reader keys per object."""
    srcs = {}
    for obj in OBJECTS:
        p = out / "train" / f"{obj:06d}" / "scene_gt.json"
        if p.is_file():
            ids = sorted(int(k) for k in json.loads(p.read_text()))
            if ids:
                srcs[obj] = [f"{obj:02d}/{i:04d}" for i in ids]
    if not srcs:
        raise InputError(out / "train", "no training frames to compose fuse images from")
    return srcs


def _fuse(out: Path, n: int, seed: int, bgs: list[Path], reader, workers: int, progress: Progress | None) -> int:
    """Compose ``n`` fuse images (resumable: an image with its info record is done)."""
    sources = _train_sources(out)
    fp = fingerprint([VERSION, n, seed, [str(b) for b in bgs], sources])
    fdir, stamp = out / "fuse", out / "fuse" / ".sphpose_fuse"
    if fdir.exists() and (not stamp.is_file() or stamp.read_text().strip() != fp):
        shutil.rmtree(fdir)
        shutil.rmtree(out / fuse_mod.SPLIT, ignore_errors=True)
    fdir.mkdir(parents=True, exist_ok=True)
    stamp.write_text(fp + "\n")
    records, todo = [], []
    for i in range(n):
        rec = fuse_mod.load_record(fdir / f"{i:06d}_info.json")
        (records.append(rec) if rec is not None else todo.append(i))
    tasks = [(out, ids, seed, bgs, sources, reader) for ids in chunks(todo, 25)]
    progress = or_null(progress)
    progress.start(len(todo), "fuse")
    for k, recs in run_tasks(fuse_mod.fuse_chunk, tasks, workers):
        records.extend(recs)
        progress.advance(len(recs))
    for obj, (gt, cams, info) in fuse_mod.scenes_from_records(records).items():
        write_scene(out / fuse_mod.SPLIT / f"{obj:06d}", gt, cams, info)
    return len(todo)
