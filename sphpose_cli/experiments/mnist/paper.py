"""The paper's rotated-MNIST accuracies (Table "MNIST"), read from ``resources/reported.json``.

One source for ``sphpose mnist`` and ``sphpose ablate --suite mnist``.
"""

from __future__ import annotations

from sphpose_cli.eval.report import load_reported

#: columns of ``table_mnist.csv`` after ``model``: trained/tested on non-rotated (NR) or rotated (R).
MNIST_COLUMNS: tuple[str, ...] = tuple(load_reported()["experiments"]["mnist"]["columns"])
#: {"flat" | "spherical": {column: accuracy in [0, 1]}}.
PAPER_MNIST: dict[str, dict[str, float]] = load_reported()["experiments"]["mnist"]["accuracy"]
