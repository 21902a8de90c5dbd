"""Table writing: CSV columns, paper values beside ours, footers, the contradiction notes."""

from __future__ import annotations

import csv

import pytest

from sphpose_cli.experiments.ablation.suites import SUITES
from sphpose_cli.experiments.ablation.tables import (Footer, Row, mnist_trend_notes, suite_csv, suite_markdown,
                                         trend_notes, write_mnist, write_suite)

FOOT = Footer(profile="small", data="datasets/synthetic-small", dataset_name="synthetic-small",
              seed=7, epochs=15, runs_root="runs/ablations", infer_set=False)


def _rows(suite, values, n=90):
    col = suite.metrics[0].column
    return [Row(v, {col: values[v]}, n={col: n}, run_key=f"k{i}", commands=[f"sphpose train {v}"])
            for i, v in enumerate(suite.variants)]


def test_csv_has_variant_ours_then_paper():
    suite = SUITES["coarse"]
    rows = [Row("coarse", {"auc_adds": 80.123, "auc_add_or_s": None}),
            Row("refined", {"auc_adds": 90.0, "auc_add_or_s": 85.5})]
    got = list(csv.reader(suite_csv(suite, rows).splitlines()))
    assert got == [["variant", "auc_adds", "auc_add_or_s", "paper_auc_adds", "paper_auc_add_or_s"],
                   ["coarse", "80.12", "", "91.10", "79.50"],
                   ["refined", "90.00", "85.50", "96.30", "92.70"]]


def test_trend_agrees_and_contradicts():
    suite = SUITES["matching"]   # paper: bipartite 96.6 > closest 93.0
    notes, bad = trend_notes(suite, _rows(suite, {"closest": 80.0, "bipartite": 85.0}))
    assert bad == 0 and notes[0].startswith("- agrees")
    notes, bad = trend_notes(suite, _rows(suite, {"closest": 85.0, "bipartite": 80.0}, n=10000))
    assert bad == 1 and "**contradicts the paper**" in notes[0] and "within noise" not in notes[0]
    notes, bad = trend_notes(suite, _rows(suite, {"closest": 80.5, "bipartite": 80.0}, n=50))
    assert bad == 1 and "within noise" in notes[0]


def test_trend_tags_gaps_against_the_rough_and_the_paired_noise():
    suite = SUITES["matching"]   # paper: bipartite 96.6 > closest 93.0
    rows = _rows(suite, {"closest": 80.0, "bipartite": 83.0}, n=90)   # rough: 2·sqrt((83·17 + 80·20) / 90) = ±11.6
    notes, _ = trend_notes(suite, rows)
    assert notes[0].endswith("(rough noise ±11.6 — within noise)")
    paired = {("auc_adds", "bipartite", "closest"): 1.0, ("auc_adds", "closest", "bipartite"): 1.0}
    notes, _ = trend_notes(suite, rows, paired)
    assert notes[0].endswith("(rough noise ±11.6, paired ±2.0 — beyond the paired noise only)")
    assert "beyond noise)" in trend_notes(suite, _rows(suite, {"closest": 60.0, "bipartite": 83.0}))[0][0]
    assert "Rough noise: twice" in suite_markdown(suite, rows, FOOT, paired)


def test_trend_skips_small_paper_gaps_and_reports_missing():
    suite = SUITES["grid"]   # g20 94.68 vs g60 94.3: below 1 point, not an ordering claim
    vals = {"mlp": 70.0, "g10": 60.0, "g20": 80.0, "g60": 81.0, "g120": 79.0}
    notes, bad = trend_notes(suite, _rows(suite, vals))
    assert bad == 0 and len(notes) == 9
    assert not any("`g20`" in n and "`g60`" in n for n in notes)
    vals["mlp"] = None
    notes, _ = trend_notes(suite, _rows(suite, vals))
    assert sum("missing" in n for n in notes) == 4


def test_markdown_footer_and_contradiction_headline():
    suite = SUITES["depth"]
    rows = _rows(suite, {"depth": 50.0, "plane": 60.0}, n=1234)
    md = suite_markdown(suite, rows, FOOT)
    assert "Our numbers contradict the paper's trend on 1 comparison(s)" in md
    for text in ("profile `small`", "datasets/synthetic-small", "seed 7", "15 training epochs",
                 "1234", "sphpose train plane", "99.4", "90.3", "no `--set`"):
        assert text in md, text
    rows[1].error = "train exited 1"
    rows[1].values = {"acc_add_or_s_01d": None}
    assert "FAILED: train exited 1" in suite_markdown(suite, rows, FOOT)


def test_write_suite_copies_per_object_tables(tmp_path):
    suite = SUITES["matching"]
    src = tmp_path / "table_ycb.csv"
    src.write_text("object,obj_id\nALL,\n")
    out = tmp_path / "out"
    written = write_suite(out, suite, _rows(suite, {"closest": 1.0, "bipartite": 2.0}), FOOT,
                          {"closest": [src, tmp_path / "missing.csv"], "bipartite": [src]})
    assert (out / "matching.csv").is_file() and (out / "matching.md").is_file()
    assert (out / "matching" / "closest.csv").read_text() == src.read_text()
    assert len(written) == 4


def test_mnist_claims(tmp_path):
    good = {"flat": {"nr_nr": 0.97, "r_r": 0.2, "nr_r": 0.11},
            "spherical": {"nr_nr": 0.95, "r_r": 0.93, "nr_r": 0.9}}
    notes, bad = mnist_trend_notes(good)
    assert bad == 0 and any("spherical NR/NR − NR/R ≤ 0.10" in n for n in notes)
    bad_sph = {**good, "spherical": {"nr_nr": 0.95, "r_r": 0.9, "nr_r": 0.3}}
    notes, bad = mnist_trend_notes(bad_sph)
    assert bad == 1 and any("contradicts" in n and "ours 0.65" in n for n in notes)
    table = tmp_path / "table_mnist.csv"
    table.write_text("model,nr_nr,r_r,nr_r\nflat,0.97,0.20,0.11\nspherical,0.95,0.93,0.90\n")
    csv_path, md = write_mnist(tmp_path / "out", table, "sphpose mnist --profile small", "small", 3)
    assert csv_path.read_text() == table.read_text()
    text = md.read_text()
    assert "seed 3" in text and "sphpose mnist --profile small" in text and "0.97 | 0.93 | 0.90" in text


@pytest.mark.parametrize("name", list(SUITES))
def test_every_suite_renders(name):
    suite = SUITES[name]
    rows = [Row(v, {m.column: 50.0 + i for m in suite.metrics}, n={m.column: 10 for m in suite.metrics})
            for i, v in enumerate(suite.variants)]
    md = suite_markdown(suite, rows, FOOT)
    assert md.count("\n| `") >= len(suite.variants)
