"""Session 33's trial: the RGB-only recipe at 168 and 336 epoch steps over three seeds (session 30's
``rgb-seg-sS``, session 32's ``rgb-s336-s0``, this session's ``rgb-s336-s1``/``-s2``), and this session's
one-seed variants of the recipe (``rgb-top2-s0``: ``loss.seg_topk=0.2``; ``rgb-wide-s0``: the wider segmentation
encoder; ``rgb-seglr-s0``: the segmentation at twice the rate); the arms ``r1`` and ``mesh_k10_r1``, ALL ADD-S / ADD(-S) AUC on the test split (200), the held-out renders
s7-s9 (584) and all 784 (``views-s32/summary.py``'s ``scores``), and the three seeds' mean and spread:

    .venv/bin/python results/trials/steps336-s33/summary.py > results/trials/steps336-s33/summary.csv
"""
import importlib.util
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("views_s32", HERE.parent / "views-s32" / "summary.py")
views = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(views)

TRAININGS = {"recipe 168": [f"rgb-seg-s{s}" for s in range(3)], "336 steps": [f"rgb-s336-s{s}" for s in range(3)],
             "seg_topk 0.2": ["rgb-top2-s0"], "wide seg": ["rgb-wide-s0"], "seg lr 8e-3": ["rgb-seglr-s0"]}

print("training,run,arm," + ",".join(views.COLS))
for name, runs in TRAININGS.items():
    for arm in views.ARMS:
        rows = [views.scores(r, arm) for r in runs]
        for run, w in zip(runs, rows):
            print(",".join([name, run, arm] + [f"{w[k]:.2f}" if k in w else "" for k in views.COLS]))
        if len(runs) > 1 and all(set(views.COLS) <= set(w) for w in rows):
            m = {k: np.mean([w[k] for w in rows]) for k in views.COLS}
            lo = {k: min(w[k] for w in rows) for k in views.COLS}
            hi = {k: max(w[k] for w in rows) for k in views.COLS}
            print(",".join([name, "mean", arm] + [f"{m[k]:.2f}" for k in views.COLS]))
            print(",".join([name, "min-max", arm] + [f"{lo[k]:.2f}-{hi[k]:.2f}" for k in views.COLS]))
