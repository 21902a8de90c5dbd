"""Settings of the rotated-MNIST experiment: the ``sphpose mnist`` options on top of the config
tree's :class:`~sphpose_cli.config.MnistConfig` (its profiles live in ``config/profiles.py``)."""

from __future__ import annotations

from sphpose_cli.config import MnistConfig

__all__ = ["MnistConfig", "mnist_config"]


def mnist_config(profile: str, seed: int = 0, epochs: int | None = None, limit: int | None = None,
                 lmax: int | None = None) -> MnistConfig:
    """The config of ``sphpose mnist`` options: a profile plus the hidden test knobs.

    ``epochs`` sets both models' epochs; ``limit`` caps the training set (the test set at half of
    it, at least 2). An unknown profile is a :class:`SphposeError` naming the choices.
    """
    from sphpose_cli.errors import SphposeError

    if profile not in ("mini", "small", "paper"):
        raise SphposeError(f"--profile must be mini, small or paper, got {profile!r}")
    return MnistConfig.for_profile(profile, seed=seed, lmax=lmax, sphere_epochs=epochs, flat_epochs=epochs,
                                   n_train=limit, n_test=None if limit is None else max(2, limit // 2))
