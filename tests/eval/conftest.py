"""Shared fixtures for the evaluator tests: one toy BOP dataset per test module."""

from __future__ import annotations

import pytest

from sphpose_cli.data.bop import BopDataset
from tests.toy_bop import make_solids_bop


@pytest.fixture(scope="module")
def toy_root(tmp_path_factory):
    return make_solids_bop(tmp_path_factory.mktemp("toy") / "toy", n_scenes=2, n_images=3, seed=0)


@pytest.fixture(scope="module")
def toy(toy_root):
    return BopDataset(toy_root)
