"""``table_mnist.csv`` / ``table_mnist.md``, with the paper's accuracies beside ours."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from sphpose_cli.eval.report import md_table
from sphpose_cli.experiments.mnist.config import MnistConfig
from sphpose_cli.experiments.mnist.paper import MNIST_COLUMNS, PAPER_MNIST


def write_tables(out_dir: str | Path, results: dict, cfg: MnistConfig, data, seconds: float,
                 n_train: int, n_test: int, command: str | None = None) -> None:
    """``table_mnist.csv`` (model,nr_nr,r_r,nr_r) and ``table_mnist.md`` (with the paper's)."""
    from sphpose_cli.utils.atomic import staged_into

    csv = [",".join(("model", *MNIST_COLUMNS))] + [
        ",".join((m, *(f"{r[c]:.4f}" for c in MNIST_COLUMNS))) for m, r in results.items()]
    labels = {"nr_nr": "NR/NR", "r_r": "R/R", "nr_r": "NR/R"}
    header = ["model"] + [f"{labels[c]} {who}" for c in MNIST_COLUMNS for who in ("ours", "paper")]
    body = [[m, *(v for c in MNIST_COLUMNS for v in (f"{r[c]:.3f}", f"{PAPER_MNIST[m][c]:.2f}"))]
            for m, r in results.items()]
    md = ["# Rotated MNIST (paper Table \"MNIST\")", "", md_table(header, body)]
    source = f"MNIST IDX files in `{data}`" if data else "scikit-learn `load_digits` (8x8 upsampled to 32x32)"
    md += ["", f"Data: {source}; {n_train} train / {n_test} test images.",
           f"Profile `{cfg.profile}`, seed {cfg.seed}, lmax {cfg.lmax}, epochs flat {cfg.flat_epochs} / "
           f"spherical {cfg.sphere_epochs}; time {seconds:.1f} s.", ""]
    if command:
        md += [f"Command: `{command}`", ""]
    md += [f"Config: `{asdict(cfg)}`"]
    with staged_into(out_dir) as stage:
        (Path(stage) / "table_mnist.csv").write_text("\n".join(csv) + "\n", encoding="utf-8")
        (Path(stage) / "table_mnist.md").write_text("\n".join(md) + "\n", encoding="utf-8")
