"""`sphpose prepare synthetic` (issue #3): render the embedded default dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from sphpose_cli.cli.common import OutOpt, ProfileOpt, RichProgress, SeedOpt, command, console, err_console
from sphpose_cli.cli.main import prepare_app


@command(prepare_app, "synthetic")
def synthetic_cmd(
    out: OutOpt,
    profile: ProfileOpt = "mini",
    seed: SeedOpt = 0,
    models: Annotated[Optional[Path], typer.Option("--models", help="Folder of your own meshes (.obj/.ply/.glb/.stl, optional models.yaml).")] = None,
    backgrounds: Annotated[Optional[Path], typer.Option("--backgrounds", help="Folder of JPEG/PNG backgrounds (VOC JPEGImages, SUN2012); default procedural.")] = None,
    workers: Annotated[int, typer.Option("--workers", min=1, help="Rendering processes (each its own GL context).")] = 1,
    limit_frames: Annotated[Optional[int], typer.Option("--limit-frames", hidden=True, help="Cap frames per scene.")] = None,
    limit_scenes: Annotated[Optional[int], typer.Option("--limit-scenes", hidden=True, help="Cap scenes per split.")] = None,
    no_noise: Annotated[bool, typer.Option("--no-noise", hidden=True, help="No sensor noise.")] = False,
) -> None:
    """Render a YCB-Video-like RGB-D pose dataset (no download) into the BOP folder --out:
    cluttered, occluding, symmetric objects on a table. Resumable: rerun the same command to
    continue a killed run. --profile: mini (tests, demo), small (CPU ablations) or paper
    (YCB-Video-sized); the same --seed gives identical annotations."""
    from sphpose_cli.data.synthetic.prepare import prepare_synthetic

    def warn(msg: str) -> None:
        err_console.print(f"warning: {msg}", markup=False)

    with RichProgress(unit="frames", transient=True) as progress:
        summary = prepare_synthetic(out, profile=profile, seed=seed, models_dir=models, backgrounds_dir=backgrounds,
                                    workers=workers, progress=progress, limit_frames=limit_frames,
                                    limit_scenes=limit_scenes, noise=not no_noise, warn=warn)
    frames = ", ".join(f"{k}: {v}" for k, v in summary["frames"].items())
    console.print(f"{summary['status']}: {summary['out']} ({frames} frames; rendered {summary['rendered_frames']} "
                  f"in {summary['seconds']:.1f} s{'' if not summary['renderer'] else ' with ' + summary['renderer']})",
                  markup=False, highlight=False)
