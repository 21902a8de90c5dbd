"""The two-phase conversion driver shared by ``prepare ycb`` and ``prepare linemod``.

Phase 1 reads and validates every frame's metadata (no output yet): the first problem stops the
run with an :class:`InputError` naming the file, unless ``skip_bad``, which records it in the
report. Phase 2 writes each scene into a partial folder (links, masks) and renames it into place
with its stamp. Scenes whose stamp matches their fingerprint are skipped in both phases, so an
interrupted run resumes and a repeated run is a no-op.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from sphpose_cli.data.bop import CameraInfo
from sphpose_cli.data.convert.common import (Frame, Report, begin_scene, chunks, commit_scene, run_tasks,
                                             scene_done, write_frames)
from sphpose_cli.utils.progress import Progress, or_null
from sphpose_cli.errors import InputError

CHUNK = 200  # frames per worker task


@dataclass
class SceneJob:
    """One output scene: BOP ``split`` folder, ``scene_id``, the source ``keys`` its frames are
    read from (passed to the reader), and the fingerprint ``fp`` of its inputs and options."""

    split: str
    scene_id: int
    keys: list
    fp: str

    @property
    def name(self) -> str:
        return f"{self.split}/{self.scene_id:06d}"


def _validate_chunk(args: tuple[Callable, list]) -> list[tuple]:
    reader, keys = args
    out = []
    for key in keys:
        try:
            fr = reader(key)
        except InputError as exc:
            out.append(("bad", key, str(exc.path), exc.what, exc.line))
            continue
        out.append(("missing", key) if fr is None else ("ok", key, fr))
    return out


def validate(out: Path, jobs: list[SceneJob], reader: Callable, workers: int, skip_bad: bool,
             report: Report, progress: Progress | None = None) -> dict[str, list[Frame]]:
    """Phase 1: read every frame of the jobs not yet done. Returns {job.name: [Frame]}.

    ``reader(key) -> Frame | None`` (None: no file of the frame exists, recorded as missing).
    """
    todo = [j for j in jobs if not scene_done(out / j.split / f"{j.scene_id:06d}", j.fp)]
    total = sum(len(j.keys) for j in todo)
    tasks, owner = [], []
    for j in todo:
        for c in chunks(j.keys, CHUNK):
            tasks.append((reader, c))
            owner.append(j)
    frames: dict[str, list[Frame]] = {j.name: [] for j in todo}
    results: dict[int, list] = {}
    progress = or_null(progress)
    progress.start(total, "validate")
    for i, res in run_tasks(_validate_chunk, tasks, workers):
        if not skip_bad:
            for r in res:
                if r[0] == "bad":
                    raise InputError(r[2], r[3], line=r[4])
        results[i] = res
        progress.advance(len(res))
    for i in sorted(results):
        j = owner[i]
        for r in results[i]:
            if r[0] == "ok":
                frames[j.name].append(r[2])
            elif r[0] == "missing":
                report.missing.append({"split": j.split, "frame": str(r[1])})
            else:
                report.bad.append({"split": j.split, "frame": str(r[1]), "file": r[2], "problem": r[3]})
    return frames


def _write_chunk(args: tuple) -> dict:
    scene_part, frames, masks, link_mode, check_depth, full_is_visible = args
    return write_frames(scene_part, frames, masks, link_mode, check_depth, full_is_visible)


def write(out: Path, jobs: list[SceneJob], frames: dict[str, list[Frame]], masks: bool, link_mode: str,
          workers: int, progress: Progress | None = None, full_is_visible: bool = False) -> int:
    """Phase 2: write the validated scenes (links, masks, JSONs), each committed whole.

    Returns the number of frames written.
    """
    todo = [j for j in jobs if j.name in frames and frames[j.name]]
    total = sum(len(frames[j.name]) for j in todo)
    tasks, owner = [], []
    for j in todo:
        part = begin_scene(out / j.split / f"{j.scene_id:06d}")
        for k, c in enumerate(chunks(frames[j.name], CHUNK)):
            tasks.append((part, c, masks, link_mode, k == 0, full_is_visible))
            owner.append(j)
    left = {j.name: sum(1 for o in owner if o is j) for j in todo}
    info: dict[str, dict] = {j.name: {} for j in todo}
    progress = or_null(progress)
    progress.start(total, "write")
    for i, res in run_tasks(_write_chunk, tasks, workers):
        j = owner[i]
        info[j.name].update(res)
        left[j.name] -= 1
        progress.advance(len(tasks[i][1]))
        if left[j.name] == 0:
            frs = frames[j.name]
            gt = {f.im_id: f.gts for f in frs}
            cams = {f.im_id: CameraInfo(f.K, f.depth_scale) for f in frs}
            commit_scene(out / j.split / f"{j.scene_id:06d}", gt, cams, info[j.name] if masks else None, j.fp)
    return total
