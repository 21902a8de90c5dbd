"""Which ground truth to score: BOP ``test_targets_bop19.json`` or the YCB ``keyframe.txt``.

- BOP targets: a JSON list of ``{"scene_id", "im_id", "obj_id", "inst_count"}``: only these
  (image, object) pairs are scored (every GT instance of that object in that image).
- ``keyframe.txt`` (toolbox; DenseFusion's ``test_data_list.txt`` has a ``data/`` prefix):
  lines ``SSSS/FFFFFF``: every object of these images, in this order. The order is also the
  file order of PoseCNN/DenseFusion result folders (file ``i`` = line ``i + 1``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from sphpose_cli.errors import InputError


@dataclass
class Targets:
    """A scoring selection.

    frames: ordered (scene_id, im_id) pairs; objects: {(scene_id, im_id): set of obj_id} or None
    (None = every object of each frame); path: the file it came from.
    """

    frames: list[tuple[int, int]]
    objects: dict[tuple[int, int], set[int]] | None
    path: Path
    kind: str

    def wants(self, scene_id: int, im_id: int, obj_id: int) -> bool:
        if self.objects is None:
            return True
        return obj_id in self.objects.get((scene_id, im_id), ())


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "targets file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read ({exc})") from None


def parse_keyframe_list(text: str, path: Path) -> list[tuple[int, int]]:
    """``SSSS/FFFFFF`` lines (optional ``data/`` prefix, blank lines skipped) to (scene, im) pairs."""
    return [f for f, _ in _keyframe_lines(text, path)]


def _keyframe_lines(text: str, path: Path) -> list[tuple[tuple[int, int], int]]:
    frames = []
    for no, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        parts = s.split("/")
        if parts[0] == "data":
            parts = parts[1:]
        if len(parts) != 2 or not parts[0].isdigit() or not parts[1].isdigit():
            raise InputError(path, f"expected 'SSSS/FFFFFF' (scene/frame), got {s!r}", no)
        frames.append(((int(parts[0]), int(parts[1])), no))
    return frames


def parse_bop_targets(raw, path: Path) -> tuple[list[tuple[int, int]], dict[tuple[int, int], set[int]]]:
    """``test_targets_bop19.json`` content to (ordered frames, {frame: obj_ids})."""
    if not isinstance(raw, list):
        raise InputError(path, "BOP targets must be a JSON list of {scene_id, im_id, obj_id, inst_count}")
    frames: list[tuple[int, int]] = []
    objects: dict[tuple[int, int], set[int]] = {}
    for k, e in enumerate(raw):
        try:
            key = (int(e["scene_id"]), int(e["im_id"]))
            obj = int(e["obj_id"])
        except (KeyError, TypeError, ValueError):
            raise InputError(path, f"entry {k} needs integer scene_id, im_id and obj_id") from None
        if key not in objects:
            objects[key] = set()
            frames.append(key)
        objects[key].add(obj)
    return frames, objects


def load_targets(path: str | Path, frames_in_split=None, obj_ids=None) -> Targets:
    """Read a targets file (BOP JSON or keyframe list, told apart by content) and check it.

    Args:
        path: the file.
        frames_in_split: the split's (scene_id, im_id) pairs; a target outside it is an error.
        obj_ids: the dataset's object ids; an unknown obj_id in BOP targets is an error.
    """
    path = Path(path)
    text = _read_text(path)
    if text.lstrip().startswith("["):
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(path, f"invalid JSON: {exc.msg}", exc.lineno) from None
        frames, objects = parse_bop_targets(raw, path)
        kind, line_nos = "bop19", [None] * len(frames)
    else:
        pairs = _keyframe_lines(text, path)
        frames, objects, kind = [f for f, _ in pairs], None, "keyframe"
        line_nos = [no for _, no in pairs]
    if not frames:
        raise InputError(path, "no targets in file")
    if frames_in_split is not None:
        have = set(frames_in_split)
        for f, no in zip(frames, line_nos):
            if f not in have:
                raise InputError(path, f"scene {f[0]} image {f[1]} is not in the dataset split", no)
    if obj_ids is not None and objects is not None:
        known = set(obj_ids)
        for f, objs in objects.items():
            bad = sorted(objs - known)
            if bad:
                raise InputError(path, f"unknown obj_id {bad[0]} (scene {f[0]} image {f[1]})")
    return Targets(frames, objects, path, kind)
