"""The suite table against the paper's own main tables and the real config tree."""

from __future__ import annotations

import pytest

from sphpose_cli.config import config_to_dict, load_config
from sphpose_cli.eval.report import load_reported
from sphpose_cli.experiments.ablation import suites as S


def _base(suite: S.Suite) -> str:
    base = [v for v in suite.variants if not S.VARIANTS[v]]
    assert len(base) == 1, (suite.name, base)
    return base[0]


@pytest.mark.parametrize("name", list(S.SUITES))
def test_each_suite_has_one_base_row_and_the_paper_ranks_it_first(name):
    """The full model (the base config) is the paper's best row of every ablation table."""
    suite = S.SUITES[name]
    base = _base(suite)
    for m in suite.metrics:
        vals = {v: suite.paper[v][m.column] for v in suite.variants if m.column in suite.paper.get(v, {})}
        if vals:
            assert max(vals, key=vals.get) == base, (name, m.column, vals)


def test_paper_values_agree_with_the_papers_main_tables():
    """Where an ablation row is the paper's full model, its value is the main table's."""
    ycb = load_reported()["datasets"]["ycbv"]["metrics"]
    lm = load_reported()["datasets"]["linemod"]["metrics"]["acc_add_or_s_01d"]["methods"]
    ours = {m: ycb[m]["methods"]["Ours (depth)"] for m in ("auc_adds", "auc_add_or_s")}
    grid_g20 = {o: row["g20"] for o, row in S.PAPER_GRID_PER_OBJECT.items()}
    assert grid_g20 == {o: ours["auc_adds"]["per_object"][o] for o in grid_g20}
    assert set(grid_g20) == set(load_reported()["datasets"]["ycbv"]["symmetric"])
    assert S.SUITES["coarse"].paper["refined"] == {m: ours[m]["average"] for m in ours}
    assert S.SUITES["regression"].paper["graph_keypoints"]["auc_adds"] == ours["auc_adds"]["average"]
    assert S.SUITES["depth"].paper["depth"]["acc_add_or_s_01d"] == lm["Ours (depth)"]["average"]
    assert S.SUITES["depth"].paper["plane"]["acc_add_or_s_01d"] == lm["Ours (plane)"]["average"]


def test_grid_paper_column_is_the_mean_of_the_five_objects():
    grid = {v: S.SUITES["grid"].paper[v]["auc_adds_sym"] for v in S.SUITES["grid"].variants}
    # by hand: e.g. g20 (94.3 + 94.1 + 95.6 + 91.1 + 98.3) / 5 = 94.68
    assert grid == {"mlp": 90.76, "g10": 88.4, "g20": 94.68, "g60": 94.3, "g120": 92.76}


def test_every_variant_is_used_and_switches_only_known_keys():
    used = [v for s in S.SUITES.values() for v in s.variants]
    assert set(used) == set(S.VARIANTS)
    assert set(k for sw in S.VARIANTS.values() for k in sw) <= set(S.KEYS)
    assert S.SUITE_NAMES[-1] == "mnist" and set(S.SUITE_NAMES[:-1]) == set(S.SUITES)


@pytest.mark.parametrize("name,train,infer", [
    ("mlp", ("sphere.head=mlp",), ()),
    ("g120", ("sphere.grid=120",), ()),
    ("direct", ("model.regression=cnn", "model.target=parameter", "model.use_sphere=false"), ()),
    ("coarse", (), ("model.refine=false",)),
    ("g20", (), ()),
])
def test_variant_overrides_split_sort_and_format(name, train, infer):
    assert S.variant_overrides(name) == (train, infer)


def _get(tree: dict, dotted: str):
    for part in dotted.split("."):
        tree = tree[part]
    return tree


@pytest.mark.parametrize("name", list(S.VARIANTS))
def test_each_override_sets_its_field_in_the_real_config(name):
    base = load_config("mini", None, [])
    train, infer = S.variant_overrides(name)
    cfg = load_config("mini", None, list(train + infer))
    tree = config_to_dict(cfg)
    for logical, value in S.VARIANTS[name].items():
        assert _get(tree, S.KEYS[logical]) == value, (name, logical)
    from sphpose_cli.config import config_hash

    assert (config_hash(cfg) == config_hash(base)) == (not train and not infer), name


def test_resolve_suites_and_epochs():
    assert S.resolve_suites("all") == list(S.SUITE_NAMES)
    assert S.resolve_suites("grid, mnist") == ["grid", "mnist"]
    with pytest.raises(ValueError, match="unknown suite 'gird'"):
        S.resolve_suites("gird")
    assert S.ablation_epochs("mini", 10) == round(10 * S.EPOCH_SCALE["mini"])
    assert S.ablation_epochs("small", 1) == 1
    assert S.ablation_epochs("custom", 7) == 7
