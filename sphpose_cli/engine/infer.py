"""`sphpose infer`: a trained run on one camera frame or a whole BOP split.

``load_run(run_dir)`` rebuilds the network from ``config.json`` and the checkpoint (``best.pt``,
else ``latest.pt``); the run folder is all inference needs (the dataset meta — objects, model
points, keypoints — is inside the checkpoint).

One frame → ``poses.json`` (a list of {object, obj_id, R_m2c 3×3, t_m2c (3,) metres, score,
R_coarse 3×3}) and ``overlay.png``. A split → a BOP CSV (``scene_id,im_id,obj_id,score,R,t,time``;
R row-major, t in mm, time = seconds of that image, the same for all its rows).

:func:`run_infer` is what ``sphpose infer`` calls: it checks every input (mode, device, K, output
path, images) before loading the run or writing anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np
import torch

from sphpose_cli.errors import InputError, SphposeError
from sphpose_cli.utils.progress import Progress, or_null

if TYPE_CHECKING:
    from sphpose_cli.config import Config
    from sphpose_cli.engine.runconfig import Factory, PoseModel, RunMeta


@dataclass
class LoadedRun:
    """A network ready for inference: model (eval mode), cfg, meta, the checkpoint file."""

    model: PoseModel
    cfg: Config
    meta: RunMeta
    checkpoint: Path
    device: torch.device
    info: dict = field(default_factory=dict)


@dataclass
class FramePrediction:
    """Detections of one frame (split, scene_id, im_id) and its wall time, seconds."""

    frame: tuple
    detections: list
    seconds: float


def load_run(run_dir: str | Path, device: str = "cpu", factory: Factory | None = None, checkpoint: str | None = None,
             overrides: Sequence[str] = ()) -> LoadedRun:
    """Rebuild a trained network from a run folder.

    Args:
        overrides: inference-time ``key=value`` changes (``config.INFERENCE_KEYS``), applied
            after the network is built from the run's own config and weights.
    Raises:
        InputError: no run folder / config.json / checkpoint; SphposeError: unreadable checkpoint,
            or an override that is not inference-time.
    """
    from sphpose_cli.engine.checkpoint import load_checkpoint
    from sphpose_cli.engine.distributed import check_device
    from sphpose_cli.engine.runconfig import default_factory, read_run_config

    check_device(device)
    fx = factory or default_factory()
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError(run_dir, "run folder not found")
    cfg_dict, info = read_run_config(run_dir)
    run_json = run_dir / "run.json"
    if run_json.is_file():
        import json

        info.update(json.loads(run_json.read_text()))
    ck_dir = run_dir / "checkpoints"
    path = ck_dir / checkpoint if checkpoint else next(
        (p for p in (ck_dir / "best.pt", ck_dir / "latest.pt") if p.is_file()), ck_dir / "best.pt")
    ck = load_checkpoint(path)
    cfg = fx.config_from_dict(ck.get("config", cfg_dict))
    infer_cfg = None
    if overrides:
        from sphpose_cli.config import with_inference_overrides

        infer_cfg = with_inference_overrides(cfg, list(overrides))  # checked before the model is built
    meta = fx.meta_from_dict(ck["meta"])
    torch.manual_seed(0)
    model = fx.build_model(cfg, meta)
    try:
        model.load_state_dict(ck["model"])
    except RuntimeError as exc:
        raise SphposeError(f"{path}: checkpoint does not fit the network of its config "
                           f"({str(exc).splitlines()[0][:120]})") from None
    dev = torch.device(device)
    model.to(dev).eval()
    if infer_cfg is not None:
        infer_cfg.data.image_size = cfg.data.image_size
        model.cfg = cfg = infer_cfg
    return LoadedRun(model, cfg, meta, path, dev, info)


# --------------------------------------------------------------------------- frames


def predict_frames(model, dataset, device, oracle_masks: bool = False, use_depth: bool = True,
                   progress: Progress | None = None, jobs: int = 1) -> list[FramePrediction]:
    """Run ``model.predict`` on every frame of a :class:`~sphpose_cli.data.loader.PoseDataset`.

    Args:
        dataset: frames to predict (not augmented). oracle_masks: pass the GT instances so the
            network uses GT masks. use_depth: False feeds ``depth=None`` (RGB-only path).
        progress: one stage "infer" counting frames.
        jobs: > 1 on the CPU: that many worker processes of one thread each
            (``engine/frame_workers.py``; the same poses).
    Returns:
        one :class:`FramePrediction` per frame, in dataset order; ``seconds`` includes the
        network only (not the image reading; with ``jobs`` > 1, on one thread).
    """
    from sphpose_cli.engine.frame_workers import PredictedFrames, in_workers

    out = []
    model.eval()
    progress = or_null(progress)
    progress.start(len(dataset), "infer")
    frames = PredictedFrames(model, dataset, device, oracle_masks, use_depth)
    items = in_workers(frames, jobs) if jobs > 1 and device.type == "cpu" else (frames[i] for i in range(len(frames)))
    for frame, dets, seconds in items:
        out.append(FramePrediction(frame, dets, seconds))
        progress.advance(1)
    return out


def to_pose_predictions(preds: Sequence[FramePrediction]) -> list:
    """Evaluator records (:class:`sphpose_cli.eval.predictions.PosePrediction`), t in metres."""
    from sphpose_cli.eval.predictions import PosePrediction

    rows = []
    for fp in preds:
        _, scene, im = fp.frame
        for d in fp.detections:
            rows.append(PosePrediction(scene_id=int(scene), im_id=int(im), obj_id=int(d.obj_id),
                                       score=float(d.score), R_m2c=np.asarray(d.R_m2c, np.float64),
                                       t_m2c=np.asarray(d.t_m2c, np.float64), time_s=float(fp.seconds)))
    return rows


def write_predictions_csv(path: str | Path, preds: Sequence[FramePrediction]) -> int:
    """Write a BOP CSV (atomic) with the evaluator's writer; returns the number of rows."""
    from sphpose_cli.eval.predictions import write_bop_csv

    rows = to_pose_predictions(preds)
    write_bop_csv(path, rows)
    return len(rows)


