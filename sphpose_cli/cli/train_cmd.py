"""`sphpose train` (issue #7): parse options, call :func:`sphpose_cli.engine.train.run_train`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from sphpose_cli.cli.common import command, console, err_console
from sphpose_cli.cli.main import app


class _Progress:
    """Rich progress bar fed by the engine's events (rank 0 only)."""

    def __init__(self, enabled: bool):
        self.enabled, self.bar, self.task = enabled, None, None

    def __call__(self, ev: dict) -> None:
        if not self.enabled:
            return
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        if ev["event"] == "start":
            self.bar = Progress(TextColumn("[bold]train"), BarColumn(), MofNCompleteColumn(),
                                TextColumn("{task.fields[info]}"), TimeRemainingColumn(), console=console,
                                transient=False)
            self.bar.start()
            self.task = self.bar.add_task("train", total=ev["total_steps"], completed=ev["global_step"],
                                          info=f"world_size {ev['world_size']}")
        elif ev["event"] == "step" and self.bar is not None:
            self.bar.update(self.task, completed=ev["global_step"],
                            info=f"epoch {ev['epoch'] + 1} loss {ev['loss']:.4f} {ev['images_per_s']:.1f} img/s")
        elif ev["event"] == "epoch" and self.bar is not None:
            val = ""
            if ev.get("val_add_s_auc") is not None:
                val = f"  val ADD-S AUC {ev['val_adds_auc']:.1f}  ADD(-S) AUC {ev['val_add_s_auc']:.1f}"
                val += "  (best)" if ev.get("best") else ""
            self.bar.console.print(f"epoch {ev['epoch']}: loss {ev.get('loss', float('nan')):.4f}{val}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


@command(app, "train")
def train_cmd(
    data: Annotated[Path, typer.Option("--data", help="Prepared BOP dataset folder.")],
    out: Annotated[Path, typer.Option("--out", help="Run folder (config.json, metrics.jsonl, checkpoints/).")],
    profile: Annotated[Optional[str], typer.Option("--profile", help="mini | small | paper [default: mini, "
                                                   "or the --config file's]")] = None,
    config: Annotated[Optional[Path], typer.Option("--config", help="YAML/JSON config file.")] = None,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Override, e.g. train.lr=3e-4 "
                                                      "(repeatable).")] = None,
    epochs: Annotated[Optional[int], typer.Option("--epochs", help="Override train.epochs.")] = None,
    max_steps: Annotated[Optional[int], typer.Option("--max-steps", min=0, help="Override train.max_steps: "
                                                     "stop after this many steps, LR schedule fitted "
                                                     "to them (0 = whole epochs).")] = None,
    device: Annotated[str, typer.Option("--device", help="cpu | cuda (mixed precision with train.amp).")] = "cpu",
    seed: Annotated[Optional[int], typer.Option("--seed", help="Override train.seed.")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run in --out bit-for-bit "
                                         "(starts fresh when it has no checkpoint).")] = False,
    backbone_weights: Annotated[Optional[Path], typer.Option("--backbone-weights",
                                                             help="torchvision ResNet-18 state dict.")] = None,
    workers: Annotated[Optional[int], typer.Option("--workers", help="DataLoader workers "
                                                   "[default: data.workers].")] = None,
    no_validate: Annotated[bool, typer.Option("--no-validate", help="Skip the per-epoch validation.")] = False,
    stop_after_steps: Annotated[Optional[int], typer.Option("--stop-after-steps", hidden=True)] = None,
) -> None:
    """Train the network on a BOP dataset (multi-GPU: torchrun --nproc_per_node=N -m sphpose_cli train ...)."""
    from sphpose_cli.config import read_config_file
    from sphpose_cli.engine.distributed import env_world_size
    from sphpose_cli.engine.train import TrainOptions, run_train

    if profile is None:
        profile = (read_config_file(config).get("profile") if config is not None else None) or "mini"
    opts = TrainOptions(data=data, out=out, profile=profile, config_file=config, overrides=list(set_ or []),
                        epochs=epochs, max_steps=max_steps, device=device, seed=seed, resume=resume, backbone_weights=backbone_weights,
                        workers=workers, stop_after_steps=stop_after_steps, validate=not no_validate)
    rank0 = int(__import__("os").environ.get("RANK", "0")) == 0
    progress = _Progress(rank0)
    try:
        res = run_train(opts, progress)
    finally:
        progress.close()
    if not rank0:
        return
    if res.status == "finished":
        best = f"; best val ADD(-S) AUC {res.best_metric:.1f}" if res.best_metric is not None else ""
        console.print(f"trained {res.global_step} steps (world_size {env_world_size()}) into {res.run_dir}{best}")
    else:
        err_console.print(f"sphpose: {res.status} after step {res.global_step}; checkpoint saved to "
                          f"{res.run_dir / 'checkpoints' / 'latest.pt'} (continue with --resume)", markup=False)
        if res.status == "interrupted":
            raise typer.Exit(code=130)
