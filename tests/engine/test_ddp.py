"""DDP on CPU (gloo, 2 processes): rank-0-only writing, world_size recorded, ranks in lockstep."""

from __future__ import annotations

import json
import os
import socket

import pytest
import torch
import torch.multiprocessing as mp

from sphpose_cli.engine.checkpoint import load_checkpoint
from sphpose_cli.engine.logging import read_metrics


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker(rank: int, world: int, port: int, data: str, out: str, stop: int | None) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank), OMP_NUM_THREADS="1")
    torch.set_num_threads(1)
    from sphpose_cli.engine.train import TrainOptions, run_train
    from tests.engine.conftest import toy_factory

    opts = TrainOptions(data=data, out=out, profile="mini", epochs=2, seed=1, workers=0, validate=True,
                        overrides=["train.batch_size=2", "train.log_every=1"], stop_after_steps=stop,
                        resume=stop is None and os.path.exists(os.path.join(out, "checkpoints")))
    res = run_train(opts, None, toy_factory())
    with open(os.path.join(out, f"rank{rank}.json"), "w") as f:  # test-only marker, per rank
        json.dump({"status": res.status, "step": res.global_step}, f)


def _launch(data, out, stop=None):
    mp.start_processes(_worker, args=(2, _free_port(), str(data), str(out), stop), nprocs=2, join=True,
                       start_method="spawn")


def test_ddp_gloo_two_processes(toy_data, tmp_path):

    out = tmp_path / "ddp"
    _launch(toy_data, out, stop=2)
    marks = [json.loads((out / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert marks == [{"status": "stopped", "step": 2}] * 2  # both ranks stopped at the same step
    _launch(toy_data, out)
    marks = [json.loads((out / f"rank{r}.json").read_text()) for r in (0, 1)]
    # 8 training frames over 2 ranks = 4 per rank, batch 2 → 2 steps per epoch, 2 epochs
    assert marks == [{"status": "finished", "step": 4}] * 2
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["world_size"] == 2
    recs = read_metrics(out / "metrics.jsonl")
    assert recs and all(r["world_size"] == 2 for r in recs)
    assert [r["global_step"] for r in recs if r["event"] == "step"] == [1, 2, 3, 4]  # once, by rank 0
    ck = load_checkpoint(out / "checkpoints" / "latest.pt")
    assert ck["world_size"] == 2 and len(ck["rng"]) == 2 and ck["global_step"] == 4
    assert not any(p.name.startswith(".") for p in (out / "checkpoints").iterdir())  # no stray temp files
    assert sorted(p.name for p in out.iterdir() if p.is_file()) == [
        "config.json", "learning_curve.csv", "learning_curve.png", "loss_curve.png", "metrics.jsonl", "rank0.json",
        "rank1.json", "run.json"]
