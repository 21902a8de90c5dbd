"""`sphpose ablate` (issues #8, #14): the paper's ablation tables, cached by config hash; runs in
this process (`--jobs`) or as submitit jobs (`--launcher local|slurm`)."""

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
    launcher: Optional[str] = typer.Option(None, "--launcher", help="local | slurm: each run's "
                                           "train → infer → eval as one submitit job (default: "
                                           "subprocesses of this command, --jobs at a time)."),
    status: bool = typer.Option(False, "--status", help="Show per variant: cached / queued / "
                                "running / failed / new, job id, log. Submits nothing."),
    collect: bool = typer.Option(False, "--collect", help="Write the tables from the run cache; "
                                 "submits nothing."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the jobs and their commands; "
                                 "submits nothing."),
    no_wait: bool = typer.Option(False, "--no-wait", help="--launcher: submit and return (the "
                                 "same command again, or --collect, writes the tables)."),
    slurm_config: Optional[Path] = typer.Option(None, "--slurm-config", help="YAML/JSON file whose "
                                                "`slurm:` section sets the options below."),
    partition: Optional[str] = typer.Option(None, "--partition", help="Slurm partition."),
    time_limit: Optional[str] = typer.Option(None, "--time", help="Job time limit: minutes or "
                                             "[D-]HH:MM:SS (default 240 min)."),
    gpus_per_task: Optional[int] = typer.Option(None, "--gpus-per-task", min=0, help="GPUs per "
                                                "job; more than 1 trains under torchrun."),
    cpus_per_task: Optional[int] = typer.Option(None, "--cpus-per-task", min=1, help="CPUs per job."),
    mem: Optional[str] = typer.Option(None, "--mem", help="Memory per job (Slurm --mem, e.g. 32G)."),
    account: Optional[str] = typer.Option(None, "--account", help="Slurm account."),
    slurm_extra: Optional[str] = typer.Option(None, "--slurm-extra", help="More sbatch options, "
                                              "e.g. \"--qos=high --constraint=a100\"."),
) -> None:
    """Reproduce the paper's ablation tables into OUT/<table>.csv and .md (cached runs)."""
    from sphpose_cli.experiments.ablation.ablate import AblateOptions, run_ablations
    from sphpose_cli.experiments.ablation.launch import slurm_options

    slurm = slurm_options(slurm_config, partition=partition, time=time_limit, gpus_per_task=gpus_per_task,
                          cpus_per_task=cpus_per_task, mem=mem, account=account, extra=slurm_extra)
    opts = AblateOptions(suites=[suite], profile=profile, data=data, jobs=jobs, force=force,
                         seed=seed, out=out, runs_root=runs, epochs=epochs, device=device,
                         max_steps=-1 if max_steps is None else max_steps, launcher=launcher,
                         slurm=slurm, status=status, collect=collect, dry_run=dry_run, wait=not no_wait)
    report = run_ablations(opts, log=lambda s: console.print(s, markup=False, highlight=False, soft_wrap=True))
    if report.written:
        console.print(f"wrote {len(report.written)} files under {out} in {report.seconds / 60:.1f} min",
                      markup=False)
