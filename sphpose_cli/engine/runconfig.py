"""What a run is built from: the config, the dataset meta and the model (one seam for tests).

:class:`Factory` bundles the functions of ``sphpose_cli.config``, ``sphpose_cli.model.meta`` and
``sphpose_cli.model.network`` that the engine calls; :func:`default_factory` gives the real ones
(``build_model`` = :func:`sphpose_cli.model.network.build_model` → ``PoseNet``). Tests pass a
factory with a tiny stand-in network so the engine is tested on its own. :class:`PoseModel` and
:class:`RunMeta` are what the engine uses of the network and of the dataset meta.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Protocol, Sequence

from sphpose_cli.config import RUN_KEYS, Config
from sphpose_cli.errors import InputError, SphposeError

if TYPE_CHECKING:   # annotations only: importing this module stays cheap (no torch)
    import numpy as np
    import torch

    from sphpose_cli.data.bop import BopDataset
    from sphpose_cli.model.network import Detection

# Config keys that may change on --resume (they do not change the numbers, or extend the run).
RESUMABLE_KEYS = ("train.epochs", "data.workers", "train.log_every", "data.image_size")


class RunMeta(Protocol):
    """The dataset facts a run keeps in its checkpoint (:class:`sphpose_cli.model.meta.DatasetMeta`):
    obj_ids / names per object, model_points obj_id → (N, 3) metres, diameters_m, image_size (W, H)."""

    obj_ids: list[int]
    names: list[str]
    model_points: dict[int, np.ndarray]
    diameters_m: dict[int, float]
    image_size: tuple[int, int]
    dataset_name: str

    def to_dict(self) -> dict: ...


class PoseModel(Protocol):
    """The network the engine trains and runs (:class:`sphpose_cli.model.network.PoseNet`): a
    ``torch.nn.Module`` whose ``forward(batch)`` returns a dict with a scalar ``"loss"`` and whose
    ``predict`` gives per image a list of :class:`~sphpose_cli.model.network.Detection`."""

    def __call__(self, batch: dict) -> dict[str, torch.Tensor]: ...

    def predict(self, rgb: torch.Tensor, depth: torch.Tensor | None, K: torch.Tensor,
                gt_instances: list | None = None) -> list[list[Detection]]:
        """rgb (B, 3, H, W) float32 [0, 1]; depth (B, 1, H, W) metres or None; K (B, 3, 3)."""
        ...

    def parameters(self, recurse: bool = True) -> Iterator[torch.nn.Parameter]: ...

    def state_dict(self, *args: Any, **kwargs: Any) -> dict[str, Any]: ...

    def load_state_dict(self, state_dict: dict[str, Any], strict: bool = True, assign: bool = False) -> Any: ...

    def to(self, *args: Any, **kwargs: Any) -> Any: ...

    def train(self, mode: bool = True) -> Any: ...

    def eval(self) -> Any: ...


@dataclass(frozen=True)
class Factory:
    """The engine's seam: the config functions and what builds the meta and the network."""

    load_config: Callable[[str | None, str | Path | None, Sequence[str]], Config]
    config_to_dict: Callable[[Config], dict]
    config_from_dict: Callable[[dict], Config]
    config_hash: Callable[[Config], str]
    make_meta: Callable[[BopDataset, Config], RunMeta]
    meta_from_dict: Callable[[dict], RunMeta]
    build_model: Callable[[Config, RunMeta], PoseModel]


def default_factory() -> Factory:
    """The real config tree, :class:`DatasetMeta` and :class:`PoseNet`."""
    from sphpose_cli import config as C
    from sphpose_cli.model import meta as M
    from sphpose_cli.model import network as N

    def make_meta(ds: BopDataset, cfg: Config) -> M.DatasetMeta:
        # The dataset is only read: keypoints come from its models/sphpose_keypoints.json when it
        # has one with this K, else they are computed (seeded) and travel in the run's checkpoints.
        return M.DatasetMeta.from_dataset(ds, num_keypoints=int(cfg.graph.num_keypoints))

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


def batch_size_of(cfg: Config) -> int:
    """Per-process batch size: ``cfg.train.batch_size`` (≥ 1, checked at load)."""
    return int(cfg.train.batch_size)


def workers_of(cfg: Config, override: int | None) -> int:
    """DataLoader workers: ``--workers`` if given, else ``cfg.data.workers`` (0 = main process)."""
    if override is not None:
        if override < 0:
            raise SphposeError(f"--workers must be >= 0, got {override}")
        return override
    return int(cfg.data.workers)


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
