"""The suite table: variants, columns, overrides and the paper's numbers, exactly."""

from __future__ import annotations

import pytest

from sphpose_cli.ablation import suites as S


def test_variants_per_suite_are_the_contract():
    assert {n: s.variants for n, s in S.SUITES.items()} == {
        "grid": ("mlp", "g10", "g20", "g60", "g120"),
        "sl": ("direct", "without_sl", "with_sl"),
        "coarse": ("coarse", "refined"),
        "regression": ("cnn_parameter", "cnn_keypoints", "graph_parameter", "graph_keypoints"),
        "matching": ("closest", "bipartite"),
        "depth": ("depth", "plane"),
    }
    assert S.SUITE_NAMES == ("grid", "sl", "coarse", "regression", "matching", "depth", "mnist")


def test_metric_columns():
    cols = {n: [m.column for m in s.metrics] for n, s in S.SUITES.items()}
    assert cols == {"grid": ["auc_adds_sym"], "sl": ["auc_adds"], "coarse": ["auc_adds", "auc_add_or_s"],
                    "regression": ["auc_adds"], "matching": ["auc_adds"],
                    "depth": ["acc_add_or_s_01d", "auc_adds"]}
    assert S.SUITES["grid"].metrics[0].subset == "symmetric"
    assert S.SUITES["depth"].eval_tables == ("ycb", "linemod")


def test_every_variant_has_switches_and_the_base_is_shared():
    used = {v for s in S.SUITES.values() for v in s.variants}
    assert used == set(S.VARIANTS)
    base = {v for v, sw in S.VARIANTS.items() if not sw}
    assert base == {"g20", "with_sl", "refined", "graph_keypoints", "bipartite", "depth"}
    assert set(k for sw in S.VARIANTS.values() for k in sw) <= set(S.KEYS)


@pytest.mark.parametrize("name,train,infer", [
    ("mlp", ("sphere.head=mlp",), ()),
    ("g120", ("sphere.grid=120",), ()),
    ("direct", ("model.regression=cnn", "model.target=parameter", "model.use_sphere=false"), ()),
    ("coarse", (), ("model.refine=false",)),
    ("plane", ("model.use_depth=false",), ()),
    ("closest", ("graph.matching=closest",), ()),
    ("g20", (), ()),
])
def test_variant_overrides(name, train, infer):
    assert S.variant_overrides(name) == (train, infer)


def test_paper_values():
    grid = {v: S.SUITES["grid"].paper[v]["auc_adds_sym"] for v in S.SUITES["grid"].variants}
    # means of the paper's five symmetric objects, by hand
    assert grid == {"mlp": 90.76, "g10": 88.4, "g20": 94.68, "g60": 94.3, "g120": 92.76}
    assert S.SUITES["coarse"].paper == {"coarse": {"auc_adds": 91.1, "auc_add_or_s": 79.5},
                                        "refined": {"auc_adds": 96.3, "auc_add_or_s": 92.7}}
    assert S.SUITES["depth"].paper["plane"]["acc_add_or_s_01d"] == 90.3
    assert S.SUITES["matching"].paper_extra["LINEMOD (no depth)"] == {"closest": 89.5, "bipartite": 90.3}
    assert S.PAPER_MNIST["spherical"]["nr_r"] == 0.90


def test_resolve_suites_and_epochs():
    assert S.resolve_suites("all") == list(S.SUITE_NAMES)
    assert S.resolve_suites("grid, mnist") == ["grid", "mnist"]
    with pytest.raises(ValueError, match="unknown suite 'gird'"):
        S.resolve_suites("gird")
    assert S.ablation_epochs("mini", 10) == round(10 * S.EPOCH_SCALE["mini"])
    assert S.ablation_epochs("small", 1) == 1
    assert S.ablation_epochs("custom", 7) == 7


def test_overrides_load_in_the_real_config():
    """Every override is a real key of sphpose_cli.config (runs once the config exists)."""
    config = pytest.importorskip("sphpose_cli.config")
    base = config.config_hash(config.load_config("mini", None, []))
    for name in S.VARIANTS:
        train, infer = S.variant_overrides(name)
        h = config.config_hash(config.load_config("mini", None, list(train + infer)))
        assert (h == base) == (not train and not infer), name
