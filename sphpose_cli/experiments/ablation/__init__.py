"""``sphpose ablate``: the paper's ablation tables as cached runs (issues #8, #14).

- :mod:`.suites` — the data: variants as config overrides of one base config, metrics,
  the paper's reported values, per-profile epochs.
- :mod:`.plan` — dedupe variants into distinct trainings by config hash.
- :mod:`.runner` — one run's train → infer → eval as subprocesses (cache markers, resume),
  and the in-process pool (``--jobs``).
- :mod:`.launch`, :mod:`.jobs` — each run as a submitit job (``--launcher local|slurm``), the job
  records and the per-run states (``--status``).
- :mod:`.metrics` — AUC / 0.1 d accuracy (percent) from the evaluator's ``errors.csv``.
- :mod:`.collect`, :mod:`.tables`, :mod:`.figure` — the tables (CSV + Markdown with the paper
  beside ours) and the summary PNG, written once by the collecting process.
- :mod:`.ablate` — :func:`run_ablations`, the one entry point the CLI calls.
"""

from sphpose_cli.experiments.ablation.ablate import AblateOptions, AblateReport, run_ablations
from sphpose_cli.experiments.ablation.suites import SUITE_NAMES, SUITES, VARIANTS, variant_overrides

__all__ = ["AblateOptions", "AblateReport", "run_ablations", "SUITE_NAMES", "SUITES", "VARIANTS",
           "variant_overrides"]