def score_predictions(ds, frames, preds: Sequence[FramePrediction], out_dir: Path) -> dict:
    """Score ``preds`` on the GT of exactly ``frames`` with the evaluator's functions.

    Writes ``out_dir/{predictions.csv, errors.csv, table_ycb.csv}`` (the evaluator's formats).
    Returns:
        {"adds_auc": ALL ADD-S AUC (%), "add_s_auc": ALL ADD(-S) AUC (%), "instances": n}.
    """
    from sphpose_cli.eval.scoring import compute_errors, write_errors_csv
    from sphpose_cli.eval.tables import YCB_COLUMNS, object_specs, table_csv_text, ycb_table
    from sphpose_cli.eval.targets import Targets
    from sphpose_cli.utils.atomic import write_text

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_predictions_csv(out_dir / "predictions.csv", preds)
    rows = []
    for split in dict.fromkeys(f[0] for f in frames):
        sel = [(f[1], f[2]) for f in frames if f[0] == split]
        mine = [fp for fp in preds if fp.frame[0] == split]
        rows += compute_errors(ds, to_pose_predictions(mine), split,
                               targets=Targets(sel, None, out_dir, "frames"))
    write_errors_csv(out_dir / "errors.csv", rows)
    table = ycb_table(rows, object_specs(ds))
    write_text(out_dir / "table_ycb.csv", table_csv_text(YCB_COLUMNS, table))
    all_row = next(r for r in table if r["object"] == "ALL")
    return {"adds_auc": float(all_row["auc_adds"]), "add_s_auc": float(all_row["auc_add_or_s"]),
            "instances": int(all_row["instances"])}


# --------------------------------------------------------------------------- CLI entry points


def parse_K(text: str) -> np.ndarray:
    """``"fx,fy,cx,cy"`` (pixels) → K (3, 3) float64.

    Raises:
        SphposeError: not four numbers, a value that is not finite (nan, inf), or a focal length
            that is not positive (a degenerate camera).
    """
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) != 4:
        raise SphposeError(f"--K must be four numbers fx,fy,cx,cy (pixels), got {text!r}")
    if not all(math.isfinite(v) for v in vals):
        raise SphposeError(f"--K must hold finite numbers, got {text!r}")
    if vals[0] <= 0 or vals[1] <= 0:
        raise SphposeError(f"--K must have positive focal lengths fx, fy, got {text!r}")
    fx, fy, cx, cy = vals
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def check_frame(rgb_path: Path, wh: tuple[int, int], K: np.ndarray, expected_wh: tuple[int, int]) -> None:
    """Refuse an image whose size does not fit K's principal point or the network's input size."""
    W, H = wh
    cx, cy = K[0, 2], K[1, 2]
    if not (0.0 < cx < W and 0.0 < cy < H):
        raise InputError(rgb_path, f"image is {W}x{H} but K's principal point ({cx:g}, {cy:g}) lies outside it "
                                   "(is --K for another resolution?)")
    if (W, H) != tuple(expected_wh):
        raise InputError(rgb_path, f"image is {W}x{H} but the run's network takes {expected_wh[0]}x{expected_wh[1]} "
                                   "(resize the image and scale K, or train on this resolution)")


