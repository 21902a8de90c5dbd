"""`sphpose ablate` command line and docs/ablations.md staying in sync with the suite table."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from sphpose_cli.experiments.ablation.suites import VARIANTS, variant_overrides
from sphpose_cli.cli.main import app

DOCS = Path(__file__).resolve().parents[3] / "docs" / "ablations.md"


def test_unknown_suite_is_one_line_exit_2(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["ablate", "--suite", "gird", "--profile", "mini"])
    assert res.exit_code == 2
    assert "unknown suite 'gird'" in res.output and "Traceback" not in res.output


def test_missing_data_folder_is_one_line(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["ablate", "--suite", "matching", "--profile", "mini",
                                   "--data", str(tmp_path / "nope")])
    assert res.exit_code == 2 and "dataset folder not found" in res.output


def test_docs_list_every_variant_and_override():
    text = DOCS.read_text()
    for name in VARIANTS:
        train, infer = variant_overrides(name)
        row = next((line for line in text.splitlines() if f"| `{name}` |" in line), None)
        assert row is not None, name
        for o in train + infer:
            assert o in row, (name, o)
        if not train and not infer:
            assert "(base)" in row, name


def test_bad_launcher_and_status_without_data_are_one_line(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["ablate", "--suite", "matching", "--profile", "mini", "--launcher", "pbs"])
    assert res.exit_code == 2 and "--launcher must be one of local, slurm" in res.output
    res = CliRunner().invoke(app, ["ablate", "--suite", "matching", "--profile", "mini", "--status"])
    assert res.exit_code == 2 and "synthetic-mini: dataset folder not found" in res.output
    assert not (tmp_path / "datasets").exists()          # --status never renders
    res = CliRunner().invoke(app, ["ablate", "--suite", "mnist", "--launcher", "slurm", "--time", "soon",
                                   "--dry-run"])
    assert res.exit_code == 2 and "--time" in res.output and "Traceback" not in res.output


@pytest.mark.parametrize("flag", ["--out", "--runs"])
def test_out_or_runs_that_is_a_file_ends_before_any_work(tmp_path, monkeypatch, flag):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "taken").write_text("x\n")
    res = CliRunner().invoke(app, ["ablate", "--suite", "mnist", "--profile", "mini", flag, "taken"])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and f"taken: {flag} must be a folder, but this is an existing file" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]      # nothing trained, nothing written
