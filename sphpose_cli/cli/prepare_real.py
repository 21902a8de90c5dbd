"""`sphpose prepare ycb | linemod | bop` (issue #4): each parses options and calls one library function."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from sphpose_cli.cli.common import OutOpt, RichProgress, SeedOpt, command, console, parse_ints
from sphpose_cli.cli.main import prepare_app

SrcOpt = Annotated[Path, typer.Option("--src", help="The source dataset folder (see the command's description).")]
LinkOpt = Annotated[str, typer.Option("--link", help="How images are referenced: symlink or hardlink (never copied).")]
WorkersOpt = Annotated[int, typer.Option("--workers", min=1, help="Worker processes.")]
SkipOpt = Annotated[bool, typer.Option("--skip-bad", help="Record bad frames in prepare_report.json instead of stopping.")]
MasksOpt = Annotated[bool, typer.Option("--masks/--no-masks", help="Compute mask_visib PNGs (off: metadata and links only).")]


def _summary(report, out: Path) -> None:
    c = report.counts
    console.print(f"wrote {out} ({c.get('frames_written', 0)} frames this run; {len(report.bad)} bad, "
                  f"{len(report.missing)} missing; see {out / 'prepare_report.json'})")
    for w in report.warnings:
        console.print(f"warning: {w}", markup=False)


def _with_progress(prepare, out: Path, *args, **kwargs) -> None:
    """``prepare(*args, **kwargs, progress=<a frames bar>)``, then the summary of its report."""
    with RichProgress(unit="frames") as progress:
        report = prepare(*args, progress=progress, **kwargs)
    _summary(report, out)


@command(prepare_app, "ycb")
def ycb_cmd(
    src: SrcOpt,
    out: OutOpt,
    splits: Annotated[str, typer.Option("--splits", help="Comma list of train, val, keyframe.")] = "train,keyframe",
    syn: Annotated[bool, typer.Option("--syn", help="Also convert data_syn into train_synt.")] = False,
    workers: WorkersOpt = 1, masks: MasksOpt = True, link: LinkOpt = "symlink", skip_bad: SkipOpt = False,
) -> None:
    """YCB-Video (--src: YCB_Video_Dataset, the original PoseCNN layout) -> the BOP folder --out
    (train_real, test = keyframe.txt, optional train_synt) + dataset.json."""
    from sphpose_cli.data.convert.ycb import prepare_ycb

    names = tuple(s.strip() for s in splits.split(",") if s.strip())
    _with_progress(prepare_ycb, out, src, out, names, syn=syn, workers=workers, masks=masks, link_mode=link,
                   skip_bad=skip_bad)


@command(prepare_app, "linemod")
def linemod_cmd(
    src: SrcOpt,
    out: OutOpt,
    backgrounds: Annotated[Optional[Path], typer.Option("--backgrounds", help="VOCdevkit/VOC2012 or "
                                                        "SUN2012pascalformat (its JPEGImages).")] = None,
    fuse: Annotated[int, typer.Option("--fuse", min=0, help="Number of composed training images "
                                      "(with --backgrounds).")] = 10000,
    seed: SeedOpt = 0,
    workers: WorkersOpt = 1, masks: MasksOpt = True, link: LinkOpt = "symlink", skip_bad: SkipOpt = False,
) -> None:
    """LINEMOD (13 objects; --src: DenseFusion's Linemod_preprocessed) -> the BOP folder --out,
    train/test (+ train_fuse with --backgrounds, composed with --seed) + dataset.json."""
    from sphpose_cli.data.convert.linemod import prepare_linemod

    _with_progress(prepare_linemod, out, src, out, backgrounds=backgrounds, n_fuse=fuse if backgrounds else 0,
                   seed=seed, workers=workers, masks=masks, link_mode=link, skip_bad=skip_bad)


@command(prepare_app, "bop")
def bop_cmd(
    src: SrcOpt,
    out: OutOpt,
    dataset: Annotated[Optional[str], typer.Option("--dataset", help="ycbv, lm, lmo or other (default: "
                                                   "folder name).")] = None,
    symmetric: Annotated[Optional[str], typer.Option("--symmetric", help="ADD(-S) symmetric obj ids, "
                                                     "e.g. 10,11.")] = None,
    keyframes: Annotated[Optional[Path], typer.Option("--keyframes", help="YCB-Video keyframe.txt: store its "
                                                      "order for PoseCNN results.")] = None,
) -> None:
    """Check the BOP dataset --src (ycbv, lm, lmo, or your own) and write its dataset.json into
    --out (may be --src itself; else entries are linked); protocol symmetric set unless --symmetric."""
    from sphpose_cli.data.convert.bop_check import prepare_bop

    report = prepare_bop(src, out, dataset=dataset, symmetric=parse_ints(symmetric), keyframes=keyframes)
    _summary(report, out)
