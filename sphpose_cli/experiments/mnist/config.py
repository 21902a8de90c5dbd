"""Settings of the rotated-MNIST experiment: :class:`MnistConfig` and its mini / small / paper profiles."""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass
class MnistConfig:
    """Experiment settings; :meth:`for_profile` gives mini / small / paper."""

    profile: str = "small"
    lmax: int = 6
    sphere_epochs: int = 5
    flat_epochs: int = 10
    n_train: int = 0  # 0: all
    n_test: int = 0
    batch: int = 32
    sphere_lr: float = 3e-3
    flat_lr: float = 1e-3
    s2_channels: int = 16
    so3_channels: int = 32
    act_grid: int = 0  # SO(3) grid of the ReLU (0: 3 lmax)
    pool_grid: int = 0  # SO(3) grid of the max-pool (0: the ReLU's grid)
    coeff_bandwidth: int = 32  # DH b of the fine grid the coefficients are computed on
    flat_bandwidth: int = 16  # the flat CNN sees the (2b x 2b) equirectangular grid
    seed: int = 0

    @classmethod
    def for_profile(cls, name: str, **overrides) -> "MnistConfig":
        profiles = {
            "mini": dict(lmax=4, sphere_epochs=4, flat_epochs=5, n_train=500, n_test=200, s2_channels=8,
                         so3_channels=16),
            "small": dict(),
            "paper": dict(lmax=8, sphere_epochs=15, flat_epochs=15),
        }
        if name not in profiles:
            raise ValueError(f"unknown profile {name!r}; expected mini, small or paper")
        given = {k: v for k, v in overrides.items() if v is not None}
        return replace(cls(profile=name), **{**profiles[name], **given})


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
