"""A run folder is data, not code: checkpoints load with ``weights_only=True`` (issue 15)."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch

from sphpose_cli.engine.checkpoint import (CKPT_FORMAT, load_checkpoint, rng_state, save_checkpoint,
                                           set_rng_state)
from sphpose_cli.errors import InputError


class _Payload:
    """Pickles as a call that writes a marker file: the attack a shared ``best.pt`` could carry."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_rng_states_round_trip_exactly(tmp_path):
    torch.manual_seed(3); np.random.seed(4); random.seed(5)
    np.random.normal()  # a cached Gaussian in numpy's state
    st = rng_state()
    save_checkpoint(tmp_path / "c.pt", {"model": {"w": torch.ones(2)}, "rng": [st], "config": {"a": [1, 2.5]},
                                        "meta": {"x": [0.1, float("inf")]}, "dataset": {"root": "r"}})
    want = (torch.rand(3), np.random.normal(size=3), random.random())
    torch.manual_seed(0); np.random.seed(0); random.seed(0)
    ck = load_checkpoint(tmp_path / "c.pt")
    set_rng_state(ck["rng"][0])
    got = (torch.rand(3), np.random.normal(size=3), random.random())
    assert torch.equal(want[0], got[0]) and np.array_equal(want[1], got[1]) and want[2] == got[2]
    assert ck["config"] == {"a": [1, 2.5]} and ck["meta"]["x"][1] == float("inf")


def test_stored_file_needs_nothing_but_plain_data(tmp_path):
    save_checkpoint(tmp_path / "c.pt", {"model": {}, "rng": [rng_state()], "config": {}})
    raw = torch.load(tmp_path / "c.pt", weights_only=True)  # raises if anything else was stored
    assert raw["format"] == CKPT_FORMAT and isinstance(raw["config"], str)


def test_payload_checkpoint_is_refused_and_does_not_run(tmp_path):
    marker = tmp_path / "payload_ran"
    path = tmp_path / "run" / "checkpoints" / "best.pt"
    path.parent.mkdir(parents=True)
    torch.save({"format": CKPT_FORMAT, "model": {}, "x": _Payload(marker)}, path)
    with pytest.raises(InputError, match="refused"):
        load_checkpoint(path)
    assert not marker.exists()


def test_payload_checkpoint_refused_by_infer_in_one_line(tmp_path):
    from typer.testing import CliRunner

    from sphpose_cli.cli.main import app

    marker = tmp_path / "payload_ran"
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.json").write_text("{}")
    torch.save({"format": CKPT_FORMAT, "model": {}, "x": _Payload(marker)}, run / "checkpoints" / "best.pt")
    res = CliRunner().invoke(app, ["infer", "--run", str(run), "--data", str(tmp_path), "--out", str(tmp_path / "o.csv")])
    assert res.exit_code == 2, res.output
    assert not marker.exists()
    assert "refused" in res.output and "Traceback" not in res.output
