"""Shared fixtures: one tiny noise-free dataset rendered once per session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """mini profile, 2 scenes x 3 frames per split, no sensor noise."""
    from sphpose_cli.data.synthetic.prepare import prepare_synthetic

    out = tmp_path_factory.mktemp("syn") / "ds"
    prepare_synthetic(out, "mini", seed=7, limit_frames=3, limit_scenes=2, noise=False)
    return out
