"""`sphpose eval` uses every core and stays exact (issue 15, class 12)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sphpose_cli.eval import metrics as M
from sphpose_cli.eval.predictions import PosePrediction
from sphpose_cli.eval.scoring import compute_errors
from sphpose_cli.geometry.rotations import random_rotations


def test_default_threads_are_every_available_core():
    assert M.PointIndex(np.zeros((4, 3))).workers == len(os.sched_getaffinity(0))


@pytest.mark.skipif(M._PyKDTree is None, reason="pykdtree not installed")
def test_pykdtree_queries_run_under_the_index_thread_count(monkeypatch):
    """The OpenMP pool is set to ``workers`` while pykdtree queries, and restored after."""
    from threadpoolctl import threadpool_info

    def omp():
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "openmp"}

    before = omp()
    idx = M.PointIndex(np.random.default_rng(0).normal(size=(50, 3)), backend="pykdtree", workers=1)
    seen = []
    real = idx._tree.query

    def spy(*a, **k):
        seen.append(omp())
        return real(*a, **k)

    monkeypatch.setattr(idx, "_tree", type("T", (), {"query": staticmethod(spy)})())
    idx.nearest(np.zeros((3, 3)))
    assert seen == [{1}] and omp() == before


@pytest.mark.parametrize("backend", ["scipy"] + (["pykdtree"] if M._PyKDTree is not None else []))
def test_adds_equals_the_per_pose_kdtree_reference_for_any_thread_count(toy, backend):
    rng = np.random.default_rng(5)
    preds = []
    for s, i in toy.frames("test"):
        for g in toy.scene_gt("test", s)[i]:
            R = random_rotations(1, rng)[0] if rng.random() < 0.3 else g.R_m2c
            preds.append(PosePrediction(s, i, g.obj_id, 1.0, R, g.t_m2c + rng.normal(size=3) * 0.02))
    runs = [compute_errors(toy, preds, "test", backend=backend, threads=n) for n in (1, 2, 3)]
    for p, r in zip(preds, runs[0]):  # bop_toolkit pose_error.adi: a tree over the estimate per pose
        pts = toy.model_points(p.obj_id)
        g = next(g for g in toy.scene_gt("test", p.scene_id)[p.im_id] if g.obj_id == p.obj_id)
        ref = cKDTree(pts @ p.R_m2c.T + p.t_m2c).query(pts @ g.R_m2c.T + g.t_m2c, k=1)[0].mean()
        assert abs(r.adds_m - ref) < 1e-12
    for other in runs[1:]:
        assert [r.adds_m for r in other] == [r.adds_m for r in runs[0]]
