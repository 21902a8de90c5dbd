"""`sphpose mnist` end to end at a tiny setting, and its one-line errors."""

from __future__ import annotations

import csv
import struct

from typer.testing import CliRunner

from sphpose_cli.cli.main import app


def test_mnist_cli_tiny_writes_both_tables(tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["mnist", "--profile", "mini", "--seed", "1", "--out", str(out),
                                   "--epochs", "1", "--limit", "40", "--lmax", "2"])
    assert res.exit_code == 0, res.output
    rows = list(csv.reader((out / "table_mnist.csv").open()))
    assert rows[0] == ["model", "nr_nr", "r_r", "nr_r"]
    assert [r[0] for r in rows[1:]] == ["flat", "spherical"]
    assert all(0.0 <= float(v) <= 1.0 for r in rows[1:] for v in r[1:])
    md = (out / "table_mnist.md").read_text()
    assert "0.97" in md and "0.90" in md and "seed 1" in md and "mini" in md


def test_mnist_cli_bad_idx_is_one_line_exit_2(tmp_path):
    data = tmp_path / "mnist"
    data.mkdir()
    for name in ("train-images-idx3-ubyte", "train-labels-idx1-ubyte", "t10k-images-idx3-ubyte",
                 "t10k-labels-idx1-ubyte"):
        (data / name).write_bytes(struct.pack(">III", 0x0999, 1, 1) + b"\x00")
    res = CliRunner().invoke(app, ["mnist", "--data", str(data), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "magic" in res.output and len(res.output.strip().splitlines()) == 1


def test_mnist_cli_missing_folder_exit_2(tmp_path):
    res = CliRunner().invoke(app, ["mnist", "--data", str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "not found" in res.output


def test_run_mnist_is_deterministic_for_a_seed(tmp_path):
    from sphpose_cli.experiments.mnist.config import MnistConfig
    from sphpose_cli.experiments.mnist.run import run_mnist

    cfg = MnistConfig.for_profile("mini", sphere_epochs=1, flat_epochs=1, n_train=30, n_test=20, lmax=2, seed=3)
    a = run_mnist(tmp_path / "a", cfg)
    b = run_mnist(tmp_path / "b", cfg)
    assert a == b
    assert (tmp_path / "a" / "table_mnist.csv").read_text() == (tmp_path / "b" / "table_mnist.csv").read_text()
