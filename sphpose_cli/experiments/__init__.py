"""Experiments apart from the library: the paper's ablation suite and the rotated-MNIST table.

- :mod:`.ablation` — ``sphpose ablate``: variants as config overrides, cached runs, tables.
- :mod:`.mnist` — ``sphpose mnist``: flat CNN vs spherical learning on rotated digits.

They use the library (config, train/infer/eval commands, the evaluator's readers, AUC and table
writers); the library never imports them.
"""
