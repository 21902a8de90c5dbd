"""Score a trained run on held-out renders: independent test scenes of the same synthetic objects.

The mini test split is 50 frames (200 instances), and a comparison of two trainings moves by ±3 ALL
ADD-S from one such split to another (session 20: the profile's three seeds scored 80.2 / 75.6 / 76.5 on
it and 78.7 / 79.1 / 77.0 pooled over three other renders' test splits). Choices about training are decided here instead, on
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
import math
import subprocess
import sys
from pathlib import Path

from sphpose_cli.engine.runconfig import read_run_config
from sphpose_cli.eval.scoring import read_errors_csv
from sphpose_cli.eval.tables import ObjectSpec, ycb_table

ROOT = Path(__file__).resolve().parents[1]
SPHPOSE = [sys.executable, "-m", "sphpose_cli"]


def read_split(folder: Path) -> tuple[list, list]:
    """A scored split: its ``errors.csv`` (the evaluator's reader) and its objects, with their ADD(-S)
    symmetry, from the ``table_ycb.csv`` beside it: (ErrorRow list, ObjectSpec list)."""
    rows = read_errors_csv(folder / "errors.csv")
    objects = [ObjectSpec(int(r["obj_id"]), r["object"], r["symmetric"] == "1", math.nan)
               for r in csv.DictReader(open(folder / "table_ycb.csv")) if r["obj_id"]]
    return rows, objects


def split_scores(rows: list, objects: list) -> dict[str, float]:
    """The evaluator's YCB table over ``rows`` (``eval.tables.ycb_table``), cut to what decides: the
    instances, ALL ADD-S and ADD(-S) AUC (percent) and ADD(-S) AUC per object name (NaN: no instance)."""
    table = {r["object"]: r for r in ycb_table(rows, objects)}
    out = {"instances": table["ALL"]["instances"], "adds": table["ALL"]["auc_adds"],
           "add_s": table["ALL"]["auc_add_or_s"]}
    out.update({o.name: table[o.name]["auc_add_or_s"] for o in objects})
    return out


def with_test_split(test_table: Path, held: Path, seeds=(7, 8, 9)) -> dict[str, float]:
    """A run's test split beside its held-out splits, as the trial tables report them.

    Args:
        test_table: the test split's ``table_ycb.csv`` (its ``ALL`` row is read).
        held: the folder holding one scored split per seed (``s7/``, ...; :func:`read_split`).
    Returns: ``test_n``, ``test_adds``, ``test_add_s``; the pooled held-out ``heldout_n``,
        ``heldout_adds``, ``heldout_add_s``; and over all of them ``all_n``, ``all_adds``, ``all_add_s``
        (percent). VOCap is an instance mean up to one term (the m-th distance / (0.1 n)), so the
        test split's and the held-out AUC are weighted by their instances.
    """
    row = next(r for r in csv.DictReader(open(test_table)) if r["object"] == "ALL")
    tn, ta, tas = int(row["instances"]), float(row["auc_adds"]), float(row["auc_add_or_s"])
    rows, objects = [], []
    for seed in seeds:
        r, objects = read_split(Path(held) / f"s{seed}")
        rows += r
    h = split_scores(rows, objects)
    n = tn + h["instances"]
    return {"test_n": tn, "test_adds": ta, "test_add_s": tas, "heldout_n": h["instances"], "heldout_adds": h["adds"],
            "heldout_add_s": h["add_s"], "all_n": n, "all_adds": (ta * tn + h["adds"] * h["instances"]) / n,
            "all_add_s": (tas * tn + h["add_s"] * h["instances"]) / n}


TRIAL_KEYS = ("test_adds", "test_add_s", "heldout_adds", "heldout_add_s", "all_n", "all_adds", "all_add_s")


def write_trials(runs, stream=None) -> None:
    """The trial table of ``runs`` as CSV on ``stream`` (stdout): a row per run whose held-out splits are
    scored, with its last validation (``train_min``, ALL ADD-S / ADD(-S) AUC, median ``R_coarse`` error).

    Args:
        runs: tuples ``(run, seed, object_steps, variant, test_table, held_folder, learning_curve)`` (paths
            as :func:`with_test_split` takes them; a missing learning curve leaves its cells empty).
    """
    out = csv.writer(stream or sys.stdout)
    out.writerow(["run", "seed", "object_steps", "variant", "train_min", "val_adds", "val_add_s",
                  "val_rot_coarse_deg", *TRIAL_KEYS])
    for run, seed, steps, variant, test, held, curve in runs:
        if not (Path(held) / "s9" / "errors.csv").exists():
            continue
        w = with_test_split(Path(test), Path(held))
        v = {}
        if Path(curve).exists():
            with open(curve, newline="") as f:
                v = list(csv.DictReader(f))[-1]
        val = [f"{float(v[k]):.2f}" if k in v else "" for k in ("train_min", "val_adds_auc", "val_add_s_auc",
                                                                "rot_coarse_med_deg")]
        out.writerow([run, seed, steps, variant, *val] + [w[k] if k.endswith("_n") else f"{w[k]:.2f}"
                                                          for k in TRIAL_KEYS])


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
    # the training's profile (a render's name may carry more: synthetic-mini-x4)
    profile = read_run_config(run)[0].get("profile") or name.split("-", 1)[1]
    tag = o["tag"] or ("_".join(s.replace("=", "-") for s in o["set"]) or "default")
    out = run / "heldout" / tag
    sets = [a for s in o["set"] for a in ("--set", s)]
    table_rows, pooled = [], []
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
        rows, objects = read_split(dst)
        pooled += rows
        table_rows.append((f"s{seed}", split_scores(rows, objects)))
    table_rows.append(("pooled", split_scores(pooled, objects)))
    cols = ["split", "instances", "adds", "add_s"] + [o.name for o in objects]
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
