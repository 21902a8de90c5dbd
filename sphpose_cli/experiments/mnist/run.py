"""The rotated-MNIST experiment (paper Table "MNIST"): flat CNN vs spherical learning.

Train/test on non-rotated (NR) and rotated (R) digits projected onto the sphere; columns
NR/NR, R/R, NR/R. :func:`run_mnist` runs the four trainings (two models x two training sets)
and writes ``table_mnist.csv`` and ``table_mnist.md`` into the output folder.
"""

from __future__ import annotations

import time
from pathlib import Path
import torch

from sphpose_cli.experiments.mnist.config import MnistConfig
from sphpose_cli.experiments.mnist.inputs import load_digits, make_inputs
from sphpose_cli.experiments.mnist.models import FlatCNN, SphericalClassifier
from sphpose_cli.experiments.mnist.tables import write_tables
from sphpose_cli.experiments.mnist.train import accuracy, train_classifier
from sphpose_cli.utils.progress import Progress, or_null


def run_mnist(out_dir: str | Path, cfg: MnistConfig, data: str | Path | None = None,
              progress: Progress | None = None, command: str | None = None) -> dict[str, dict[str, float]]:
    """Run the experiment and write ``table_mnist.csv`` / ``table_mnist.md`` into ``out_dir``.

    ``progress`` (:class:`~sphpose_cli.utils.progress.Progress`) gets two stages: ``project``
    (the four input sets) and ``train`` (one unit per optimiser step of the four trainings);
    ``command`` (the command line) goes into the Markdown footer.

    Returns ``{"flat": {"nr_nr", "r_r", "nr_r"}, "spherical": {...}}`` accuracies in [0, 1].
    """
    t0 = time.time()
    torch.manual_seed(cfg.seed)
    d = load_digits(data, cfg)
    bar = or_null(progress)
    bar.start(4, "project")
    ytr, yte = torch.from_numpy(d["train_labels"]), torch.from_numpy(d["test_labels"])
    tr_nr = make_inputs(d["train_images"], cfg, None)
    bar.advance()
    tr_r = make_inputs(d["train_images"], cfg, cfg.seed + 1)
    bar.advance()
    te_nr = make_inputs(d["test_images"], cfg, None)
    bar.advance()
    te_r = make_inputs(d["test_images"], cfg, cfg.seed + 2)
    bar.advance()
    steps_per_epoch = -(-len(ytr) // cfg.batch)
    bar.start(2 * steps_per_epoch * (cfg.flat_epochs + cfg.sphere_epochs), "train")

    def tick() -> None:
        bar.advance()

    results: dict[str, dict[str, float]] = {}
    for name in ("flat", "spherical"):
        acc = {}
        for train_set, tests in (("nr", (("nr_nr", te_nr), ("nr_r", te_r))), ("r", (("r_r", te_r),))):
            torch.manual_seed(cfg.seed)
            if name == "flat":
                model, epochs, lr = FlatCNN(2 * cfg.flat_bandwidth), cfg.flat_epochs, cfg.flat_lr
            else:
                model = SphericalClassifier(cfg.lmax, cfg.s2_channels, cfg.so3_channels, cfg.act_grid,
                                            cfg.pool_grid, cfg.sphere_norm)
                epochs, lr = cfg.sphere_epochs, cfg.sphere_lr
            x = (tr_nr if train_set == "nr" else tr_r)[name]
            train_classifier(model, x, ytr, epochs, lr, cfg.batch, cfg.seed, tick,
                             cfg.sphere_schedule if name == "spherical" else "constant")
            for col, te in tests:
                acc[col] = accuracy(model, te[name], yte)
            bar.message(f"{name} trained on {train_set.upper()}: "
                        + ", ".join(f"{col} {acc[col]:.3f}" for col, _ in tests))
        results[name] = {k: acc[k] for k in ("nr_nr", "r_r", "nr_r")}
    write_tables(out_dir, results, cfg, data, time.time() - t0, len(ytr), len(yte), command)
    return results
