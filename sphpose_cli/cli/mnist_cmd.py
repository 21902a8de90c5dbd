"""`sphpose mnist` (issue #5): the paper's rotated-MNIST table, flat CNN vs spherical learning."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from sphpose_cli.cli.common import command, console
from sphpose_cli.cli.main import app


@command(app, "mnist")
def mnist_cmd(
    out: Annotated[Path, typer.Option("--out", help="Output folder for table_mnist.csv/.md.")],
    data: Annotated[Optional[Path], typer.Option(
        "--data", help="Folder with the MNIST IDX files (train-images-idx3-ubyte[.gz] etc.); "
        "default: scikit-learn's bundled digits.")] = None,
    profile: Annotated[str, typer.Option("--profile", help="mini | small | paper")] = "small",
    seed: Annotated[int, typer.Option("--seed", help="Random seed (data split, rotations, init).")] = 0,
    epochs: Annotated[Optional[int], typer.Option("--epochs", hidden=True)] = None,
    limit: Annotated[Optional[int], typer.Option("--limit", hidden=True)] = None,
    lmax: Annotated[Optional[int], typer.Option("--lmax", hidden=True)] = None,
) -> None:
    """Train/test a flat CNN and the spherical model on non-rotated (NR) and rotated (R) digits
    projected onto the sphere; write the NR/NR, R/R, NR/R accuracies beside the paper's."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from sphpose_cli.experiments.mnist.config import mnist_config
    from sphpose_cli.experiments.mnist.run import run_mnist

    cfg = mnist_config(profile, seed=seed, epochs=epochs, limit=limit, lmax=lmax)
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console, transient=True) as bar:
        task = bar.add_task("mnist", total=1)

        def progress(what: str, done: int, total: int) -> None:
            bar.update(task, description=what, completed=done, total=total)

        res = run_mnist(out, cfg, data=data, progress=progress,
                        command="sphpose " + " ".join(shlex.quote(a) for a in sys.argv[1:]))
    for m, r in res.items():
        console.print(f"{m:9s} NR/NR {r['nr_nr']:.3f}  R/R {r['r_r']:.3f}  NR/R {r['nr_r']:.3f}")
    console.print(f"wrote {out / 'table_mnist.csv'} and {out / 'table_mnist.md'}")
