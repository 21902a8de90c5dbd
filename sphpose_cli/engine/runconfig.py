"""What a run is built from: the config, the dataset meta and the model (one seam for tests).

:class:`Factory` bundles the functions of ``sphpose_cli.config``, ``sphpose_cli.model.meta`` and
``sphpose_cli.model.network`` that the engine calls; :func:`default_factory` imports the real ones.
Tests pass a factory with a tiny stand-in network so the engine is tested on its own.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from sphpose_cli.errors import InputError, SphposeError

# Keys of config.json that describe the run, not the config tree (config.META_KEYS ignores them).
RUN_KEYS = ("world_size", "config_hash", "sphpose_version")
# Config keys that may change on --resume (they do not change the numbers, or extend the run).
RESUMABLE_KEYS = ("train.epochs", "data.workers", "train.log_every", "data.image_size")


@dataclass
class Factory:
    """load_config(profile, config_file, overrides) -> cfg; config_to_dict(cfg) -> dict;
    config_from_dict(d) -> cfg; config_hash(cfg) -> str; make_meta(ds, cfg) -> meta; meta_from_dict(d) -> meta;
    build_model(cfg, meta) -> torch.nn.Module (``forward(batch)`` → dict with "loss",
    ``predict(rgb, depth, K, gt_instances=None)`` → per image a list of Detection)."""

    load_config: Callable[..., Any]
    config_to_dict: Callable[[Any], dict]
    config_from_dict: Callable[[dict], Any]
    config_hash: Callable[[Any], str]
    make_meta: Callable[[Any, Any], Any]
    meta_from_dict: Callable[[dict], Any]
    build_model: Callable[[Any, Any], Any]


def default_factory() -> Factory:
    """The real config tree, :class:`DatasetMeta` and :class:`PoseNet`."""
    from sphpose_cli import config as C
    from sphpose_cli.model import meta as M
    from sphpose_cli.model import network as N

    def make_meta(ds, cfg):
        # The dataset is only read: keypoints come from its models/sphpose_keypoints.json when it
        # has one with this K, else they are computed (seeded, the same every time); the file
        # from_dataset writes lands in a temporary folder (train keeps a copy in the run folder).
        import shutil
        import tempfile

        from sphpose_cli.model.graph.keypoints import KEYPOINTS_FILE

        with tempfile.TemporaryDirectory(prefix="sphpose_kp.") as tmp:
            path = Path(tmp) / KEYPOINTS_FILE
            if (ds.models_dir / KEYPOINTS_FILE).is_file():
                shutil.copyfile(ds.models_dir / KEYPOINTS_FILE, path)
            return M.DatasetMeta.from_dataset(ds, path, num_keypoints=int(cfg.graph.num_keypoints))

    return Factory(C.load_config, C.config_to_dict, C.config_from_dict, C.config_hash, make_meta,
                   M.DatasetMeta.from_dict, N.build_model)


def read_run_config(run_dir: str | Path) -> tuple[dict, dict]:
    """``RUN_DIR/config.json`` split into (config tree dict, {world_size, config_hash, ...})."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise InputError(Path(run_dir), "not a run folder: config.json is missing (train one with `sphpose train`)")
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(path, f"invalid JSON: {exc.msg}", line=exc.lineno) from None
    run = {k: d.pop(k) for k in RUN_KEYS if k in d}
    return d, run


def batch_size_of(cfg) -> int:
    """Per-process batch size: ``cfg.train.batch_size`` (else ``cfg.data.batch_size``)."""
    for src in (cfg.train, cfg.data):
        if getattr(src, "batch_size", None):
            return int(src.batch_size)
    return 1


def workers_of(cfg, override: int | None) -> int:
    """DataLoader workers: ``--workers`` if given, else ``cfg.data.workers`` (0 = main process)."""
    if override is not None:
        if override < 0:
            raise SphposeError(f"--workers must be >= 0, got {override}")
        return override
    return int(getattr(cfg.data, "workers", 0) or 0)


def diff_configs(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested config dicts."""
    out = []
    for k in sorted(set(a) | set(b)):
        key = f"{prefix}{k}"
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += diff_configs(va, vb, key + ".")
        elif va != vb:
            out.append(key)
    return out
