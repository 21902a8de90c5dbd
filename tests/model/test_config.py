"""Config tree: profiles, typed overrides, precedence, files, unknown keys, bad types, old keys,
round trip, hash."""

from __future__ import annotations

import json

import pytest

from sphpose_cli.config import (LEGACY_KEYS, PROFILES, Config, config_from_dict, config_hash, config_to_dict,
                                load_config, profile_config, with_inference_overrides)
from sphpose_cli.errors import InputError, SphposeError


def test_paper_profile_is_the_papers_configuration():
    c = profile_config("paper")
    assert c == Config()                               # the defaults are the paper's
    assert c.seg.widths == (64, 128, 256, 512) and c.seg.psp_channels == 1024
    assert c.sphere.grid == 20 and c.sphere.head == "sphere" and c.sphere.lmax == 10
    assert c.graph.grid_size == 20 and c.graph.hidden_dim == 192 and c.graph.num_unpool == 2
    assert c.graph.num_keypoints == 8 and c.graph.matching == "bipartite" and not c.model.icp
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
                                       "train.epochs=7", "sphere.grid=60", "data.image_size=160,120",
                                       "data.image_size=none", "graph.matching=closest", "sphere.head=mlp"])
    assert c.train.lr == pytest.approx(3e-4) and isinstance(c.train.lr, float)
    assert c.model.use_depth is False
    assert c.seg.widths == (8, 16, 32, 64) and c.train.epochs == 7 and c.sphere.grid == 60
    assert c.data.image_size is None                  # the last --set of a key wins
    assert (c.graph.matching, c.sphere.head) == ("closest", "mlp")
    assert load_config("mini", overrides=["data.image_size=160,120"]).data.image_size == (160, 120)


