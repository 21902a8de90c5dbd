"""`sphpose infer` (issue #7): one camera frame → poses.json + overlay.png, or a split → BOP CSV."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from sphpose_cli.cli.common import command, console, fail
from sphpose_cli.cli.main import app


@command(app, "infer")
def infer_cmd(
    run: Annotated[Path, typer.Option("--run", help="Run folder written by `sphpose train`.")],
    out: Annotated[Path, typer.Option("--out", help="Frame mode: output folder (poses.json, overlay.png). "
                                      "Split mode: the BOP CSV file.")],
    rgb: Annotated[Optional[Path], typer.Option("--rgb", help="One colour image (PNG/JPEG).")] = None,
    depth: Annotated[Optional[Path], typer.Option("--depth", help="Its 16-bit depth PNG (omit: RGB-only "
                                                  "path, plane initialisation + PnP).")] = None,
    depth_scale: Annotated[float, typer.Option("--depth-scale", help="mm per depth unit.")] = 1.0,
    K: Annotated[Optional[str], typer.Option("--K", help="fx,fy,cx,cy in pixels (frame mode).")] = None,
    data: Annotated[Optional[Path], typer.Option("--data", help="BOP dataset (split mode).")] = None,
    split: Annotated[str, typer.Option("--split", help="BOP split folder (split mode).")] = "test",
    oracle_masks: Annotated[bool, typer.Option("--oracle-masks", help="Use GT masks (split mode).")] = False,
    device: Annotated[str, typer.Option("--device", help="cpu | cuda.")] = "cpu",
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Inference-time override key=value, "
                                                      "e.g. model.icp=true, model.refine=false, "
                                                      "model.use_depth=false (repeatable).")] = None,
) -> None:
    """Estimate poses with a trained run: one frame (--rgb, --K) or a whole split (--data)."""
    if (rgb is None) == (data is None):
        fail("give either --rgb IMG --K fx,fy,cx,cy (one frame) or --data DIR [--split S] (a split)")
    if rgb is not None and K is None:
        fail("--rgb needs --K fx,fy,cx,cy (the camera intrinsics of that image, pixels)")
    from sphpose_cli.engine.infer import infer_frame, infer_split, load_run, parse_K

    Kmat = parse_K(K) if K is not None else None
    loaded = load_run(run, device=device, overrides=list(set_ or []))
    if oracle_masks:
        loaded.cfg.model.oracle_masks = True
    if rgb is not None:
        poses = infer_frame(loaded, rgb, Kmat, out, depth_path=depth, depth_scale_mm=depth_scale)
        mode = "RGB-D" if depth is not None else "RGB only"
        console.print(f"{len(poses)} object(s) ({mode}) → {out / 'poses.json'}, {out / 'overlay.png'}")
        for p in poses:
            t = ", ".join(f"{x:.3f}" for x in p["t_m2c"])
            console.print(f"  {p['object']} (obj {p['obj_id']}): t = ({t}) m, score {p['score']:.2f}")
        return
    from rich.progress import Progress

    with Progress(console=console, transient=True) as bar:
        task = bar.add_task(f"infer {split}", total=None)
        res = infer_split(loaded, data, split, out, oracle_masks=oracle_masks,
                          progress=lambda i, n: bar.update(task, completed=i, total=n))
    console.print(f"{res['rows']} poses on {res['frames']} frames ({res['mean_s'] * 1000:.0f} ms per frame) → {out}")
