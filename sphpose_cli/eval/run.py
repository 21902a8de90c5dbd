"""``run_eval``: read predictions, score every GT instance, write errors, tables and plots.

Output folder (written through ``staged_into``: on any error nothing new appears)::

    OUT_DIR/errors.csv            one row per GT instance (the tables are computed from it)
    OUT_DIR/table_<ycb|linemod>.csv/.md/.tex
    OUT_DIR/plots/*.png           per-object accuracy-threshold curves, ALL.png
    OUT_DIR/summary.json          what was scored, counts, the ALL and MEAN rows
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Sequence

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.errors import InputError, SphposeError
from sphpose_cli.eval import report
from sphpose_cli.eval.frames import to_dataset_frame
from sphpose_cli.eval.matfiles import read_densefusion_folder, read_posecnn_folder
from sphpose_cli.eval.predictions import PosePrediction, read_bop_csv
from sphpose_cli.eval.scoring import compute_errors, errors_csv_text, read_errors_csv
from sphpose_cli.eval.tables import make_table, object_specs, table_csv_text
from sphpose_cli.eval.targets import Targets, load_targets
from sphpose_cli.utils.atomic import check_output_dir
from sphpose_cli.utils.progress import Progress

FORMATS = ("bop", "posecnn", "densefusion", "errors")
TABLES = ("ycb", "linemod")


def keyframe_list(ds: BopDataset, targets: Targets | None, frames_in_split: set) -> list[tuple[int, int]]:
    """The frame order of PoseCNN/DenseFusion folders: a keyframe targets file, else the manifest's."""
    if targets is not None and targets.kind == "keyframe":
        return list(targets.frames)
    lists = ds.manifest.frame_lists if ds.manifest else {}
    if "keyframe" not in lists:
        raise InputError(ds.root, "result folders are indexed by the keyframe list, but the dataset manifest "
                                  "has no frame_lists.keyframe; pass --targets keyframe.txt")
    frames = []
    for k, f in enumerate(lists["keyframe"]):
        try:
            fr = (int(f[0]), int(f[1]))
        except (TypeError, ValueError, IndexError):
            raise InputError(ds.root / "dataset.json", f"frame_lists.keyframe[{k}] is not [scene_id, im_id]") from None
        if fr not in frames_in_split:
            raise InputError(ds.root / "dataset.json",
                             f"frame_lists.keyframe[{k}] = scene {fr[0]} image {fr[1]} is not in the split")
        frames.append(fr)
    return frames


def load_predictions(ds: BopDataset, predictions, fmt: str, split: str, targets: Targets | None,
                     rois: str | Path | None, icp: bool, frames_in_split: set) -> tuple[list[PosePrediction], dict]:
    """Predictions (metres) and reader stats for any supported format."""
    if not isinstance(predictions, (str, Path)):
        preds = list(predictions)
        return preds, {"rows": len(preds), "failed_rows": 0}
    if fmt == "bop":
        evaluated = set(targets.frames) if targets is not None else frames_in_split
        st: dict = {}
        preds = read_bop_csv(predictions, ds.obj_ids, evaluated, stats=st)
        return preds, {"rows": st["rows"], "failed_rows": 0, "ignored_rows": st["ignored_rows"],
                       "ignored_example": st["ignored_example"]}
    frames = keyframe_list(ds, targets, frames_in_split)
    if fmt == "posecnn":
        preds, stats = read_posecnn_folder(predictions, ds.obj_ids, frames, icp=icp)
    elif rois is None:
        raise SphposeError("--format densefusion needs --rois, the PoseCNN results folder whose rois give each row its class")
    else:
        preds, stats = read_densefusion_folder(predictions, rois, ds.obj_ids, frames)
    preds, stats["frame_conversion"] = to_dataset_frame(ds, preds, fmt)
    return preds, stats


def check_gt_objects(ds: BopDataset, split: str, frames) -> None:
    """Every GT object of the scored frames has a ``models_info.json`` entry (else a dataset error)."""
    info = ds.models_dir / "models_info.json"
    for scene, im in frames:
        for g in ds.scene_gt(split, scene).get(im, []):
            if g.obj_id not in ds.objects:
                raise InputError(info, f"has no entry for obj_id {g.obj_id}, which "
                                       f"{ds.scene_dir(split, scene) / 'scene_gt.json'} uses (image {im})")


def warnings_of(stats: dict, found: int, instances: int) -> list[str]:
    """What the user should know about a scoring that still succeeded."""
    out = []
    if stats.get("ignored_rows"):
        s, i = stats["ignored_example"]
        out.append(f"{stats['ignored_rows']} of {stats['rows']} prediction rows are for images outside the "
                   f"evaluated targets and were ignored (e.g. scene {s} image {i})")
    if found == 0:
        out.append(f"no prediction matched any of the {instances} ground-truth instances: "
                   "every one counts as missed")
    return out


