"""`sphpose mnist` (issue #5): parse options, call :func:`sphpose_cli.experiments.mnist.run.run_mnist`
(the paper's rotated-MNIST table, flat CNN vs spherical learning)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from sphpose_cli.cli.common import OutOpt, ProfileOpt, RichProgress, SeedOpt, command, console
from sphpose_cli.cli.main import app


@command(app, "mnist")
def mnist_cmd(
    out: OutOpt,
    # Not DataOpt: here --data is a folder of MNIST IDX files, not a BOP dataset.
    data: Annotated[Optional[Path], typer.Option(
        "--data", help="Folder with the MNIST IDX files (train-images-idx3-ubyte[.gz] etc.); "
        "default: scikit-learn's bundled digits.")] = None,
    profile: ProfileOpt = "small",
    seed: SeedOpt = 0,
    epochs: Annotated[Optional[int], typer.Option("--epochs", hidden=True)] = None,
    limit: Annotated[Optional[int], typer.Option("--limit", hidden=True)] = None,
    lmax: Annotated[Optional[int], typer.Option("--lmax", hidden=True)] = None,
) -> None:
    """Train/test a flat CNN and the spherical model on non-rotated (NR) and rotated (R) digits
    projected onto the sphere; write the NR/NR, R/R, NR/R accuracies beside the paper's into
    --out (table_mnist.csv, table_mnist.md). --seed: data split, rotations, init."""
    from sphpose_cli.experiments.mnist.config import mnist_config
    from sphpose_cli.experiments.mnist.run import run_mnist

    cfg = mnist_config(profile, seed=seed, epochs=epochs, limit=limit, lmax=lmax)
    with RichProgress(unit="steps", transient=True) as progress:
        res = run_mnist(out, cfg, data=data, progress=progress,
                        command="sphpose " + " ".join(shlex.quote(a) for a in sys.argv[1:]))
    for m, r in res.items():
        console.print(f"{m:9s} NR/NR {r['nr_nr']:.3f}  R/R {r['r_r']:.3f}  NR/R {r['nr_r']:.3f}")
    console.print(f"wrote {out / 'table_mnist.csv'} and {out / 'table_mnist.md'}")