def read_depth_png(path: Path, depth_scale_mm: float, wh: tuple[int, int]) -> np.ndarray:
    """A 16-bit depth PNG in metres (H, W) float32; wrong type or size is an InputError."""
    from sphpose_cli.data.images import depth_to_metres, read_u16

    check_depth_scale(depth_scale_mm)
    raw = read_u16(path)
    if (raw.shape[1], raw.shape[0]) != tuple(wh):
        raise InputError(path, f"depth is {raw.shape[1]}x{raw.shape[0]}, the RGB image is {wh[0]}x{wh[1]}")
    return depth_to_metres(raw, depth_scale_mm)


def check_depth_scale(depth_scale_mm: float) -> None:
    """``--depth-scale`` (mm per raw depth unit) must be a finite number > 0."""
    if not (math.isfinite(depth_scale_mm) and depth_scale_mm > 0):
        raise SphposeError(f"--depth-scale must be a finite number > 0 (mm per depth unit), got {depth_scale_mm}")


def detections_json(dets, meta) -> list[dict]:
    """``poses.json`` entries of detections (R 3×3 nested lists, t metres)."""
    names = dict(zip(meta.obj_ids, meta.names))
    return [{"object": names.get(int(d.obj_id), str(d.obj_id)), "obj_id": int(d.obj_id),
             "R_m2c": np.asarray(d.R_m2c, float).tolist(), "t_m2c": np.asarray(d.t_m2c, float).tolist(),
             "score": float(d.score), "R_coarse": np.asarray(d.R_coarse, float).tolist()} for d in dets]


def infer_frame(run: LoadedRun, rgb_path: Path, K: np.ndarray, out_dir: Path, depth_path: Path | None = None,
                depth_scale_mm: float = 1.0, meshes: dict | None = None) -> list[dict]:
    """One frame → ``out_dir/poses.json`` and ``out_dir/overlay.png``; returns the poses.

    Args:
        K: (3, 3) pixels. depth_scale_mm: mm per raw unit of the depth PNG.
        meshes: obj_id → ``PlyData`` (metres) for the overlay; default: the meshes of the run's
            training dataset when it is still there, else the run's model points as silhouettes.
    """
    from sphpose_cli.data.images import read_rgb, write_rgb
    from sphpose_cli.engine.overlay import draw_overlay
    from sphpose_cli.utils.atomic import staged_into, write_json

    seg = getattr(run.model, "seg", None)
    if depth_path is None and getattr(getattr(seg, "cfg", None), "in_depth", False):
        raise InputError(rgb_path, "this run's segmentation reads depth (seg.in_depth): pass --depth")
    rgb = read_rgb(rgb_path)
    H, W = rgb.shape[:2]
    check_frame(rgb_path, (W, H), K, run.meta.image_size)
    depth = read_depth_png(depth_path, depth_scale_mm, (W, H)) if depth_path is not None else None
    x = torch.from_numpy(rgb.astype(np.float32).transpose(2, 0, 1) / 255.0)[None].to(run.device)
    d = torch.from_numpy(depth)[None, None].to(run.device) if depth is not None else None
    Kt = torch.from_numpy(K.astype(np.float32))[None].to(run.device)
    with torch.no_grad():
        dets = run.model.predict(x, d, Kt)[0]
    poses = detections_json(dets, run.meta)
    if meshes is None:
        meshes = run_meshes(run)
    with staged_into(out_dir) as stage:
        write_json(stage / "poses.json", poses)
        write_rgb(stage / "overlay.png", draw_overlay(rgb, dets, K, run.meta, meshes=meshes))
    return poses


def run_meshes(run: LoadedRun) -> dict | None:
    """obj_id → mesh (metres) of the run's training dataset, or None when it is gone/changed."""
    from sphpose_cli.data.bop import BopDataset

    data = run.info.get("data")
    try:
        ds = BopDataset(data) if data else None
        if ds is None or list(ds.obj_ids) != list(run.meta.obj_ids):
            return None
        return {i: ds.model(i) for i in ds.obj_ids}
    except SphposeError:
        return None


