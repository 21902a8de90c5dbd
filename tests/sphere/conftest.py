"""Sphere tests: Wigner tables cached in a per-session temporary folder, torch seeded."""

from __future__ import annotations

import os

import pytest
import torch


@pytest.fixture(scope="session", autouse=True)
def _wigner_cache(tmp_path_factory):
    old = os.environ.get("SPHPOSE_CACHE")
    os.environ["SPHPOSE_CACHE"] = str(tmp_path_factory.mktemp("sphpose_cache"))
    yield
    if old is None:
        os.environ.pop("SPHPOSE_CACHE", None)
    else:
        os.environ["SPHPOSE_CACHE"] = old


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
