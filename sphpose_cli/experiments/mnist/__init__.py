"""``sphpose mnist``: the rotated-MNIST experiment (paper Table "MNIST"), flat CNN vs spherical.

- :mod:`.digits` — the digit images (MNIST IDX or scikit-learn's) and their projection onto S².
- :mod:`.config` — :class:`MnistConfig` and its profiles.
- :mod:`.inputs` — the subsampled sets as flat images and S² coefficients (optionally rotated).
- :mod:`.models` — the planar CNN and the spherical classifier.
- :mod:`.train` — one training loop and the accuracy.
- :mod:`.paper`, :mod:`.tables` — the paper's numbers (``resources/reported.json``) and our tables.
- :mod:`.run` — :func:`run_mnist`, the one entry point the CLI calls.
"""
