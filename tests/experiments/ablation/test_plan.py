"""Dedup of variants into runs by config hash; cache keys."""

from __future__ import annotations

from pathlib import Path

from sphpose_cli.experiments.ablation import plan as P
from sphpose_cli.experiments.ablation.suites import SUITES

POSE = list(SUITES)


def _plan(kit, infer_set=True, **kw):
    args = dict(profile="mini", data=Path("d"), seed=0, backend=kit.FakeBackend(),
                infer_set=infer_set, epochs=4, fingerprint="fp")
    args.update(kw)
    return P.build_plan(POSE, **args)


def test_all_suites_dedupe_to_twelve_trainings_with_infer_set(kit):
    plan = _plan(kit)
    assert len(plan.refs) == 18
    assert len(plan.runs) == 12
    base = plan.refs[("grid", "g20")].run_key
    for sv in [("sl", "with_sl"), ("coarse", "refined"), ("coarse", "coarse"),
               ("regression", "graph_keypoints"), ("matching", "bipartite"), ("depth", "depth")]:
        assert plan.refs[sv].run_key == base, sv
    assert plan.refs[("coarse", "coarse")].eval_slug == "model.refine-false"
    assert plan.refs[("coarse", "refined")].eval_slug == "default"
    assert set(plan.runs[base].evals) == {"default", "model.refine-false"}
    # the base run keeps the union of the tables its rows need
    assert plan.runs[base].evals["default"].tables == ("linemod", "ycb")
    assert plan.runs[base].evals["model.refine-false"].tables == ("ycb",)
    assert plan.epochs == 4


def test_without_infer_set_the_coarse_row_is_its_own_training(kit):
    plan = _plan(kit, infer_set=False)
    assert len(plan.runs) == 13
    coarse = plan.runs[plan.refs[("coarse", "coarse")].run_key]
    assert coarse.train_overrides == ("model.refine=false",)
    assert list(coarse.evals) == ["default"]
    assert plan.refs[("coarse", "coarse")].run_key != plan.refs[("coarse", "refined")].run_key


def test_key_depends_on_config_seed_epochs_and_data(kit):
    a = _plan(kit)
    key = a.refs[("grid", "mlp")].run_key
    assert _plan(kit).refs[("grid", "mlp")].run_key == key
    assert _plan(kit, seed=1).refs[("grid", "mlp")].run_key != key
    assert _plan(kit, epochs=5).refs[("grid", "mlp")].run_key != key
    assert _plan(kit, fingerprint="other").refs[("grid", "mlp")].run_key != key
    assert P.run_key("h", 0, 4, "fp") == P.run_key("h", 0, 4, "fp")
    assert len(P.run_key("h", 0, 4, "fp")) == 16


def test_default_epochs_come_from_the_profile(kit):
    plan = P.build_plan(["matching"], "mini", Path("d"), 0, kit.FakeBackend(epochs=20), True,
                        fingerprint="fp")
    assert plan.epochs == 20  # 20 x EPOCH_SCALE["mini"] = 1.0
    plan = P.build_plan(["matching"], "small", Path("d"), 0, kit.FakeBackend(epochs=30), True,
                        fingerprint="fp")
    assert plan.epochs == 1


def test_step_budget_of_the_profile_reaches_the_key_and_the_train_command(kit):
    from sphpose_cli.experiments.ablation.runner import train_argv
    from sphpose_cli.experiments.ablation.suites import ABLATION_MAX_STEPS

    be = kit.FakeBackend(epochs=30)
    small = P.build_plan(["matching"], "small", Path("d"), 0, be, True, fingerprint="fp")
    assert small.max_steps == ABLATION_MAX_STEPS["small"] > 0
    run = next(iter(small.runs.values()))
    argv = train_argv(small, run, Path("r"), ["sphpose"], resume=False)
    assert argv[argv.index("--max-steps") + 1] == str(small.max_steps)
    whole = P.build_plan(["matching"], "small", Path("d"), 0, be, True, fingerprint="fp", max_steps=0)
    assert whole.max_steps is None and "--max-steps" not in train_argv(whole, next(iter(whole.runs.values())),
                                                                       Path("r"), ["sphpose"], resume=False)
    assert set(small.runs).isdisjoint(whole.runs)  # the budget is part of the cache key
    assert P.build_plan(["matching"], "mini", Path("d"), 0, be, True, fingerprint="fp").max_steps is None


def test_profile_settings_start_every_runs_overrides(kit):
    """``suites.ABLATION_SETTINGS``: the small suite's runs all start with the profile's cut
    object phase (and reach ``sphpose train`` as ``--set``); mini's carry only their variant's."""
    from sphpose_cli.experiments.ablation.runner import train_argv
    from sphpose_cli.experiments.ablation.suites import ABLATION_SETTINGS

    be = kit.FakeBackend(epochs=13)
    small = P.build_plan(["matching", "depth"], "small", Path("d"), 0, be, True, fingerprint="fp")
    pre = ABLATION_SETTINGS["small"]
    assert "train.object_steps=240" in pre
    for run in small.runs.values():
        assert run.train_overrides[:len(pre)] == pre
        argv = train_argv(small, run, Path("r"), ["sphpose"], resume=False)
        assert all(argv[i + 1] == o for o, i in zip(pre, [j for j, a in enumerate(argv) if a == "--set"]))
    plane = small.runs[small.refs[("depth", "plane")].run_key]
    assert plane.train_overrides[len(pre):] == ("model.use_depth=false",)
    mini = P.build_plan(["matching"], "mini", Path("d"), 0, be, True, fingerprint="fp")
    assert all(not set(pre) & set(r.train_overrides) for r in mini.runs.values())


def test_data_fingerprint_tracks_the_manifest(tmp_path):
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "models_info.json").write_text("{}")
    a = P.data_fingerprint(tmp_path)
    assert P.data_fingerprint(tmp_path) == a
    (tmp_path / "dataset.json").write_text('{"name": "x"}')
    b = P.data_fingerprint(tmp_path)
    assert b != a
    (tmp_path / "models" / "models_info.json").write_text('{"1": {}}')
    assert P.data_fingerprint(tmp_path) != b


def test_eval_slug():
    assert P.eval_slug(()) == "default"
    assert P.eval_slug(("model.refine=false", "model.icp=true")) == "model.refine-false-model.icp-true"


def test_real_config_dedupes_the_same_way():
    pytest = __import__("pytest")
    pytest.importorskip("sphpose_cli.config")
    plan = P.build_plan(POSE, "mini", Path("d"), 0, P.SphposeConfigBackend(), True, fingerprint="fp")
    assert len(plan.runs) == 12
    from sphpose_cli.experiments.ablation.suites import ablation_epochs
    from sphpose_cli.config import load_config

    assert plan.epochs == ablation_epochs("mini", load_config("mini").train.epochs)
