"""`sphpose eval` (issue #2): score any method's poses with one evaluator.

Imports of the evaluator happen inside the command (it never imports torch).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from sphpose_cli.cli.common import DataOpt, OutOpt, RichProgress, command, console, err_console
from sphpose_cli.cli.main import app


@command(app, "eval")
def eval_cmd(
    data: DataOpt,
    predictions: Annotated[Path, typer.Option("--predictions", help="BOP results CSV, a PoseCNN/DenseFusion "
                                              ".mat folder, or an errors.csv.")],
    table: Annotated[str, typer.Option("--table", help="ycb (VOCap AUC, 0.1 m) | linemod (accuracy < 0.1 x "
                                       "diameter).")],
    out: OutOpt,
    fmt: Annotated[str, typer.Option("--format", help="bop | posecnn | densefusion | errors (re-table an "
                                     "errors.csv).")] = "bop",
    rois: Annotated[Optional[Path], typer.Option("--rois", help="DenseFusion: the PoseCNN results folder "
                                                 "(rois = classes).")] = None,
    posecnn_icp: Annotated[bool, typer.Option("--posecnn-icp", help="PoseCNN: score poses_icp instead of "
                                              "poses.")] = False,
    split: Annotated[str, typer.Option("--split", help="BOP split folder of the ground truth.")] = "test",
    targets: Annotated[Optional[Path], typer.Option("--targets", help="test_targets_bop19.json or "
                                                    "keyframe.txt: score only these.")] = None,
    name: Annotated[Optional[str], typer.Option("--name", help="Label of this run in tables and plots.")] = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Write the accuracy-threshold PNGs.")] = True,
) -> None:
    """Score pose predictions: ADD, ADD-S, the YCB-Video AUC table or the LINEMOD 0.1d table.
    --out is the output folder (errors.csv, table_*.csv/.md/.tex, plots/, summary.json)."""
    from sphpose_cli.eval.run import run_eval

    with RichProgress(unit="instances", transient=True) as progress:
        summary = run_eval(data, predictions, fmt=fmt, split=split, targets=targets, table=table, out_dir=out,
                           name=name, rois=rois, icp=posecnn_icp, plots=plots, progress=progress)
    print_summary(summary)


def print_summary(summary: dict) -> None:
    """The table of this run on the terminal (rich)."""
    from rich.table import Table

    cols = summary["columns"]
    t = Table(title=f"{summary['name']}: {summary['table']} table, {summary['split']} "
                    f"({summary['found']}/{summary['instances']} instances found)")
    heads = {"auc_adds": "ADD-S AUC", "auc_add": "ADD AUC", "auc_add_or_s": "ADD(-S) AUC",
             "acc_adds_2cm": "ADD-S<2cm", "acc_add_01d": "ADD<0.1d", "acc_adds_01d": "ADD-S<0.1d",
             "acc_add_or_s_01d": "ADD(-S)<0.1d"}
    t.add_column("object")
    t.add_column("n", justify="right")
    for c in cols[4:]:
        t.add_column(heads.get(c, c), justify="right")
    for r in summary["rows"]:
        label = str(r["object"]) + ("*" if r["symmetric"] is True else "")
        vals = ["–" if r[c] is None or (isinstance(r[c], float) and math.isnan(r[c])) else f"{r[c]:.1f}"
                for c in cols[4:]]
        t.add_row(label, str(r["instances"]), *vals, end_section=r["object"] in ("MEAN",))
    console.print(t)
    for w in summary.get("warnings", []):
        err_console.print(f"sphpose: warning: {w}", markup=False)
    console.print(f"* symmetric (ADD-S in ADD(-S)); ALL = pooled curve, MEAN = mean of objects. "
                  f"Wrote {summary['out_dir']}/ ({', '.join(f for f in summary['files'] if not f.startswith('plots/'))}"
                  f"{', plots/' if any(f.startswith('plots/') for f in summary['files']) else ''}).",
                  highlight=False)
