"""The trusted evaluator (issue #2): pose errors, prediction readers, the paper's tables.

- :mod:`~sphpose_cli.eval.metrics`: ``add``, ``adi`` (ADD-S), ``re_deg``, ``te``, the YCB
  toolbox's VOCap AUC and thresholded accuracies. Pure numpy/scipy.
- :mod:`~sphpose_cli.eval.predictions`: :class:`PosePrediction`, BOP results CSV read/write.
- :mod:`~sphpose_cli.eval.matfiles`: PoseCNN RSS2018 and DenseFusion ``.mat`` result folders.
- :mod:`~sphpose_cli.eval.targets`: ``test_targets_bop19.json`` / ``keyframe.txt``.
- :mod:`~sphpose_cli.eval.scoring`: one error row per ground-truth instance, ``errors.csv``.
- :mod:`~sphpose_cli.eval.tables`, :mod:`~sphpose_cli.eval.report`: YCB and LINEMOD tables,
  Markdown/LaTeX with the papers' reported numbers.
- :mod:`~sphpose_cli.eval.plots`: accuracy-threshold curves (matplotlib, imported lazily).
- :mod:`~sphpose_cli.eval.run`: :func:`run_eval`, what ``sphpose eval`` and validation call.

Nothing here imports torch. See docs/evaluation.md for the protocol and its sources.
"""
