"""The profile table resolves to the same values as before the refactor of issue #12; the config
package imports nothing of the model."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from sphpose_cli.config import (LEGACY_KEYS, PROFILES, MnistConfig, config_from_dict, config_hash, config_to_dict,
                                load_config, profile_config)

#: config_to_dict(load_config(p)) and the MNIST experiment's configs at commit 0db6388
GOLDEN = json.loads((Path(__file__).parent / "config_profiles_0db6388.json").read_text())
#: config_hash of each profile today: ablation caches and run keys depend on it. The values before
#: the refactor (GOLDEN["config_hash"]) differ because LEGACY_KEYS are no longer in the tree and
#: NEW_FIELDS are (before NEW_FIELDS: mini 67d437c747dd, small fc820932a9b7, paper 32ae991e27c6).
HASHES = {"mini": "b6bb765e4d25", "small": "fa59334e5506", "paper": "d8eb618b2ecc"}


#: fields added since the golden, with their default in every profile (issue #13: hypotheses
#: verified by depth, inference-time, 1 = the paper's pipeline; symmetry-aware / soft rotation
#: targets, "none" / 0 = the paper's loss)
NEW_FIELDS = {"model.hypotheses": 1, "model.hypothesis_nms_cells": 2.0, "model.hypothesis_inlier_m": 0.01,
              "loss.sym_target": "none", "loss.sym_steps": 36, "loss.sph_soft_sigma_deg": 0.0}


def _without_legacy(d: dict) -> dict:
    d = json.loads(json.dumps(d))
    for key in LEGACY_KEYS:
        sect, name = key.split(".")
        del d[sect][name]
    return d


def _today(golden: dict) -> dict:
    """The golden resolved tree as today's: legacy keys gone, NEW_FIELDS at their defaults."""
    d = _without_legacy(golden)
    for key, value in NEW_FIELDS.items():
        sect, name = key.split(".")
        d[sect][name] = value
    return d


@pytest.mark.parametrize("profile", PROFILES)
def test_profiles_resolve_to_the_values_before_the_refactor(profile):
    now = config_to_dict(load_config(profile))
    assert now == _today(GOLDEN["config"][profile])
    assert config_to_dict(profile_config(profile)) == now


@pytest.mark.parametrize("profile", PROFILES)
def test_an_old_resolved_config_reads_as_today(profile):
    """runs/demo and ablation caches hold config.json files with the removed keys."""
    assert config_from_dict(GOLDEN["config"][profile]) == load_config(profile)
    assert config_hash(config_from_dict(GOLDEN["config"][profile])) == HASHES[profile]


def test_profile_hashes_are_pinned():
    assert {p: config_hash(load_config(p)) for p in PROFILES} == HASHES


#: deliberate changes since the golden (issue #13: a spherical model that learns on the CPU budget)
MNIST_CHANGES = {
    "mini": dict(lmax=6, sphere_epochs=30, sphere_lr=1e-2, sphere_norm=True, sphere_schedule="onecycle"),
    "small": dict(sphere_epochs=20, sphere_lr=1e-2, sphere_norm=True, sphere_schedule="onecycle"),
    "paper": dict(sphere_norm=False, sphere_schedule="constant"),
}


@pytest.mark.parametrize("profile", PROFILES)
def test_mnist_profiles_are_the_golden_plus_the_named_changes(profile):
    want = {**GOLDEN["mnist"][profile], **MNIST_CHANGES[profile]}
    assert dataclasses.asdict(MnistConfig.for_profile(profile)) == want


def test_mnist_defaults_are_the_papers():
    assert MnistConfig() == MnistConfig.for_profile("paper")
    unset = MnistConfig.for_profile("mini", seed=3, lmax=None, n_train=30)   # unset CLI options are None
    assert (unset.seed, unset.lmax, unset.n_train, unset.n_test) == (3, 6, 30, 200)


def test_config_imports_nothing_of_the_model():
    code = ("import sys, sphpose_cli.config as C; C.load_config('mini', None, ['sphere.grid=10']); "
            "C.config_hash(C.profile_config('paper')); C.MnistConfig.for_profile('small'); "
            "bad = sorted(m for m in sys.modules if m.startswith('sphpose_cli.') and not "
            "m.startswith(('sphpose_cli.config', 'sphpose_cli.errors'))) + "
            "[m for m in ('torch', 'numpy') if m in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