def test_precedence_profile_then_file_then_set(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("train:\n  lr: 0.01\n  warmup_steps: 5\n")
    prof = load_config("mini")
    from_file = load_config("mini", f)
    both = load_config("mini", f, ["train.lr=0.02"])
    assert prof.train.lr == 4e-3 and from_file.train.lr == 0.01 and both.train.lr == 0.02
    assert from_file.train.warmup_steps == both.train.warmup_steps == 5
    # what neither the file nor --set names keeps the profile's value, not the paper's
    assert both.train.epochs == prof.train.epochs == 7 != Config().train.epochs


@pytest.mark.parametrize("bad, needle", [
    (["train.lrr=1"], "'train.lrr'"), (["nosuch.x=1"], "'nosuch.x'"), (["lr=1"], "'lr'"),
    (["train.lr.x=1"], "'train.lr.x'"), (["train.lr"], "key=value"), (["=3"], "empty key"),
    (["profile=paper"], "--profile")])
def test_unknown_or_malformed_keys_are_named(bad, needle):
    with pytest.raises(SphposeError, match=needle.replace(".", r"\.")):
        load_config("mini", overrides=bad)


@pytest.mark.parametrize("bad, needle", [
    ("train.epochs=abc", "config: train.epochs must be an integer, got 'abc'"),
    ("train.epochs=2.5", "config: train.epochs must be an integer, got '2.5'"),
    ("train.lr=fast", "config: train.lr must be a number, got 'fast'"),
    ("model.use_depth=maybe", "config: model.use_depth must be true or false, got 'maybe'"),
    ("seg.widths=1,2", "config: seg.widths must have 4 values, got 2"),
    ("seg.widths=a,b,c,d", "config: seg.widths must be an integer, got 'a'"),
    ("data.image_size=160", "config: data.image_size must have 2 values, got 1")])
def test_bad_types_name_the_key(bad, needle):
    with pytest.raises(SphposeError, match=needle.replace(".", r"\.").replace("(", r"\(")):
        load_config("mini", overrides=[bad])


def test_bad_types_in_files(tmp_path):
    for text, needle in (("train:\n  lr: [1, 2]\n", "config: train.lr must be a number"),
                         ("train: 3\n", "config: train must be a mapping, got 3"),
                         ("trian:\n  lr: 1\n", "'trian'"),
                         ("train:\n  lrr: 1\n", "'train.lrr'"),
                         ("model:\n  icp: 2\n", "config: model.icp must be true or false, got 2")):
        (tmp_path / "c.yaml").write_text(text)
        with pytest.raises(SphposeError, match=needle.replace(".", r"\.").replace("[", r"\[")):
            load_config("mini", tmp_path / "c.yaml")


def test_files(tmp_path):
    j = tmp_path / "c.json"
    j.write_text(json.dumps({"profile": "small", "graph": {"top_n": 3}}))
    c = load_config(None, j)
    assert c.profile == "small" and c.graph.top_n == 3 and c.graph.grid_size == 14
    with pytest.raises(SphposeError, match="conflicts"):
        load_config("mini", j)
    (tmp_path / "bad.yaml").write_text("train: [1, 2\n")
    with pytest.raises(InputError, match="bad.yaml:2: invalid YAML"):
        load_config("mini", tmp_path / "bad.yaml")
    (tmp_path / "list.json").write_text("[1]")
    with pytest.raises(InputError, match="expected a mapping"):
        load_config("mini", tmp_path / "list.json")
    with pytest.raises(InputError, match="not found"):
        load_config("mini", tmp_path / "none.yaml")
    with pytest.raises(SphposeError, match="unknown profile 'huge'"):
        load_config("huge")


def test_round_trip_and_resolved_file(tmp_path):
    c = load_config("small", overrides=["graph.matching=closest", "seg.taps=8,1", "train.seed=3"])
    d = config_to_dict(c)
    assert config_from_dict(json.loads(json.dumps(d))) == c
    d.update(world_size=2, config_hash="x", sphpose_version="0")   # what the engine adds
    (tmp_path / "config.json").write_text(json.dumps(d))
    assert load_config(None, tmp_path / "config.json") == c


def test_old_keys_of_run_folders_still_load():
    """A config.json written before the mirrors were removed: each mirror takes its field's value."""
    old = config_to_dict(load_config("mini"))
    old["model"].update(rotation_head="mlp", matching="closest")
    old["sphere"].update(head="mlp", in_channels=128, point_size=16)
    old["graph"].update(matching="closest", use_icp=False, param_head=False)
    old["data"]["batch_size"] = 16
    c = config_from_dict(old)
    assert (c.sphere.head, c.graph.matching, c.model.icp, c.train.batch_size) == ("mlp", "closest", False, 16)
    # an old file that names only the mirror (a hand-written one) sets the field
    c = config_from_dict({"profile": "mini", "model": {"matching": "closest", "icp": True},
                          "graph": {"use_icp": True}, "data": {"batch_size": 3}})
    assert (c.graph.matching, c.model.icp, c.train.batch_size) == ("closest", True, 3)
    with pytest.raises(SphposeError, match="model.matching .* but graph.matching"):
        config_from_dict({"model": {"matching": "closest"}, "graph": {"matching": "bipartite"}})


@pytest.mark.parametrize("old", sorted(LEGACY_KEYS))
def test_set_with_an_old_name_names_the_new_one(old):
    new = LEGACY_KEYS[old]
    needle = f"set {new} instead" if new else "no longer a setting"
    with pytest.raises(SphposeError, match=f"'{old}'.*{needle}"):
        load_config("mini", overrides=[f"{old}=1"])
    with pytest.raises(SphposeError, match=f"'{old}'"):
        with_inference_overrides(load_config("mini"), [f"{old}=1"])


def test_hash_is_stable_and_sensitive():
    a = load_config("mini")
    assert config_hash(a) == config_hash(load_config("mini")) and len(config_hash(a)) == 12
    assert config_hash(load_config("mini", overrides=["train.lr=1e-2"])) != config_hash(a)
    assert config_hash(load_config("mini", overrides=["graph.matching=closest"])) != config_hash(a)
    assert config_hash(load_config("mini", overrides=["data.workers=7", "train.log_every=3"])) == config_hash(a)
    assert config_hash(load_config("small")) != config_hash(a)


def test_a_binary_config_file_is_one_input_error(tmp_path):
    from sphpose_cli.config import read_config_file
    from sphpose_cli.errors import InputError

    bad = tmp_path / "garbage.csv"
    bad.write_bytes(bytes(range(128, 256)) * 4)
    with pytest.raises(InputError, match="not a text file"):
        read_config_file(bad)