def run_eval(data: str | Path | BopDataset, predictions: str | Path | Sequence[PosePrediction], fmt: str = "bop",
             split: str = "test", targets: str | Path | None = None, table: str = "ycb",
             out_dir: str | Path = "eval_out", name: str | None = None, rois: str | Path | None = None,
             icp: bool = False, plots: bool = True, progress: Progress | None = None) -> dict:
    """Score predictions on a BOP dataset split and write the evaluation folder.

    Args:
        data: dataset folder (or an open :class:`BopDataset`).
        predictions: BOP CSV path (``fmt="bop"``), PoseCNN/DenseFusion folder, an earlier
            ``errors.csv`` (``fmt="errors"``: re-table without re-scoring), or a list of
            :class:`PosePrediction` (metres).
        fmt: one of :data:`FORMATS`.
        split: BOP split folder of the ground truth.
        targets: ``test_targets_bop19.json`` or ``keyframe.txt`` restricting what is scored.
        table: "ycb" (VOCap AUC, 0.1 m) or "linemod" (accuracy < 0.1·diameter).
        out_dir: output folder (created; existing unrelated files are kept).
        name: label of this run in tables and plots (default: the predictions' file name).
        rois: PoseCNN results folder giving the classes of DenseFusion rows.
        icp: PoseCNN: read ``poses_icp`` instead of ``poses``.
        plots: write the PNG curves.
        progress: :class:`~sphpose_cli.utils.progress.Progress` of the scoring (stage ``score``).
    Returns:
        the summary dict (also written as ``summary.json``).
    """
    t0 = time.perf_counter()
    if fmt not in FORMATS:
        raise SphposeError(f"unknown --format {fmt!r} (one of {', '.join(FORMATS)})")
    if table not in TABLES:
        raise SphposeError(f"unknown --table {table!r} (one of {', '.join(TABLES)})")
    check_output_dir(out_dir)            # an --out that is (or lies below) a file: refused before scoring
    ds = data if isinstance(data, BopDataset) else BopDataset(data)
    frames_in_split = set(ds.frames(split))
    tg = load_targets(targets, frames_in_split, ds.obj_ids) if targets is not None else None
    check_gt_objects(ds, split, tg.frames if tg is not None else sorted(frames_in_split))
    stats: dict = {}
    if fmt == "errors" and isinstance(predictions, (str, Path)):
        rows = read_errors_csv(predictions, ds.obj_ids)
    else:
        preds, stats = load_predictions(ds, predictions, fmt, split, tg, rois, icp, frames_in_split)
        rows = compute_errors(ds, preds, split, tg, progress=progress)
    label = name or (Path(predictions).stem if isinstance(predictions, (str, Path)) else "sphpose")
    objects = object_specs(ds)
    t_score = time.perf_counter() - t0
    with report_stage(out_dir) as stage:
        (stage / "errors.csv").write_text(errors_csv_text(rows), encoding="utf-8")
        rows = read_errors_csv(stage / "errors.csv")         # tables come from the file
        columns, trows = make_table(table, rows, objects)
        title = f"{ds.manifest.name if ds.manifest and ds.manifest.name else ds.root.name}: {label} ({split}, {len(rows)} instances)"
        (stage / f"table_{table}.csv").write_text(table_csv_text(columns, trows), encoding="utf-8")
        (stage / f"table_{table}.md").write_text(report.markdown(table, trows, objects, label, title), encoding="utf-8")
        (stage / f"table_{table}.tex").write_text(report.latex(table, trows, objects, label, title), encoding="utf-8")
        files = ["errors.csv", f"table_{table}.csv", f"table_{table}.md", f"table_{table}.tex"]
        if plots:
            from sphpose_cli.eval.plots import plot_curves

            files += [f"plots/{p.name}" for p in plot_curves(rows, objects, stage / "plots", label)]
        summary = {
            "name": label, "data": str(ds.root), "split": split, "format": fmt, "table": table,
            "targets": str(targets) if targets is not None else None,
            "instances": len(rows), "found": sum(r.found for r in rows),
            "missing": sum(not r.found for r in rows), **{k: v for k, v in stats.items() if k != "files"},
            "warnings": warnings_of(stats, sum(r.found for r in rows), len(rows)),
            "columns": list(columns), "rows": [_jsonable(r) for r in trows],
            "ALL": _jsonable(trows[-2]), "MEAN": _jsonable(trows[-1]),
            "score_seconds": round(t_score, 3), "files": files + ["summary.json"],
        }
        (stage / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    summary["out_dir"] = str(Path(out_dir))
    summary["seconds"] = round(time.perf_counter() - t0, 3)
    return summary


def report_stage(out_dir: str | Path):
    """The staging context for the output folder (``utils.atomic.staged_into``)."""
    from sphpose_cli.utils.atomic import staged_into

    return staged_into(out_dir)


def _jsonable(row: dict) -> dict:
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}
