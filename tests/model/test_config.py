"""Config tree: profiles, typed overrides, links, files, hash, round trip, errors."""

from __future__ import annotations

import json

import pytest

from sphpose_cli.config import (PROFILES, config_from_dict, config_hash, config_to_dict, load_config,
                                profile_config)
from sphpose_cli.errors import InputError, SphposeError


def test_paper_profile_is_the_papers_configuration():
    c = profile_config("paper")
    assert c.seg.widths == (64, 128, 256, 512) and c.seg.psp_channels == 1024
    assert c.sphere.grid == 20 and c.sphere.head == "sphere"
    assert c.graph.grid_size == 20 and c.graph.hidden_dim == 192 and c.graph.num_unpool == 2
    assert c.graph.num_keypoints == 8 and c.graph.matching == "bipartite" and not c.graph.use_icp
    assert (c.loss.w_seg, c.loss.w_kp) == (2.0, 1.0)   # PVN3D's weights


def test_profiles_scale_down():
    mini, small, paper = (profile_config(p) for p in PROFILES)
    # small keeps mini's encoder widths (its images have 4x the pixels; the step budget of the
    # ablation suite is what decides, docs/network.md "Profiles"), with heads at 1/2
    assert mini.seg.widths[3] <= small.seg.widths[3] < paper.seg.widths[3]
    assert (mini.seg.head_stride, small.seg.head_stride, paper.seg.head_stride) == (1, 2, 1)
    assert mini.graph.grid_size < small.graph.grid_size < paper.graph.grid_size
    assert mini.model.crop_size < small.model.crop_size < paper.model.crop_size
    assert mini.sphere.lmax < small.sphere.lmax < paper.sphere.lmax


def test_overrides_are_typed_by_field():
    c = load_config("mini", overrides=["train.lr=3e-4", "model.use_depth=false", "seg.widths=8,16,32,64",
                                       "train.epochs=7", "sphere.grid=60", "data.image_size=160,120"])
    assert c.train.lr == pytest.approx(3e-4) and isinstance(c.train.lr, float)
    assert c.model.use_depth is False
    assert c.seg.widths == (8, 16, 32, 64) and c.train.epochs == 7 and c.sphere.grid == 60
    assert c.data.image_size == (160, 120)


def test_variant_switches_are_mirrored_into_stage_configs():
    c = load_config("mini", overrides=["model.matching=closest", "model.rotation_head=mlp", "model.icp=true"])
    assert (c.graph.matching, c.sphere.head, c.graph.use_icp) == ("closest", "mlp", True)
    c = load_config("mini", overrides=["graph.matching=closest"])       # the stage side works too
    assert c.model.matching == "closest" and c.graph.matching == "closest"
    c = load_config("mini", overrides=["model.regression=graph", "model.target=parameter"])
    assert c.graph.param_head is True
    assert load_config("mini").graph.param_head is False


@pytest.mark.parametrize("bad, needle", [
    (["train.lrr=1"], "train.lrr"), (["nosuch.x=1"], "nosuch"), (["lr=1"], "lr"),
    (["train.epochs=abc"], "train.epochs"), (["model.use_depth=maybe"], "model.use_depth"),
    (["model.matching=nearest"], "model.matching"), (["sphere.grid=11"], "grid"),
    (["seg.widths=1,2"], "seg.widths"), (["train.lr"], "key=value")])
def test_bad_overrides_name_the_key(bad, needle):
    with pytest.raises(SphposeError, match=needle.replace(".", r"\.")):
        load_config("mini", overrides=bad)


def test_unknown_profile():
    with pytest.raises(SphposeError, match="profile"):
        load_config("huge")


def test_file_then_overrides(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("train:\n  lr: 0.01\n  epochs: 3\nmodel:\n  regression: cnn\n")
    c = load_config("mini", f, ["train.epochs=5"])
    assert (c.train.lr, c.train.epochs, c.model.regression) == (0.01, 5, "cnn")
    j = tmp_path / "c.json"
    j.write_text(json.dumps({"profile": "small", "graph": {"top_n": 3}}))
    c = load_config(None, j)
    assert c.profile == "small" and c.graph.top_n == 3 and c.graph.grid_size == 14
    with pytest.raises(SphposeError, match="conflicts"):
        load_config("mini", j)
    (tmp_path / "bad.yaml").write_text("train: [1, 2\n")
    with pytest.raises(InputError):
        load_config("mini", tmp_path / "bad.yaml")
    (tmp_path / "typo.yaml").write_text("trian:\n  lr: 1\n")
    with pytest.raises(SphposeError, match="trian"):
        load_config("mini", tmp_path / "typo.yaml")


def test_round_trip_and_resolved_file(tmp_path):
    c = load_config("small", overrides=["model.matching=closest", "seg.taps=8,1", "train.seed=3"])
    d = config_to_dict(c)
    assert config_from_dict(json.loads(json.dumps(d))) == c
    d["world_size"] = 2                       # what the engine adds to config.json
    (tmp_path / "config.json").write_text(json.dumps(d))
    assert load_config(None, tmp_path / "config.json") == c


def test_hash_is_stable_and_sensitive():
    a = load_config("mini")
    assert config_hash(a) == config_hash(load_config("mini")) and len(config_hash(a)) == 12
    assert config_hash(load_config("mini", overrides=["train.lr=1e-2"])) != config_hash(a)
    assert config_hash(load_config("mini", overrides=["model.matching=closest"])) != config_hash(a)
    assert config_hash(load_config("mini", overrides=["data.workers=7"])) == config_hash(a)
    assert config_hash(load_config("small")) != config_hash(a)
