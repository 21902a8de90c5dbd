"""``sphpose ablate``: the paper's ablation tables as cached, parallel runs (issue #8).

- :mod:`.suites` — the data: variants as config overrides of one base config, metrics,
  the paper's reported values, per-profile epochs.
- :mod:`.plan` — dedupe variants into distinct trainings by config hash.
- :mod:`.runner` — run trainings/inference/evaluation as subprocesses (cache, resume, jobs).
- :mod:`.metrics` — AUC / 0.1 d accuracy from the evaluator's ``errors.csv``.
- :mod:`.tables`, :mod:`.figure` — CSV + Markdown tables with the paper beside ours; summary PNG.
- :mod:`.ablate` — :func:`run_ablations`, the one entry point the CLI calls.
"""

from sphpose_cli.experiments.ablation.ablate import AblateOptions, AblateReport, run_ablations
from sphpose_cli.experiments.ablation.suites import SUITE_NAMES, SUITES, VARIANTS, variant_overrides

__all__ = ["AblateOptions", "AblateReport", "run_ablations", "SUITE_NAMES", "SUITES", "VARIANTS",
           "variant_overrides"]
