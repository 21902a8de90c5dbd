"""The engine's seam: what it needs of the network and meta, the real factory, resume keys."""

from __future__ import annotations


import pytest

from sphpose_cli.config import config_to_dict, load_config
from sphpose_cli.engine.runconfig import (batch_size_of, default_factory, diff_configs,
                                          workers_of)
from sphpose_cli.errors import SphposeError


def test_the_real_factory_builds_posenet_and_datasetmeta():
    import numpy as np

    from sphpose_cli.model.meta import DatasetMeta
    from sphpose_cli.model.network import PoseNet

    fx = default_factory()
    rng = np.random.default_rng(0)
    meta = fx.meta_from_dict(DatasetMeta(
        obj_ids=[1], names=["box"], symmetric=[False], model_points={1: rng.normal(size=(50, 3)) * 0.03},
        keypoints={1: rng.normal(size=(9, 3)) * 0.03}, diameters_m={1: 0.1}, mean_depth_m=0.5,
        image_size=(64, 48)).to_dict())
    model = fx.build_model(load_config("mini", overrides=["sphere.head=mlp"]), meta)
    assert isinstance(meta, DatasetMeta) and isinstance(model, PoseNet)
    assert meta.obj_ids == [1] and model.meta is meta


def test_batch_size_and_workers_come_from_their_one_field():
    cfg = load_config("mini", overrides=["train.batch_size=3", "data.workers=0"])
    assert batch_size_of(cfg) == 3 and workers_of(cfg, None) == 0 and workers_of(cfg, 4) == 4
    with pytest.raises(SphposeError, match="--workers must be >= 0, got -3"):
        workers_of(cfg, -3)


def test_an_old_checkpoint_config_differs_only_where_the_user_changed_it():
    """train --resume compares the checkpoint's config as read today (removed keys dropped)."""
    fx = default_factory()
    old = config_to_dict(load_config("mini"))
    old["model"].update(rotation_head="sphere", matching="bipartite")
    old["graph"].update(use_icp=False, param_head=False)
    now = fx.config_to_dict(load_config("mini", overrides=["train.lr=1e-2"]))
    assert "model.matching" in diff_configs(old, now)
    assert diff_configs(fx.config_to_dict(fx.config_from_dict(old)), now) == ["train.lr"]


def test_infer_checks_the_device_first(tmp_path):
    from sphpose_cli.engine.infer import load_run

    with pytest.raises(SphposeError, match="--device must be cpu, cuda or cuda:N, got 'tpu'"):
        load_run(tmp_path / "no_run", device="tpu")
