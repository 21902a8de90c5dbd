"""The options and result of :func:`~sphpose_cli.engine.train.run_train` (``sphpose train``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence


@dataclass
class TrainOptions:
    """Options of ``sphpose train`` (see its --help). ``stop_after_steps`` stops (and saves) once
    that many steps are done in total — the hidden ``--stop-after-steps`` used by tests."""

    data: Path
    out: Path
    profile: str | None = None  # None: the --config file's profile, else mini
    config_file: Path | None = None
    overrides: Sequence[str] = ()
    epochs: int | None = None
    max_steps: int | None = None
    device: str = "cpu"
    seed: int | None = None
    resume: bool = False
    backbone_weights: Path | None = None
    workers: int | None = None
    stop_after_steps: int | None = None
    validate: bool = True


@dataclass
class TrainResult:
    status: str  # "finished" | "interrupted" | "stopped"
    global_step: int
    epoch: int
    run_dir: Path
    best_metric: float | None = None
    history: list = field(default_factory=list)
    world_size: int = 1
    is_main: bool = True  # rank 0 (the process that reports and writes)
