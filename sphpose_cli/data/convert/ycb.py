"""``sphpose prepare ycb``: the original YCB-Video release -> BOP folder + ``dataset.json``.

Output (BOP ``ycbv`` conventions): ``scene_id`` = video, ``im_id`` = frame number; splits
``train_real`` (train.txt), ``val`` (val.txt, on request), ``test`` (keyframe.txt, in that order
in ``frame_lists["keyframe"]``), ``train_synt`` (data_syn with ``syn``; scene = n // 1000,
im_id = n % 1000). rgb/depth are links to the source; ``mask_visib`` comes from ``-label.png``.
``depth_scale`` = 1000 / factor_depth mm per unit (10000 -> 0.1). K per image = the frame's
``intrinsic_matrix`` (else the video's camera: CMU for videos >= 60, UW otherwise).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from sphpose_cli.data.bop import write_camera_json
from sphpose_cli.data.convert import pipeline
from sphpose_cli.data.convert.common import Report, check_link_mode, file_stats, fingerprint
from sphpose_cli.data.convert.models import YCB_MODEL_FRAME, read_ycb_models, write_ycb_models, ycbv_offset_mm
from sphpose_cli.data.convert.ycb_source import (K_CMU, K_UW, SPLITS, SYMMETRIC_NAMES, SYN_SPLIT, bop_scene,
                                                 frame_prefix, read_classes, read_frame, read_image_set,
                                                 syn_frames, video_camera)
from sphpose_cli.data.manifest import Manifest, ManifestObject
from sphpose_cli.errors import InputError, SphposeError
from sphpose_cli.utils.progress import Progress

VERSION = 1


def _read_key(key: str, src: str, n_classes: int):
    """Reader of the pipeline: key ``VVVV/FFFFFF`` (real) or ``syn/FFFFFF``."""
    video, frame = key.split("/")
    return read_frame(Path(src), None if video == "syn" else int(video), int(frame), n_classes)


def _key(video: int | None, frame: int) -> str:
    return f"{'syn' if video is None else f'{video:04d}'}/{frame:06d}"


def plan_jobs(src: Path, splits: list[str], syn: bool, options: dict) -> tuple[list[pipeline.SceneJob], dict]:
    """Scene jobs for the requested splits, and the ordered frame lists ({"keyframe": [[s, i]]})."""
    jobs, lists = [], {}
    wanted = [(SPLITS[s][0], SPLITS[s][1], s) for s in splits]
    for set_file, folder, name in wanted:
        pairs = read_image_set(src / "image_sets" / set_file)
        if name == "keyframe":
            lists["keyframe"] = [[v, f] for v, f in pairs]
        by_scene: dict[int, dict] = {}
        for v, f in pairs:
            if not (src / "data" / f"{v:04d}").is_dir():
                raise InputError(src / "data" / f"{v:04d}", f"video folder listed in {set_file} not found")
            by_scene.setdefault(v, {})[_key(v, f)] = None
        for v, keys in sorted(by_scene.items()):
            jobs.append(_job(src, folder, v, list(keys), options))
    if syn:
        by_scene = {}
        for n in syn_frames(src):
            by_scene.setdefault(bop_scene(None, n), []).append(_key(None, n))
        for s, keys in sorted(by_scene.items()):
            jobs.append(_job(src, SYN_SPLIT, s, keys, options))
    return jobs, lists


def _job(src: Path, folder: str, scene: int, keys: list, options: dict) -> pipeline.SceneJob:
    stats = []
    for k in keys:
        v, f = k.split("/")
        pre = frame_prefix(src, None if v == "syn" else int(v), int(f))
        stats.append(file_stats([pre.with_name(pre.name + "-meta.mat"), pre.with_name(pre.name + "-label.png")]))
    return pipeline.SceneJob(folder, scene, keys, fingerprint([VERSION, options, folder, keys, stats]))


def prepare_ycb(src: str | Path, out: str | Path, splits: tuple[str, ...] = ("train", "keyframe"),
                syn: bool = False, workers: int = 1, masks: bool = True, link_mode: str = "symlink",
                skip_bad: bool = False, progress: Progress | None = None) -> Report:
    """Convert YCB_Video_Dataset ``src`` into a BOP folder ``out``.

    Args:
        splits: any of ``train`` (train_real), ``val``, ``keyframe`` (test).
        syn: also convert ``data_syn`` into ``train_synt``.
        masks: write ``mask_visib`` from ``-label.png`` (off: metadata and links only).
        link_mode: ``symlink`` or ``hardlink``; images are never copied.
        skip_bad: record bad frames in ``prepare_report.json`` instead of stopping.
        progress: receives the stages validate and write (:class:`~sphpose_cli.utils.progress.Progress`).
    Returns: the :class:`Report` (also written to ``out/prepare_report.json``).
    """
    src, out = Path(src), Path(out)
    check_link_mode(link_mode)
    unknown = [s for s in splits if s not in SPLITS]
    if unknown:
        raise SphposeError(f"unknown YCB-Video split {unknown[0]!r} (choose from {', '.join(SPLITS)})")
    if not src.is_dir():
        raise InputError(src, "YCB-Video folder not found")
    if not (src / "data").is_dir():
        raise InputError(src / "data", "data folder not found (is this YCB_Video_Dataset?)")
    classes = read_classes(src)
    models = read_ycb_models(src, classes)
    options = {"masks": masks, "link": link_mode, "skip_bad": skip_bad}
    jobs, lists = plan_jobs(src, list(splits), syn, options)
    report = Report()
    reader = functools.partial(_read_key, src=str(src.resolve()), n_classes=len(classes))
    frames = pipeline.validate(out, jobs, reader, workers, skip_bad, report, progress)

    infos = write_ycb_models(out, models, link_mode)
    n = pipeline.write(out, jobs, frames, masks, link_mode, workers, progress)
    write_camera_json(out, K_UW, 640, 480, 0.1, "camera_uw.json")
    write_camera_json(out, K_CMU, 640, 480, 0.1, "camera_cmu.json")
    write_camera_json(out, K_UW, 640, 480, 0.1)
    _warn_cameras(frames, report)
    sym = [i for i, c in enumerate(classes, 1) if c in SYMMETRIC_NAMES]
    folders = {f for f in (j.split for j in jobs)}
    role = {"train": [f for f in ("train_real", SYN_SPLIT) if f in folders],
            "val": ["val"] if "val" in folders else [], "test": ["test"] if "test" in folders else []}
    stats = {"ycbv_offset_mm": {str(m.obj_id): [round(float(x), 4) for x in ycbv_offset_mm(m.points)]
                                for m in models}}
    Manifest(objects=[ManifestObject(o.obj_id, o.name, o.obj_id in sym) for o in infos], name="ycbv-original",
             symmetric_obj_ids=sym, splits=role, frame_lists=lists, stats=stats, model_frame=YCB_MODEL_FRAME,
             provenance={"generator": "sphpose prepare ycb", "source": str(src.resolve()),
                         "splits": list(splits), "syn": syn, "masks": masks, "link": link_mode,
                         "depth": "depth_scale = 1000 / factor_depth (meta.mat) mm per unit",
                         "symmetric": "ADD(-S) set of PoseCNN/DenseFusion/PVN3D: " + ", ".join(SYMMETRIC_NAMES)}
             ).save(out)
    report.counts = {"frames_written": n, "scenes": len(jobs), "bad": len(report.bad), "missing": len(report.missing)}
    report.save(out)
    return report


def _warn_cameras(frames: dict, report: Report) -> None:
    """Note frames whose meta K differs from their video's camera by more than a pixel."""
    for name, frs in frames.items():
        split, scene = name.split("/")
        video = None if split == SYN_SPLIT else int(scene)
        off = [f.source for f in frs if np.abs(f.K - video_camera(video)).max() > 1.0]
        if off:
            report.warnings.append(f"{name}: {len(off)} frames whose intrinsic_matrix differs from the "
                                   f"{'CMU' if video is not None and video >= 60 else 'UW'} camera (e.g. {off[0]}); "
                                   "their own K was used")
