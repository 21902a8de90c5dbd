"""``dataset.json``: sphpose's optional manifest beside a BOP folder.

Schema (all keys optional but ``objects``)::

    {
      "sphpose_manifest": 1,
      "name": "synthetic-mini",
      "objects": [{"obj_id": 1, "name": "bowl", "symmetric": true}, ...],   # dataset order
      "symmetric_obj_ids": [1, ...],        # the ADD(-S) set (defaults to objects[*].symmetric)
      "splits": {"train": ["train_pbr"], "val": [], "test": ["test"]},      # role -> BOP folders
      "units": {"models": "mm", "cam_t_m2c": "mm", "depth": "raw * depth_scale = mm"},
      "frame_lists": {"keyframe": [[48, 1], ...]},   # ordered (scene_id, im_id) lists
      "stats": {"mean_object_depth_m": 0.8},
      "model_frame": "free text: which frame the models are in",
      "provenance": {"generator": "...", "seed": 0, "profile": "mini", "source": "..."}
    }

A plain BOP folder without it is valid: names ``obj_000001``..., symmetric = objects with any
symmetry in ``models_info.json``, train = every ``train*`` folder, test = ``test``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from sphpose_cli.errors import InputError
from sphpose_cli.utils.atomic import write_json

MANIFEST_NAME = "dataset.json"


@dataclass
class ManifestObject:
    obj_id: int
    name: str
    symmetric: bool = False


@dataclass
class Manifest:
    objects: list[ManifestObject]
    name: str = ""
    symmetric_obj_ids: list[int] | None = None
    splits: dict[str, list[str]] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=lambda: {
        "models": "mm", "cam_t_m2c": "mm", "depth": "raw * depth_scale = mm"})
    frame_lists: dict[str, list[list[int]]] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)
    model_frame: str = ""
    provenance: dict[str, Any] = field(default_factory=dict)

    def symmetric_ids(self) -> list[int]:
        """The ADD(-S) symmetric set: ``symmetric_obj_ids`` if given, else flagged objects."""
        if self.symmetric_obj_ids is not None:
            return sorted(self.symmetric_obj_ids)
        return sorted(o.obj_id for o in self.objects if o.symmetric)

    def to_json(self) -> dict:
        d = {"sphpose_manifest": 1}
        d.update(asdict(self))
        if d["symmetric_obj_ids"] is None:
            d["symmetric_obj_ids"] = self.symmetric_ids()
        return d

    def save(self, root: str | Path) -> None:
        """Atomically write ``root/dataset.json``."""
        write_json(Path(root) / MANIFEST_NAME, self.to_json())


def load_manifest(root: str | Path) -> Manifest | None:
    """Read ``root/dataset.json`` or return None when absent. Malformed → InputError."""
    import json

    path = Path(root) / MANIFEST_NAME
    if not path.exists():
        return None
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(path, f"not valid JSON ({exc})") from None
    try:
        objs = [ManifestObject(int(o["obj_id"]), str(o["name"]), bool(o.get("symmetric", False)))
                for o in d["objects"]]
    except (KeyError, TypeError, ValueError):
        raise InputError(path, "'objects' must be a list of {obj_id, name, symmetric}") from None
    sym = d.get("symmetric_obj_ids")
    return Manifest(
        objects=objs, name=d.get("name", ""),
        symmetric_obj_ids=None if sym is None else [int(x) for x in sym],
        splits={k: list(v) for k, v in d.get("splits", {}).items()},
        units=d.get("units", {}), frame_lists=d.get("frame_lists", {}), stats=d.get("stats", {}),
        model_frame=d.get("model_frame", ""), provenance=d.get("provenance", {}))
