"""The training engine on the stand-in network: outputs, resume bit-for-bit, interrupts, checks."""

from __future__ import annotations

import json

import pytest
import torch

from sphpose_cli.engine.checkpoint import load_checkpoint
from sphpose_cli.engine.logging import read_metrics
from sphpose_cli.engine.train import TrainOptions, lr_factor, run_train
from sphpose_cli.errors import SphposeError
from tests.progress_log import ProgressLog
from tests.toy_bop import make_toy_bop

SET = ["train.batch_size=3", "train.log_every=1", "train.warmup_steps=2"]


def _opts(data, out, **kw):
    kw.setdefault("overrides", SET)
    kw.setdefault("epochs", 3)
    kw.setdefault("workers", 0)
    kw.setdefault("validate", False)
    return TrainOptions(data=data, out=out, profile="mini", seed=5, **kw)


def _weights(run_dir):
    return load_checkpoint(run_dir / "checkpoints" / "latest.pt")["model"]


def _same(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_lr_factor_warmup_and_cosine():
    assert lr_factor(0, 100, 10) == pytest.approx(0.1)
    assert lr_factor(9, 100, 10) == pytest.approx(1.0)
    assert lr_factor(10, 100, 10) == pytest.approx(1.0)
    assert lr_factor(55, 100, 10) == pytest.approx(0.05 + 0.95 * 0.5)  # half-way down the cosine
    assert lr_factor(100, 100, 10) == pytest.approx(0.05)
    assert lr_factor(3, 100, 10, "constant") == pytest.approx(0.4) and lr_factor(90, 100, 10, "constant") == 1.0


def test_outputs_of_a_run(toy_data, tmp_path, factory):
    log = ProgressLog()
    res = run_train(_opts(toy_data, tmp_path / "run"), log, factory)
    run = tmp_path / "run"
    assert res.status == "finished" and res.epoch == 3
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["world_size"] == 1 and cfg["train"]["seed"] == 5 and cfg["train"]["epochs"] == 3
    assert len(cfg["config_hash"]) == 12
    info = json.loads((run / "run.json").read_text())
    assert info["train_frames"] + info["val_frames"] == 10 and info["val_frames"] == 2
    recs = read_metrics(run / "metrics.jsonl")
    steps = [r for r in recs if r["event"] == "step"]
    epochs = [r for r in recs if r["event"] == "epoch"]
    # 8 training frames, batch 3 → 3 steps per epoch
    assert [r["global_step"] for r in steps] == list(range(1, 10))
    assert [r["epoch"] for r in epochs] == [1, 2, 3] and all(r["world_size"] == 1 for r in recs)
    assert all(r["loss"] > 0 and "loss_seg" in r and r["images_per_s"] > 0 for r in steps)
    assert (run / "loss_curve.png").stat().st_size > 1000
    ck = load_checkpoint(run / "checkpoints" / "latest.pt")
    assert (ck["epoch"], ck["epoch_step"], ck["global_step"]) == (3, 0, 9)
    assert (run / "checkpoints" / "best.pt").is_file()
    # progress: one stage of 9 steps, one advance per step, one message per epoch
    assert log.of("start") == [("start", 9, "train", 0)] and log.done_per_stage() == {"train": 9}
    assert [c[1] for c in log.of("message")] == [f"epoch {e}: loss {r['loss']:.4f}" for e, r in zip((1, 2, 3), epochs)]
    assert log.of("advance")[0][2].startswith("epoch 1 loss ")
    # the learning rate followed the schedule: warm-up 2 steps then cosine down to 5 %
    from sphpose_cli.config import load_config

    base_lr = load_config("mini", overrides=SET).train.lr
    assert steps[0]["lr"] == pytest.approx(base_lr * lr_factor(1, 9, 2))


@pytest.mark.parametrize("kill_at", [3, 4])  # an epoch boundary, and mid-epoch
def test_resume_is_bit_for_bit(toy_data, tmp_path, factory, kill_at):
    run_train(_opts(toy_data, tmp_path / "straight"), None, factory)

    def killer(steps):
        if steps == kill_at:
            raise KeyboardInterrupt

    res = run_train(_opts(toy_data, tmp_path / "killed"), ProgressLog(killer), factory)
    assert res.status == "interrupted" and res.global_step == kill_at
    ck = load_checkpoint(tmp_path / "killed" / "checkpoints" / "latest.pt")
    assert ck["global_step"] == kill_at and ck["epoch_step"] == (kill_at - 1) % 3 + 1  # epoch end not yet run
    assert not _same(ck["model"], _weights(tmp_path / "straight"))
    log = ProgressLog()
    res = run_train(_opts(toy_data, tmp_path / "killed", resume=True), log, factory)
    assert res.status == "finished" and res.global_step == 9
    assert log.of("start") == [("start", 9, "train", kill_at)] and log.done_per_stage() == {"train": 9}
    assert _same(_weights(tmp_path / "straight"), _weights(tmp_path / "killed"))
    a = load_checkpoint(tmp_path / "straight" / "checkpoints" / "latest.pt")
    b = load_checkpoint(tmp_path / "killed" / "checkpoints" / "latest.pt")
    assert a["optimizer"]["state"][0]["exp_avg"].equal(b["optimizer"]["state"][0]["exp_avg"])
    # metrics: the resumed log has each step once, with the same losses as the straight run
    la = [r for r in read_metrics(tmp_path / "straight" / "metrics.jsonl") if r["event"] == "step"]
    lb = [r for r in read_metrics(tmp_path / "killed" / "metrics.jsonl") if r["event"] == "step"]
    assert [r["global_step"] for r in lb] == list(range(1, 10))
    assert [r["loss"] for r in la] == [r["loss"] for r in lb]
    # training time is carried across the kill: it only grows
    ta = [r["train_min"] for r in read_metrics(tmp_path / "killed" / "metrics.jsonl") if r["event"] == "epoch"]
    assert len(ta) == 3 and ta == sorted(ta) and b["train_seconds"] >= ck["train_seconds"] > 0


def test_max_steps_cuts_the_last_epoch_and_spans_the_schedule(toy_data, tmp_path, factory):
    """train.max_steps=5 over 3 epochs of 3 steps: 5 steps, epoch 2 cut after 2 of its steps and
    marked last (validated, checkpointed), the cosine schedule spanning 5 steps not 9."""
    from sphpose_cli.config import load_config

    log = ProgressLog()
    over = SET + ["train.max_steps=5"]
    res = run_train(_opts(toy_data, tmp_path / "r", overrides=over), log, factory)
    assert res.status == "finished" and res.global_step == 5 and res.epoch == 2
    assert log.of("start") == [("start", 5, "train", 0)]
    recs = read_metrics(tmp_path / "r" / "metrics.jsonl")
    steps = [r for r in recs if r["event"] == "step"]
    assert [r["global_step"] for r in steps] == [1, 2, 3, 4, 5]
    assert [r["epoch"] for r in recs if r["event"] == "epoch"] == [1, 2]
    base_lr = load_config("mini", overrides=over).train.lr
    assert steps[-1]["lr"] == pytest.approx(base_lr * lr_factor(5, 5, 2))  # the cosine's end: 5 %
    ck = load_checkpoint(tmp_path / "r" / "checkpoints" / "latest.pt")
    assert (ck["epoch"], ck["global_step"]) == (2, 5)
    # a budget above the epochs' total changes nothing
    res = run_train(_opts(toy_data, tmp_path / "big", overrides=SET + ["train.max_steps=100"], epochs=1), None, factory)
    assert res.global_step == 3


def test_stop_after_steps_then_resume_with_workers(toy_data, tmp_path, factory):
    run_train(_opts(toy_data, tmp_path / "a", epochs=2, workers=2), None, factory)
    res = run_train(_opts(toy_data, tmp_path / "b", epochs=2, workers=2, stop_after_steps=2), None, factory)
    assert res.status == "stopped" and res.global_step == 2
    run_train(_opts(toy_data, tmp_path / "b", epochs=2, workers=1, resume=True), None, factory)
    assert _same(_weights(tmp_path / "a"), _weights(tmp_path / "b"))


def test_refuses_existing_run_and_changed_config(toy_data, tmp_path, factory):
    run_train(_opts(toy_data, tmp_path / "r", epochs=1), None, factory)
    with pytest.raises(SphposeError, match="already holds a run"):
        run_train(_opts(toy_data, tmp_path / "r", epochs=1), None, factory)
    with pytest.raises(SphposeError, match="different config.*train.lr"):
        run_train(_opts(toy_data, tmp_path / "r", epochs=1, resume=True, overrides=SET + ["train.lr=0.1"]),
                  None, factory)
    with pytest.raises(SphposeError, match="profile 'mini', not 'small'"):
        o = _opts(toy_data, tmp_path / "r", epochs=1, resume=True)
        o.profile = "small"
        run_train(o, None, factory)
    # more epochs on --resume extends the run
    res = run_train(_opts(toy_data, tmp_path / "r", epochs=2, resume=True), None, factory)
    assert res.status == "finished" and res.global_step == 6


def test_resume_on_other_objects_is_refused(tmp_path, toy_data, factory):
    run_train(_opts(toy_data, tmp_path / "r", epochs=1), None, factory)
    other = make_toy_bop(tmp_path / "other", obj_ids=(1, 3), train_scenes=1, name="other")
    with pytest.raises(SphposeError, match=r"trained on dataset 'toy' with objects \[1, 2\].*'other'"):
        run_train(_opts(other, tmp_path / "r", epochs=2, resume=True), None, factory)


def test_best_checkpoint_follows_validation(toy_data, tmp_path, factory, monkeypatch):
    import sphpose_cli.engine.infer as infer

    scores = iter([{"adds_auc": 50.0, "add_s_auc": 30.0}, {"adds_auc": 40.0, "add_s_auc": 20.0},
                   {"adds_auc": 70.0, "add_s_auc": 45.0}])
    seen = []

    def fake_score(ds, frames, preds, out_dir):
        seen.append((len(frames), sum(len(p.detections) for p in preds), out_dir.name))
        return next(scores)

    monkeypatch.setattr(infer, "score_predictions", fake_score)
    run_train(_opts(toy_data, tmp_path / "r", validate=True, overrides=[*SET, "train.val_every=1"]), None, factory)
    assert [s[2] for s in seen] == ["epoch_001", "epoch_002", "epoch_003"] and seen[0][0] == 2
    best = load_checkpoint(tmp_path / "r" / "checkpoints" / "best.pt")
    assert best["epoch"] == 3 and best["best_metric"] == 45.0
    ep = [r for r in read_metrics(tmp_path / "r" / "metrics.jsonl") if r["event"] == "epoch"]
    assert [r["best"] for r in ep] == [True, False, True] and ep[1]["val_adds_auc"] == 40.0
    # the learning curve: one row per validated epoch, training time increasing
    import csv

    with (tmp_path / "r" / "learning_curve.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3]
    assert [float(r["val_add_s_auc"]) for r in rows] == [30.0, 20.0, 45.0]
    mins = [float(r["train_min"]) for r in rows]
    assert 0 < mins[0] < mins[1] < mins[2] and all(float(r["train_cpu_min"]) > 0 for r in rows)
    assert (tmp_path / "r" / "learning_curve.png").stat().st_size > 1000


def test_resume_is_bit_for_bit_on_the_real_network(toy_data, tmp_path, monkeypatch):
    """The same check with PoseNet (segmentation, spherical head, graph): its randomness (dropout,
    Poisson-disc sampling seeded from the torch RNG) must be restored too; the resumed meta, read from
    a checkpoint that holds no meshes, gets the dataset's (``DatasetMeta.with_meshes``), as a fresh one has."""
    from sphpose_cli.model.meta import DatasetMeta

    filled = []
    real = DatasetMeta.with_meshes

    def spy(self, ds):
        assert self.model_meshes is None
        out = real(self, ds)
        filled.append(sorted(self.model_meshes))
        return out

    monkeypatch.setattr(DatasetMeta, "with_meshes", spy)
    # the epochs' resume (the object phase's is test_object_phase_runs_first_and_resumes_bit_for_bit)
    kw = dict(epochs=2, overrides=["train.batch_size=4", "train.log_every=1", "train.object_steps=0"])
    run_train(_opts(toy_data, tmp_path / "straight", **kw))

    def killer(steps):
        if steps == 3:
            raise KeyboardInterrupt

    assert run_train(_opts(toy_data, tmp_path / "killed", **kw), ProgressLog(killer)).status == "interrupted"
    assert filled == []                                      # fresh runs build their meshes with the meta
    run_train(_opts(toy_data, tmp_path / "killed", resume=True, **kw))
    assert _same(_weights(tmp_path / "straight"), _weights(tmp_path / "killed"))
    assert len(filled) == 1 and filled[0]                    # the resume read every object's mesh


ZOOM = ["train.batch_size=4", "train.log_every=1", "model.crop_input=image", "model.zoom_size=16",
        "model.zoom_widths=4,4,8", "data.inplane_rot_deg=180", "train.object_steps=4", "model.max_train_instances=3",
        "train.object_seg_frames=2"]


def test_object_phase_runs_first_and_resumes_bit_for_bit(toy_data, tmp_path):
    """``train.object_steps``: the phase logs its steps, its end is checkpointed, and a run killed
    during it (nothing saved) or after it equals a straight run once resumed."""
    kw = dict(epochs=1, overrides=ZOOM)
    log = ProgressLog()
    run_train(_opts(toy_data, tmp_path / "straight", **kw), log)
    stages = [c[2] for c in log.of("start")]
    assert stages[:2] == ["crops", "objects"] and "train" in stages
    recs = read_metrics(tmp_path / "straight" / "metrics.jsonl")
    assert [r["object_step"] for r in recs if r["event"] == "object_step"] == [1, 2, 3, 4]
    assert load_checkpoint(tmp_path / "straight" / "checkpoints" / "latest.pt")["object_phase_done"]
    n_crops = log.done_per_stage()["crops"]
    for kill_at, name in ((n_crops + 2, "in_phase"), (n_crops + 4 + 1, "after_phase")):
        def killer(steps, k=kill_at):
            if steps == k:
                raise KeyboardInterrupt

        res = run_train(_opts(toy_data, tmp_path / name, **kw), ProgressLog(killer))
        assert res.status == "interrupted"
        run_train(_opts(toy_data, tmp_path / name, resume=True, **kw))
        assert _same(_weights(tmp_path / "straight"), _weights(tmp_path / name)), name


def test_object_phase_needs_zoom_crops(toy_data, tmp_path):
    with pytest.raises(SphposeError, match="train.object_steps needs model.crop_input=image"):
        run_train(_opts(toy_data, tmp_path / "r", overrides=["train.object_steps=3", "model.crop_input=features"]))
    assert not (tmp_path / "r").exists()


def test_timed_validation_marks():
    """``TimedValidation.due``: the latest mark passed, once; marks passed together validate once;
    marks at or before a resumed run's clock are not validated again."""
    from sphpose_cli.engine.distributed import DistInfo
    from sphpose_cli.engine.timed_validation import TimedValidation

    tv, info = TimedValidation((5, 15, 30, 60, 120)), DistInfo()
    assert tv.due(4.9, info) is None and tv.due(5.0, info) == 5.0 and tv.due(6.0, info) is None
    assert tv.due(31.0, info) == 30.0 and tv.marks == [60.0, 120.0]
    assert TimedValidation((5, 15, 30), start_min=15.0).marks == [30.0]


def test_val_minutes_validate_inside_the_object_phase(toy_data, tmp_path, monkeypatch):
    """``train.val_minutes``: a mark passed during the object phase validates there (an ``event:
    val`` record with its object step, epoch 0) and the learning curve holds it before the last
    epoch's validation, by training time."""
    import csv

    import sphpose_cli.engine.infer as infer

    scores = iter([{"adds_auc": 20.0, "add_s_auc": 10.0}, {"adds_auc": 60.0, "add_s_auc": 40.0}])
    dirs = []
    monkeypatch.setattr(infer, "score_predictions", lambda ds, frames, preds, out_dir: dirs.append(out_dir.name)
                        or next(scores))
    run_train(_opts(toy_data, tmp_path / "r", epochs=1, validate=True,
                    overrides=[*ZOOM, "train.val_every=0", "train.val_minutes=1e-9,1e6"]))
    recs = read_metrics(tmp_path / "r" / "metrics.jsonl")
    val = [r for r in recs if r["event"] == "val"]
    assert len(val) == 1 and val[0]["object_step"] == 1 and val[0]["epoch"] == 0 and val[0]["mark_min"] == 1e-9
    assert dirs == ["min_1e-09", "epoch_001"]
    with (tmp_path / "r" / "learning_curve.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(int(r["epoch"]), float(r["val_adds_auc"])) for r in rows] == [(0, 20.0), (1, 60.0)]
    assert float(rows[0]["train_min"]) < float(rows[1]["train_min"])


@pytest.mark.parametrize("inputs", [[], ["loss.mask_from_seg=0.5"]], ids=["cut", "from_seg"])
def test_the_mask_refiner_trains_in_both_phases(toy_data, tmp_path, inputs, monkeypatch):
    """``model.mask_refiner``: the object phase's segmentation frames and the epochs' steps both carry
    its loss, and the run's checkpoint holds its weights, moved from their start (BatchNorm's scales of 1);
    with ``loss.mask_from_seg`` both phases hand the refiner's loss the segmentation's logits."""
    from sphpose_cli.model import mask_refine
    calls = []
    real = mask_refine.seg_candidates
    monkeypatch.setattr(mask_refine, "seg_candidates", lambda lg, objs: calls.append(lg.shape) or real(lg, objs))
    kw = dict(epochs=1, overrides=ZOOM + ["model.crop_classify=true", "model.mask_refiner=true"] + inputs)
    run_train(_opts(toy_data, tmp_path / "r", **kw))
    # the object phase's steps (2 segmentation frames each here) and the epochs' (batches of 4)
    assert sorted({s[0] for s in calls}) == ([2, 4] if inputs else [])
    recs = read_metrics(tmp_path / "r" / "metrics.jsonl")
    for event in ("object_step", "step"):
        got = [r["loss_mask"] for r in recs if r["event"] == event]
        assert got and all(0 < v < 5 for v in got), event
    w = _weights(tmp_path / "r")
    bn = [v for k, v in w.items() if k.startswith("refiner.cnn.") and k.endswith(".1.weight")]   # BN scales, 1 at start
    assert bn and any(not torch.allclose(v, torch.ones_like(v)) for v in bn)
