"""`sphpose ablate` (issues #8, #14): parse options, call
:func:`sphpose_cli.experiments.ablation.ablate.run_ablations` (the paper's ablation tables, cached by
config hash; runs in this process (`--jobs`) or as submitit jobs (`--launcher local|slurm`))."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from sphpose_cli.cli.common import DataOpt, DeviceOpt, OutOpt, ProfileOpt, RichProgress, SeedOpt, command, console
from sphpose_cli.cli.main import app


@command(app, "ablate")
def ablate_cmd(
    suite: Annotated[str, typer.Option("--suite", help="grid, sl, coarse, regression, matching, "
                                       "depth, mnist, a comma list, or all.")] = "all",
    profile: ProfileOpt = "small",
    data: DataOpt = None,
    jobs: Annotated[int, typer.Option("--jobs", min=1, help="Trainings run in parallel (threads split).")] = 1,
    force: Annotated[bool, typer.Option("--force", help="Retrain and re-evaluate every run.")] = False,
    seed: SeedOpt = 0,
    out: OutOpt = Path("results/ablations"),
    runs: Annotated[Path, typer.Option("--runs", help="Run cache folder.")] = Path("runs/ablations"),
    epochs: Annotated[Optional[int], typer.Option("--epochs", min=1, help="Training epochs per run; "
                                                  "default: the profile's epochs × the ablation scale.")] = None,
    max_steps: Annotated[Optional[int], typer.Option("--max-steps", min=0, help="Step budget per training; "
                                                     "default: the profile's budget (experiments.ablation."
                                                     "suites.ABLATION_MAX_STEPS; the table footer names it), "
                                                     "0: whole epochs.")] = None,
    device: DeviceOpt = None,
    launcher: Annotated[Optional[str], typer.Option("--launcher", help="local | slurm: each run's train → "
                                                    "infer → eval as one submitit job (default: subprocesses "
                                                    "of this command, --jobs at a time).")] = None,
    status: Annotated[bool, typer.Option("--status", help="Show per variant: cached / queued / running / "
                                         "failed / new, job id, log. Submits nothing.")] = False,
    collect: Annotated[bool, typer.Option("--collect", help="Write the tables from the run cache; "
                                          "submits nothing.")] = False,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Print the jobs and their commands; "
                                          "submits nothing.")] = False,
    no_wait: Annotated[bool, typer.Option("--no-wait", help="--launcher: submit and return (the same "
                                          "command again, or --collect, writes the tables).")] = False,
    slurm_config: Annotated[Optional[Path], typer.Option("--slurm-config", help="YAML/JSON file whose "
                                                         "`slurm:` section sets the options below.")] = None,
    partition: Annotated[Optional[str], typer.Option("--partition", help="Slurm partition.")] = None,
    time_limit: Annotated[Optional[str], typer.Option("--time", help="Job time limit: minutes or "
                                                      "[D-]HH:MM:SS (default 240 min).")] = None,
    gpus_per_task: Annotated[Optional[int], typer.Option("--gpus-per-task", min=0, help="GPUs per job; "
                                                         "more than 1 trains under torchrun.")] = None,
    cpus_per_task: Annotated[Optional[int], typer.Option("--cpus-per-task", min=1, help="CPUs per job.")] = None,
    mem: Annotated[Optional[str], typer.Option("--mem", help="Memory per job (Slurm --mem, e.g. 32G).")] = None,
    account: Annotated[Optional[str], typer.Option("--account", help="Slurm account.")] = None,
    slurm_extra: Annotated[Optional[str], typer.Option("--slurm-extra", help="More sbatch options, e.g. "
                                                       "\"--qos=high --constraint=a100\".")] = None,
) -> None:
    """Reproduce the paper's ablation tables into --out/<table>.csv and .md (cached runs under --runs).
    --data: a prepared BOP dataset (default: render datasets/synthetic-PROFILE, resumable);
    --device is passed to sphpose train."""
    from sphpose_cli.experiments.ablation.ablate import AblateOptions, run_ablations
    from sphpose_cli.experiments.ablation.launch import slurm_options

    # Parsing only: the Slurm file and flags become one typed SlurmOptions (an error names the file).
    slurm = slurm_options(slurm_config, partition=partition, time=time_limit, gpus_per_task=gpus_per_task,
                          cpus_per_task=cpus_per_task, mem=mem, account=account, extra=slurm_extra)
    opts = AblateOptions(suites=[suite], profile=profile, data=data, jobs=jobs, force=force,
                         seed=seed, out=out, runs_root=runs, epochs=epochs, device=device,
                         max_steps=-1 if max_steps is None else max_steps, launcher=launcher,
                         slurm=slurm, status=status, collect=collect, dry_run=dry_run, wait=not no_wait)
    with RichProgress(unit="runs") as progress:
        report = run_ablations(opts, progress=progress)
    if report.written:
        console.print(f"wrote {len(report.written)} files under {out} in {report.seconds / 60:.1f} min",
                      markup=False)
