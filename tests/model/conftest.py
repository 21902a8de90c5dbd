"""Tiny hand-built inputs for the model tests: a 2-object meta and a 2-image batch (64×48)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from sphpose_cli.config import load_config
from sphpose_cli.geometry.rotations import random_rotations
from sphpose_cli.model.meta import DatasetMeta

W, H = 64, 48
TINY = ["seg.widths=8,8,16,16", "seg.psp_channels=16", "seg.psp_bins=1,2", "seg.up_channels=16,8,8",
        "seg.feat_channels=8", "graph.grid_size=4", "graph.num_samples=24", "graph.hidden_dim=8",
        "graph.vote_cap=50", "graph.vote_seeds=8", "graph.vote_max_iter=20", "sphere.grid=10",
        "sphere.lmax=2", "sphere.proj_bandwidth=4", "sphere.proj_channels=4", "sphere.s2_channels=4",
        "sphere.so3_channels=4,4,4,1", "sphere.mlp_hidden=16", "model.crop_size=8",
        "model.chamfer_points=30", "model.loss_points=20", "graph.num_keypoints=4",
        # the paper's pipeline (the mini profile's training recipe, issue #13, is tested where named:
        # tests/model/test_zoom_anchor.py, the zoom variants of test_network.py)
        "model.crop_input=features", "model.kp_anchor=false", "data.inplane_rot_deg=0", "sphere.norm=false",
        "loss.sym_target=none", "model.max_graph_instances=0", "model.max_train_instances=16",
        "train.object_steps=0", "loss.w_sph=0.2", "train.batch_size=8", "seg.in_depth=false",
        "loss.seg_dice=0", "loss.w_trans=0", "model.base_spatial=false", "model.crop_classify=false"]


def tiny_config(*extra: str):
    return load_config("mini", overrides=TINY + list(extra))


def box_points(size, n, rng):
    """(n, 3) points on the surface of a box with half-sizes ``size`` and outward normals."""
    size = np.asarray(size, float)
    axis = rng.integers(0, 3, n)
    sign = rng.choice([-1.0, 1.0], n)
    p = rng.uniform(-1, 1, (n, 3))
    p[np.arange(n), axis] = sign
    nrm = np.zeros((n, 3))
    nrm[np.arange(n), axis] = sign
    return p * size, nrm


def tiny_meta(num_keypoints: int = 4) -> DatasetMeta:
    rng = np.random.default_rng(0)
    pts, nrm, kps = {}, {}, {}
    for i, s in ((1, (0.04, 0.03, 0.02)), (5, (0.03, 0.03, 0.05))):
        p, n = box_points(s, 300, rng)
        pts[i], nrm[i] = p.astype(np.float32), n.astype(np.float32)
        kps[i] = np.concatenate([p[:num_keypoints], np.zeros((1, 3))]).astype(np.float32)
    return DatasetMeta(obj_ids=[1, 5], names=["box", "tall"], symmetric=[False, True], model_points=pts,
                       keypoints=kps, diameters_m={1: 0.108, 5: 0.132}, mean_depth_m=0.5,
                       image_size=(W, H), model_normals=nrm, dataset_name="tiny")


def tiny_batch(seed: int = 0, B: int = 2) -> dict:
    """A batch in the loader's format: objects as rectangles with constant depth."""
    g = np.random.default_rng(seed)
    K = torch.tensor([[60.0, 0, W / 2], [0, 60.0, H / 2], [0, 0, 1]])
    rgb = torch.rand(B, 3, H, W, generator=torch.Generator().manual_seed(seed))
    depth = torch.zeros(B, 1, H, W)
    label = torch.zeros(B, H, W, dtype=torch.int64)
    insts = []
    for b in range(B):
        lst = []
        for cls, obj_id, (u0, v0) in ((1, 1, (6, 8)), (2, 5, (36, 20))):
            m = torch.zeros(H, W, dtype=torch.bool)
            m[v0:v0 + 18, u0:u0 + 20] = True
            z = 0.45 + 0.1 * g.random()
            depth[b, 0][m] = z
            label[b][m] = cls
            uc, vc = u0 + 10, v0 + 9
            t = torch.tensor([(uc - W / 2) / 60 * z, (vc - H / 2) / 60 * z, z], dtype=torch.float32)
            R = torch.tensor(random_rotations(1, g)[0], dtype=torch.float32)
            lst.append({"obj_id": obj_id, "cls": cls, "mask": m, "R_m2c": R, "t_m2c": t, "visib_fract": 1.0})
        insts.append(lst)
    rgb[:, 0] += (label == 1).float() * 0.5
    return {"rgb": rgb.clamp(0, 1), "depth": depth, "K": K.expand(B, 3, 3).clone(), "label": label,
            "instances": insts, "frame": [("test", 0, b) for b in range(B)]}


@pytest.fixture
def tiny():
    """The helpers above: ``tiny.config(*overrides)``, ``tiny.meta()``, ``tiny.batch(seed)``,
    ``tiny.box_points(size, n, rng)`` (``--import-mode=importlib`` cannot import conftest)."""
    return SimpleNamespace(config=tiny_config, meta=tiny_meta, batch=tiny_batch, box_points=box_points)