def infer_split(run: LoadedRun, data: Path, split: str, out_csv: Path, progress: Progress | None = None,
                jobs: int = 1) -> dict:
    """Predict every frame of a split into a BOP CSV (``jobs``: :func:`predict_frames`'s); returns
    {frames, rows, mean_s}. The GT instances reach the network when the run's config says
    ``model.oracle_masks`` (``--oracle-masks`` or ``--set model.oracle_masks=true``)."""
    from sphpose_cli.data.bop import BopDataset
    from sphpose_cli.data.loader import PoseDataset, split_frames
    from sphpose_cli.engine.checkpoint import check_compatible, dataset_signature

    ds = BopDataset(data)
    ck = {"dataset": {"obj_ids": list(run.meta.obj_ids), "name": run.meta.dataset_name}}
    check_compatible(ck, run.checkpoint, signature=dataset_signature(ds))
    m = run.cfg.model
    verified = m.hypotheses > 1 or m.twin_check
    if verified and m.hypothesis_twins and m.hypothesis_colour > 0 and hasattr(run.model.meta, "with_colours"):
        run.model.meta.with_colours(ds)   # a run from before the meta kept its models' colours
    if m.silhouette_raster == "mesh":
        run.model.meta.with_meshes(ds)    # the meshes come from the dataset: a checkpoint holds none
    frames = split_frames(ds, [split])
    if not frames:
        raise SphposeError(f"{ds.root}: split {split!r} holds no frames")
    dataset = PoseDataset(ds, [split], run.meta, run.cfg, train=False, frames=frames)
    use_depth = bool(getattr(run.cfg.model, "use_depth", True))
    preds = predict_frames(run.model, dataset, run.device, oracle_masks=bool(run.cfg.model.oracle_masks),
                           use_depth=use_depth, progress=progress, jobs=jobs)
    rows = write_predictions_csv(out_csv, preds)
    return {"frames": len(preds), "rows": rows, "mean_s": float(np.mean([p.seconds for p in preds]))}



@dataclass
class InferResult:
    """What :func:`run_infer` did: ``mode`` "frame" (``poses``: the poses.json entries, ``use_depth``)
    or "split" (``frames``, ``rows`` of the CSV, ``mean_s`` network seconds per frame)."""

    mode: str
    out: Path
    poses: list = field(default_factory=list)
    use_depth: bool = False
    frames: int = 0
    rows: int = 0
    mean_s: float = 0.0


def run_infer(run_dir: str | Path, out: str | Path, rgb: str | Path | None = None, K: str | np.ndarray | None = None,
              depth: str | Path | None = None, depth_scale_mm: float = 1.0, data: str | Path | None = None,
              split: str = "test", oracle_masks: bool = False, device: str = "cpu",
              overrides: Sequence[str] = (), progress: Progress | None = None, jobs: int = 1) -> InferResult:
    """``sphpose infer``: one frame (``rgb`` + ``K`` [+ ``depth``]) → ``out/{poses.json, overlay.png}``,
    or a split of ``data`` → the BOP CSV ``out``.

    Args:
        K: "fx,fy,cx,cy" or (3, 3) pixels. depth_scale_mm: mm per raw unit of the depth PNG.
        oracle_masks: use the GT masks (split mode); the same as ``--set model.oracle_masks=true``.
        overrides: inference-time ``key=value`` (``config.INFERENCE_KEYS``).
        jobs: split mode on the CPU: frames predicted in this many processes (≥ 1).
    Raises:
        SphposeError / InputError: any bad input, before the run is loaded or anything is written.
    """
    from sphpose_cli.utils.atomic import check_output_dir, check_output_file, removed_on_error

    if (rgb is None) == (data is None):
        raise SphposeError("give either --rgb IMG --K fx,fy,cx,cy (one frame) or --data DIR [--split S] (a split)")
    if rgb is not None and K is None:
        raise SphposeError("--rgb needs --K fx,fy,cx,cy (the camera intrinsics of that image, pixels)")
    check_depth_scale(depth_scale_mm)  # refused even without --depth: a bad value is a bad command
    if not isinstance(jobs, int) or jobs < 1:
        raise SphposeError(f"--jobs must be an integer >= 1, got {jobs!r}")
    overrides = [*overrides, *(["model.oracle_masks=true"] if oracle_masks else [])]
    if rgb is None:
        check_output_file(out)
        loaded = load_run(run_dir, device=device, overrides=overrides)
        with removed_on_error(Path(out).parent):  # a folder made for the CSV goes when writing fails
            res = infer_split(loaded, Path(data), split, Path(out), progress=progress, jobs=jobs)
        return InferResult("split", Path(out), frames=res["frames"], rows=res["rows"], mean_s=res["mean_s"])
    Kmat = parse_K(K) if isinstance(K, str) else np.asarray(K, np.float64)
    check_output_dir(out)
    for path, what in ((rgb, "colour image"), (depth, "depth image")):
        if path is not None and not Path(path).is_file():
            raise InputError(path, f"{what} not found" if not Path(path).exists() else f"{what} is not a file")
    loaded = load_run(run_dir, device=device, overrides=overrides)
    poses = infer_frame(loaded, Path(rgb), Kmat, Path(out), depth_path=None if depth is None else Path(depth),
                        depth_scale_mm=depth_scale_mm)
    return InferResult("frame", Path(out), poses=poses, use_depth=depth is not None)
