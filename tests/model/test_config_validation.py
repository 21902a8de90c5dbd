"""Every config value is checked when the tree is built: one SphposeError naming the dotted key."""

from __future__ import annotations

import dataclasses
import re
import typing

import pytest

from sphpose_cli.config import (SECTIONS, GraphConfig, MnistConfig, SphereConfig, TrainConfig, check_device,
                                load_config)
from sphpose_cli.errors import SphposeError


def _fields(cls):
    hints = typing.get_type_hints(cls)
    return [(f.name, hints[f.name]) for f in dataclasses.fields(cls)]


def _raises(key: str, overrides: list[str]):
    with pytest.raises(SphposeError, match=rf"^config: {re.escape(key)} ") as exc:
        load_config("mini", overrides=overrides)
    assert "\n" not in str(exc.value)
    return str(exc.value)


@pytest.mark.parametrize("text, message", [
    ("train.lr=-1", "config: train.lr must be > 0, got -1"),
    ("train.lr=0", "config: train.lr must be > 0, got 0"),
    ("train.lr=nan", "config: train.lr must be a finite number, got nan"),
    ("train.lr=inf", "config: train.lr must be a finite number, got inf"),
    ("train.batch_size=0", "config: train.batch_size must be >= 1, got 0"),
    ("train.epochs=0", "config: train.epochs must be >= 1, got 0"),
    ("train.max_steps=-1", "config: train.max_steps must be >= 0, got -1"),
    ("data.workers=-3", "config: data.workers must be >= 0, got -3"),
    ("data.min_visib_fract=1.5", "config: data.min_visib_fract must be in [0, 1], got 1.5"),
    ("seg.dropout=1", "config: seg.dropout must be in [0, 1), got 1"),
    ("train.scheduler=step", "config: train.scheduler must be one of cosine, constant, got 'step'"),
    ("model.regression=mlp", "config: model.regression must be one of graph, cnn, got 'mlp'"),
    ("graph.matching=nearest", "config: graph.matching must be one of bipartite, closest, got 'nearest'"),
    ("sphere.grid=11", "config: sphere.grid must be one of 10, 20, 60, 120, got 11"),
    ("seg.taps=8,3", "config: seg.taps must be one of 8, 4, 2, 1, got 3"),
    ("seg.widths=8,0,16,16", "config: seg.widths entries must be integers >= 1, got (8, 0, 16, 16)"),
    ("data.image_size=0,48", "config: data.image_size entries must be integers >= 1, got (0, 48)"),
])
def test_each_rule_gives_one_line_naming_the_key(text, message):
    key = text.split("=")[0]
    assert _raises(key, [text]) == message


@pytest.mark.parametrize("overrides, key, rule", [
    (["graph.grid_size=10", "graph.num_samples=99"], "graph.num_samples", "grid_size² = 100"),
    (["graph.num_unpool=1"], "graph.layers_per_group", "must be 2 integers"),
    (["sphere.lmax=8", "sphere.proj_bandwidth=8"], "sphere.proj_bandwidth", "must be >= 9"),
    (["sphere.so3_channels=8,8"], "sphere.so3_channels", "must end with 1"),
    (["sphere.act_grid_beta=8"], "sphere.act_grid_beta", "must be >= 10"),   # mini: 2 lmax + 2
    (["graph.pnp_max_depth_ratio=0.5"], "graph.pnp_max_depth_ratio", "must be >= 1"),
    (["seg.merge_centre=0.25"], "seg.merge_centre", "needs seg.centre_offsets=true"),
])
def test_rules_between_fields(overrides, key, rule):
    assert rule in _raises(key, overrides)


def _bad_value(tp) -> str | None:
    """A --set text that breaks the rules of a field of type ``tp`` (None for bools: typed at parse)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp in (int, float):
        return "-1"      # every number of the tree has a lower bound of 0 or more
    if tp is str:
        return "nonsense"
    if origin is tuple or (args and typing.get_origin(args[0]) is tuple):
        inner = args[0] if origin is not tuple else tp
        n = len(typing.get_args(inner)) if Ellipsis not in typing.get_args(inner) else 2
        return ",".join(["0"] * n)
    return None


CASES = [(f"{name}.{field}", _bad_value(tp)) for name, cls in SECTIONS.items() for field, tp in _fields(cls)
         if _bad_value(tp) is not None]


@pytest.mark.parametrize("key, text", CASES)
def test_every_field_of_the_tree_is_checked(key, text):
    _raises(key, [f"{key}={text}"])


@pytest.mark.parametrize("field, tp", [(f, t) for f, t in _fields(MnistConfig) if _bad_value(t)])
def test_every_mnist_field_is_checked(field, tp):
    value = -1 if tp in (int, float) else "nonsense"
    with pytest.raises(SphposeError, match=rf"^config: mnist\.{field} "):
        MnistConfig(**{field: value})


def test_mnist_bandwidths():
    with pytest.raises(SphposeError, match=r"mnist\.lmax must be < mnist\.coeff_bandwidth \(32\), got 32"):
        MnistConfig.for_profile("mini", lmax=32)
    with pytest.raises(SphposeError, match="unknown profile 'huge'"):
        MnistConfig.for_profile("huge")


def test_direct_construction_is_checked_too():
    with pytest.raises(SphposeError, match=r"^config: train\.lr must be > 0"):
        TrainConfig(lr=0.0)
    with pytest.raises(SphposeError, match=r"^config: graph\.top_n must be an integer, got 2\.5"):
        GraphConfig(top_n=2.5)
    with pytest.raises(SphposeError, match=r"^config: sphere\.head must be one of sphere, mlp"):
        SphereConfig(head="cnn")
    assert SphereConfig(so3_channels=[4, 1]).so3_channels == (4, 1)


@pytest.mark.parametrize("device", ["cpu", "cuda", "cuda:0", "cuda:12"])
def test_devices_torch_names(device):
    assert check_device(device) == device


@pytest.mark.parametrize("device", ["tpu", "gpu", "mps", "xpu:1", "cuda:", "cuda:x", "CPU", " cpu", "cuda:0:1", "", None])
def test_other_devices_are_refused_without_touching_torch(device):
    with pytest.raises(SphposeError, match="--device must be cpu, cuda or cuda:N, got "):
        check_device(device)
