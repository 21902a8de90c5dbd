"""`sphpose train` (issue #7): parse options, call :func:`sphpose_cli.engine.train.run_train`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from sphpose_cli.cli.common import (DataOpt, DeviceOpt, OutOpt, ProfileOpt, RichProgress, SeedOpt, SetOpt, command,
                                    console, err_console)
from sphpose_cli.cli.main import app


@command(app, "train")
def train_cmd(
    data: DataOpt,
    out: OutOpt,
    profile: ProfileOpt = None,
    config: Annotated[Optional[Path], typer.Option("--config", help="YAML/JSON config file (its profile "
                                                   "is used unless --profile is given; default mini).")] = None,
    set_: SetOpt = None,
    epochs: Annotated[Optional[int], typer.Option("--epochs", min=1, help="Override train.epochs.")] = None,
    max_steps: Annotated[Optional[int], typer.Option("--max-steps", min=0, help="Override train.max_steps: "
                                                     "stop after this many steps, LR schedule fitted "
                                                     "to them (0 = whole epochs).")] = None,
    device: DeviceOpt = "cpu",
    seed: SeedOpt = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run in --out bit-for-bit "
                                         "(starts fresh when it has no checkpoint).")] = False,
    backbone_weights: Annotated[Optional[Path], typer.Option("--backbone-weights",
                                                             help="torchvision ResNet-18 state dict.")] = None,
    workers: Annotated[Optional[int], typer.Option("--workers", help="DataLoader workers "
                                                   "[default: data.workers].")] = None,
    no_validate: Annotated[bool, typer.Option("--no-validate", help="Skip the per-epoch validation.")] = False,
    stop_after_steps: Annotated[Optional[int], typer.Option("--stop-after-steps", hidden=True)] = None,
) -> None:
    """Train the network on the BOP dataset --data into the run folder --out (config.json,
    metrics.jsonl, checkpoints/). Multi-GPU: torchrun --nproc_per_node=N -m sphpose_cli train ..."""
    from sphpose_cli.engine.train import TrainOptions, run_train

    opts = TrainOptions(data=data, out=out, profile=profile, config_file=config, overrides=list(set_ or []),
                        epochs=epochs, max_steps=max_steps, device=device, seed=seed, resume=resume,
                        backbone_weights=backbone_weights, workers=workers, stop_after_steps=stop_after_steps,
                        validate=not no_validate)
    with RichProgress(unit="steps") as progress:
        res = run_train(opts, progress)
    if not res.is_main:
        return
    if res.status == "finished":
        best = f"; best val ADD(-S) AUC {res.best_metric:.1f}" if res.best_metric is not None else ""
        console.print(f"trained {res.global_step} steps (world_size {res.world_size}) into {res.run_dir}{best}")
    else:
        err_console.print(f"sphpose: {res.status} after step {res.global_step}; checkpoint saved to "
                          f"{res.run_dir / 'checkpoints' / 'latest.pt'} (continue with --resume)", markup=False)
        if res.status == "interrupted":
            raise typer.Exit(code=130)
