"""`sphpose ablate` (issue #8): the paper's ablation tables, cached by config hash."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from sphpose_cli.cli.common import command, console
from sphpose_cli.cli.main import app


@command(app, "ablate")
def ablate_cmd(
    suite: str = typer.Option("all", "--suite", help="grid, sl, coarse, regression, matching, "
                              "depth, mnist, a comma list, or all."),
    profile: str = typer.Option("small", "--profile", help="Config profile: mini, small, paper."),
    data: Optional[Path] = typer.Option(None, "--data", help="Prepared BOP dataset; default: "
                                        "render datasets/synthetic-PROFILE (resumable)."),
    jobs: int = typer.Option(1, "--jobs", min=1, help="Trainings run in parallel (threads split)."),
    force: bool = typer.Option(False, "--force", help="Retrain and re-evaluate every run."),
    seed: int = typer.Option(0, "--seed", help="Training seed of every run."),
    out: Path = typer.Option(Path("results/ablations"), "--out", help="Tables folder."),
    runs: Path = typer.Option(Path("runs/ablations"), "--runs", help="Run cache folder."),
    epochs: Optional[int] = typer.Option(None, "--epochs", min=1, help="Training epochs per run; "
                                         "default: the profile's epochs × the ablation scale."),
    max_steps: Optional[int] = typer.Option(None, "--max-steps", min=0, help="Step budget per "
                                            "training; default: the profile's budget (experiments.ablation.suites.ABLATION_MAX_STEPS; "
                                            "the table footer names it), 0: whole epochs."),
    device: Optional[str] = typer.Option(None, "--device", help="Passed to sphpose train."),
) -> None:
    """Reproduce the paper's ablation tables into OUT/<table>.csv and .md (cached runs)."""
    from sphpose_cli.experiments.ablation.ablate import AblateOptions, run_ablations

    opts = AblateOptions(suites=[suite], profile=profile, data=data, jobs=jobs, force=force,
                         seed=seed, out=out, runs_root=runs, epochs=epochs, device=device,
                         max_steps=-1 if max_steps is None else max_steps)
    report = run_ablations(opts, log=lambda s: console.print(s, markup=False, highlight=False))
    console.print(f"wrote {len(report.written)} files under {out} in {report.seconds / 60:.1f} min",
                  markup=False)
