"""`sphpose infer` (issue #7): one camera frame → poses.json + overlay.png, or a split → BOP CSV."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from sphpose_cli.cli.common import DataOpt, DeviceOpt, OutOpt, RichProgress, SetOpt, command, console
from sphpose_cli.cli.main import app


@command(app, "infer")
def infer_cmd(
    run: Annotated[Path, typer.Option("--run", help="Run folder written by `sphpose train`.")],
    out: OutOpt,
    rgb: Annotated[Optional[Path], typer.Option("--rgb", help="One colour image (PNG/JPEG).")] = None,
    depth: Annotated[Optional[Path], typer.Option("--depth", help="Its 16-bit depth PNG (omit: RGB-only "
                                                  "path, plane initialisation + PnP).")] = None,
    depth_scale: Annotated[float, typer.Option("--depth-scale", help="mm per depth unit.")] = 1.0,
    K: Annotated[Optional[str], typer.Option("--K", help="fx,fy,cx,cy in pixels (frame mode).")] = None,
    data: DataOpt = None,
    split: Annotated[str, typer.Option("--split", help="BOP split folder (split mode).")] = "test",
    oracle_masks: Annotated[bool, typer.Option("--oracle-masks", help="Use GT masks (split mode).")] = False,
    device: DeviceOpt = "cpu",
    jobs: Annotated[int, typer.Option("--jobs", help="Split mode on the CPU: predict the frames in this many "
                                      "processes of one thread each (the same poses).")] = 1,
    set_: SetOpt = None,
) -> None:
    """Estimate poses with a trained run: one frame (--rgb, --K; --out is a folder for poses.json
    and overlay.png) or a whole split (--data; --out is the BOP CSV file). --set takes
    inference-time keys only (model.icp, model.refine, model.use_depth, graph.vote_cap, ...)."""
    from sphpose_cli.engine.infer import run_infer

    with RichProgress(unit="frames", transient=True) as progress:
        res = run_infer(run, out, rgb=rgb, K=K, depth=depth, depth_scale_mm=depth_scale, data=data, split=split,
                        oracle_masks=oracle_masks, device=device, overrides=list(set_ or []), progress=progress,
                        jobs=jobs)
    if res.mode == "split":
        console.print(f"{res.rows} poses on {res.frames} frames ({res.mean_s * 1000:.0f} ms per frame) → {out}")
        return
    mode = "RGB-D" if res.use_depth else "RGB only"
    console.print(f"{len(res.poses)} object(s) ({mode}) → {out / 'poses.json'}, {out / 'overlay.png'}")
    for p in res.poses:
        t = ", ".join(f"{x:.3f}" for x in p["t_m2c"])
        console.print(f"  {p['object']} (obj {p['obj_id']}): t = ({t}) m, score {p['score']:.2f}")
