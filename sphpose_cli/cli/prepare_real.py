"""`sphpose prepare ycb | linemod | bop` (issue #4): each parses options and calls one library function."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Optional

import typer

from sphpose_cli.cli.common import command, console, parse_ints
from sphpose_cli.cli.main import prepare_app

_LINK = typer.Option("symlink", "--link", help="How images are referenced: symlink or hardlink (never copied).")
_WORKERS = typer.Option(1, "--workers", min=1, help="Worker processes.")
_SKIP = typer.Option(False, "--skip-bad", help="Record bad frames in prepare_report.json instead of stopping.")
_MASKS = typer.Option(True, "--masks/--no-masks", help="Compute mask_visib PNGs (off: metadata and links only).")


@contextmanager
def _progress() -> Iterator:
    """A rich progress bar per stage with frames/s; yields the library's ``progress`` hook."""
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)
    from rich.text import Text

    class Rate(ProgressColumn):
        def render(self, task):
            speed = task.finished_speed or task.speed
            return Text(f"{speed:,.0f} frames/s" if speed else "- frames/s")

    bar = Progress(TextColumn("{task.description:>9}"), BarColumn(), MofNCompleteColumn(), Rate(),
                   TimeElapsedColumn(), TimeRemainingColumn(), console=console, transient=False)
    tasks: dict[str, int] = {}

    def hook(stage: str, n: int, total: int) -> None:
        if stage not in tasks:
            tasks[stage] = bar.add_task(stage, total=total)
        bar.advance(tasks[stage], n)

    with bar:
        yield hook


def _summary(report, out: Path) -> None:
    c = report.counts
    console.print(f"wrote {out} ({c.get('frames_written', 0)} frames this run; {len(report.bad)} bad, "
                  f"{len(report.missing)} missing; see {out / 'prepare_report.json'})")
    for w in report.warnings:
        console.print(f"warning: {w}", markup=False)


@command(prepare_app, "ycb")
def ycb_cmd(
    src: Path = typer.Option(..., "--src", help="YCB_Video_Dataset folder (original PoseCNN layout)."),
    out: Path = typer.Option(..., "--out", help="Output BOP folder."),
    splits: str = typer.Option("train,keyframe", "--splits", help="Comma list of train, val, keyframe."),
    syn: bool = typer.Option(False, "--syn", help="Also convert data_syn into train_synt."),
    workers: int = _WORKERS, masks: bool = _MASKS, link: str = _LINK, skip_bad: bool = _SKIP,
) -> None:
    """YCB-Video -> BOP (train_real, test = keyframe.txt, optional train_synt) + dataset.json."""
    from sphpose_cli.data.convert.ycb import prepare_ycb

    names = tuple(s.strip() for s in splits.split(",") if s.strip())
    with _progress() as hook:
        report = prepare_ycb(src, out, names, syn=syn, workers=workers, masks=masks, link_mode=link,
                             skip_bad=skip_bad, progress=hook)
    _summary(report, out)


@command(prepare_app, "linemod")
def linemod_cmd(
    src: Path = typer.Option(..., "--src", help="DenseFusion's Linemod_preprocessed folder."),
    out: Path = typer.Option(..., "--out", help="Output BOP folder."),
    backgrounds: Optional[Path] = typer.Option(None, "--backgrounds",
                                               help="VOCdevkit/VOC2012 or SUN2012pascalformat (its JPEGImages)."),
    fuse: int = typer.Option(10000, "--fuse", min=0, help="Number of composed training images (with --backgrounds)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the composition."),
    workers: int = _WORKERS, masks: bool = _MASKS, link: str = _LINK, skip_bad: bool = _SKIP,
) -> None:
    """LINEMOD (13 objects) -> BOP train/test (+ train_fuse with --backgrounds) + dataset.json."""
    from sphpose_cli.data.convert.linemod import prepare_linemod

    with _progress() as hook:
        report = prepare_linemod(src, out, backgrounds=backgrounds, n_fuse=fuse if backgrounds else 0, seed=seed,
                                 workers=workers, masks=masks, link_mode=link, skip_bad=skip_bad, progress=hook)
    _summary(report, out)


@command(prepare_app, "bop")
def bop_cmd(
    src: Path = typer.Option(..., "--src", help="An existing BOP dataset folder (ycbv, lm, lmo, or your own)."),
    out: Path = typer.Option(..., "--out", help="Output folder (may be --src itself; else entries are linked)."),
    dataset: Optional[str] = typer.Option(None, "--dataset", help="ycbv, lm, lmo or other (default: folder name)."),
    symmetric: Optional[str] = typer.Option(None, "--symmetric", help="ADD(-S) symmetric obj ids, e.g. 10,11."),
    keyframes: Optional[Path] = typer.Option(None, "--keyframes",
                                             help="YCB-Video keyframe.txt: store its order for PoseCNN results."),
) -> None:
    """Check a BOP dataset and write its dataset.json (protocol symmetric set unless --symmetric)."""
    from sphpose_cli.data.convert.bop_check import prepare_bop

    report = prepare_bop(src, out, dataset=dataset, symmetric=parse_ints(symmetric), keyframes=keyframes)
    _summary(report, out)
