"""Score a trained run on held-out renders: independent test scenes of the same synthetic objects.

The mini test split is 50 frames (200 instances), and one training's table moves by ±2 ALL ADD-S
between test splits (session 20: three trainings scored 80.2 / 75.6 / 76.5 on it and 79.0 / 79.4 /
77.3 on three other renders' test splits). Choices about training are decided here instead, on
``sphpose prepare synthetic --profile P --seed S`` for seeds the training never saw (the same
meshes and textures, other scenes); the committed test split stays the report's.

    .venv/bin/python scripts/heldout.py --run RUN [--seeds 7,8,9] [--jobs 2] [--tag NAME] [--set key=value ...]

For each seed: renders ``datasets/synthetic-<profile>-s<S>`` if it is missing, runs ``sphpose infer
--split test`` (``--set`` passed on) and ``sphpose eval --table ycb`` into
``RUN/heldout/<tag>/s<S>/`` (skipped when its table is there), then pools every instance of the
splits: ``RUN/heldout/<tag>/heldout.csv`` (one row per split and a ``pooled`` row: instances, ALL
ADD-S and ADD(-S) AUC, then ADD(-S) AUC per object), printed as a table.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from sphpose_cli.eval.metrics import vocap_auc_fraction

ROOT = Path(__file__).resolve().parents[1]
SPHPOSE = [sys.executable, "-m", "sphpose_cli"]


def read_errors(folder: Path) -> tuple[list[dict], dict[str, bool]]:
    """Per-instance rows of ``errors.csv`` and the symmetric flag per object from ``table_ycb.csv``."""
    rows = list(csv.DictReader(open(folder / "errors.csv")))
    sym = {r["object"]: r["symmetric"] == "1" for r in csv.DictReader(open(folder / "table_ycb.csv"))
           if r["obj_id"]}
    return rows, sym


def pooled_scores(rows: list[dict], sym: dict[str, bool], objects: list[str]) -> dict[str, float]:
    """ALL ADD-S / ADD(-S) AUC (percent) over ``rows``, and ADD(-S) AUC per object.

    Args:
        rows: ``errors.csv`` rows (``add_m``, ``adds_m`` metres; empty or ``nan`` / ``inf`` = not found).
        sym: object name -> symmetric (ADD-S stands for ADD(-S)).
    """
    def dist(r: dict, key: str) -> float:
        try:
            return float(r[key])
        except ValueError:
            return np.inf

    adds = np.array([dist(r, "adds_m") for r in rows])
    add_s = np.array([dist(r, "adds_m" if sym[r["object"]] else "add_m") for r in rows])
    out = {"instances": len(rows), "adds": 100 * vocap_auc_fraction(adds), "add_s": 100 * vocap_auc_fraction(add_s)}
    for name in objects:
        pick = np.array([r["object"] == name for r in rows], dtype=bool)
        out[name] = 100 * vocap_auc_fraction(add_s[pick]) if pick.any() else float("nan")
    return out


def _fail(msg: str) -> None:
    """One line on stderr, exit code 2 (bad input)."""
    print(f"heldout: {msg}", file=sys.stderr)
    sys.exit(2)


def _args(argv: list[str]) -> dict:
    opts = {"run": None, "seeds": "7,8,9", "jobs": "2", "tag": None, "set": []}
    it = iter(argv)
    for a in it:
        key = a.lstrip("-")
        if key not in opts:
            _fail(f"unknown option {a!r} (--run, --seeds, --jobs, --tag, --set)")
        val = next(it, None)
        if val is None:
            _fail(f"{a} needs a value")
        opts[key] = opts[key] + [val] if key == "set" else val
    if not opts["run"]:
        _fail("--run RUN is required")
    return opts


def main(argv: list[str]) -> None:
    from rich.console import Console
    from rich.table import Table

    o = _args(argv)
    run = Path(o["run"])
    if not (run / "run.json").is_file():
        _fail(f"{run}/run.json: not found (not a training run folder)")
    meta = json.loads((run / "run.json").read_text())
    name = meta["dataset"]["name"]
    if not name.startswith("synthetic-"):
        _fail(f"{run}/run.json: trained on {name!r}, not a synthetic render")
    profile, objects = name.split("-", 1)[1], meta["dataset"]["names"]
    tag = o["tag"] or ("_".join(s.replace("=", "-") for s in o["set"]) or "default")
    out = run / "heldout" / tag
    sets = [a for s in o["set"] for a in ("--set", s)]
    table_rows, pooled, sym_all = [], [], {}
    for seed in o["seeds"].split(","):
        data = ROOT / "datasets" / f"synthetic-{profile}-s{seed}"
        if not (data / "test").is_dir():
            subprocess.run(SPHPOSE + ["prepare", "synthetic", "--profile", profile, "--seed", seed, "--out", str(data)],
                           check=True)
        dst = out / f"s{seed}"
        if not (dst / "errors.csv").exists():
            dst.mkdir(parents=True, exist_ok=True)
            preds = dst / "predictions.csv"
            subprocess.run(SPHPOSE + ["infer", "--run", str(run), "--data", str(data), "--split", "test", "--out",
                                      str(preds), "--jobs", o["jobs"]] + sets, check=True)
            subprocess.run(SPHPOSE + ["eval", "--data", str(data), "--predictions", str(preds), "--split", "test",
                                      "--table", "ycb", "--out", str(dst)], check=True, stdout=subprocess.DEVNULL)
        rows, sym = read_errors(dst)
        sym_all.update(sym)
        pooled += rows
        table_rows.append((f"s{seed}", pooled_scores(rows, sym, objects)))
    table_rows.append(("pooled", pooled_scores(pooled, sym_all, objects)))
    cols = ["split", "instances", "adds", "add_s"] + objects
    tmp = out / "heldout.csv.tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for split, s in table_rows:
            w.writerow([split, s["instances"]] + [f"{s[c]:.2f}" for c in cols[2:]])
    tmp.replace(out / "heldout.csv")
    t = Table(title=f"{run} on held-out renders ({tag}): ALL ADD-S / ADD(-S) AUC, ADD(-S) AUC per object")
    for c in cols:
        t.add_column(c, justify="left" if c == "split" else "right")
    for split, s in table_rows:
        t.add_row(split, str(s["instances"]), *[f"{s[c]:.1f}" for c in cols[2:]])
    Console().print(t)
    print(out / "heldout.csv")


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except subprocess.CalledProcessError as e:  # the sphpose command printed its own reason
        _fail(f"{' '.join(map(str, e.cmd[1:4]))} ... failed (exit {e.returncode})")
