"""`make demo`: render the mini synthetic set, train, infer, score, draw one overlay
(``--profile small``, `make small`: the same on the small set, into runs/small and results/small).

Each step prints its command and wall time and is skipped when its output is already there, so a
killed demo continues where it stopped (rendering and training resume; inference and scoring
are redone only when their inputs are newer). Run with ``.venv/bin/python scripts/demo.py``;
``--fresh`` starts over (deletes runs/demo and results/demo, keeps the dataset).
``--epochs N`` is a quick look with fewer epochs, into runs/demo-quick and results/demo-quick
(so that it never passes for the real demo's run).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from sphpose_cli.eval.metrics import default_threads

ROOT = Path(__file__).resolve().parents[1]
PROFILE = sys.argv[sys.argv.index("--profile") + 1] if "--profile" in sys.argv else "mini"
if PROFILE not in ("mini", "small"):
    print(f"demo: --profile must be mini or small, got {PROFILE!r}", file=sys.stderr)
    sys.exit(2)
DATA = ROOT / "datasets" / f"synthetic-{PROFILE}"
QUICK_EPOCHS = int(sys.argv[sys.argv.index("--epochs") + 1]) if "--epochs" in sys.argv else None
TARGET = "demo" if PROFILE == "mini" else PROFILE      # its make target and results folder
_SUFFIX = TARGET + ("-quick" if QUICK_EPOCHS else "")

RUN = ROOT / "runs" / _SUFFIX
RES = ROOT / "results" / _SUFFIX
PREDS = RES / "predictions.csv"
ICP = RES / "icp"  # the same run inferred with `--set model.icp=true` (ICP against the depth)
VERIFIED = RES / "verified"  # the same run, K rotation hypotheses verified against the depth
# 10 at mini (session 11: +0.8 to +1.1 ALL ADD-S over 5 on three seeds, ~40 s more); 5 at small (its
# verified pass took 18 min at 5)
HYPOTHESES = 10 if PROFILE == "mini" else 5
SPHPOSE = [sys.executable, "-m", "sphpose_cli"]
# the split passes predict their frames in this many one-thread processes (the same poses; the
# verification's numpy runs on one core a process: 173 s of the demo on one process)
JOBS = ["--jobs", str(min(default_threads(), 4))]


def label(extra: str = "") -> str:
    """The tables' run label: ``sphpose mini + ICP (demo)``, ``sphpose small + ICP``."""
    return f"sphpose {PROFILE}{extra}" + (" (demo)" if PROFILE == "mini" else "")


def _arg(a) -> str:
    """A path under the repo root as relative to it (the commands run there), so nothing the demo
    writes or prints carries this machine's absolute paths."""
    if isinstance(a, Path) and a.is_absolute() and a.is_relative_to(ROOT):
        return str(a.relative_to(ROOT))
    return str(a)


def sh(args: list) -> None:
    """Run ``sphpose ARGS`` from the repo root; a failure stops the demo with its exit code."""
    argv = [_arg(a) for a in args]
    print("  $ sphpose " + " ".join(argv), flush=True)
    rc = subprocess.call(SPHPOSE + argv, cwd=ROOT)
    if rc != 0:
        print(f"demo: step failed (exit {rc}); rerun `make {TARGET}` to continue", flush=True)
        sys.exit(rc)


def newer(a: Path, b: Path) -> bool:
    """``a`` exists and is at least as new as ``b``."""
    return a.is_file() and b.exists() and a.stat().st_mtime >= b.stat().st_mtime


def training_done() -> bool:
    """The run's metrics.jsonl has its last epoch's record."""
    cfg, metrics = RUN / "config.json", RUN / "metrics.jsonl"
    if not (cfg.is_file() and metrics.is_file()):
        return False
    epochs = json.loads(cfg.read_text())["train"]["epochs"]
    for line in metrics.read_text().splitlines():
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            continue
        if r.get("event") == "epoch" and r.get("epoch") == epochs:
            return True
    return False


def first_test_frame() -> tuple[Path, Path, str, float]:
    """(rgb, depth, "fx,fy,cx,cy", depth_scale) of the first test image."""
    scene = sorted(p for p in (DATA / "test").iterdir() if p.is_dir())[0]
    cams = json.loads((scene / "scene_camera.json").read_text())
    im = sorted(cams, key=int)[0]
    K, s = cams[im]["cam_K"], cams[im].get("depth_scale", 1.0)
    rgb = next(p for p in (scene / "rgb").glob(f"{int(im):06d}.*"))
    return rgb, scene / "depth" / f"{int(im):06d}.png", f"{K[0]},{K[4]},{K[2]},{K[5]}", float(s)


def _all_row(table: Path) -> tuple[str, str] | None:
    """(ADD-S AUC, ADD(-S) AUC) of the ALL row of a ``table_ycb.csv``, as written."""
    import csv

    if not table.is_file():
        return None
    with table.open() as f:
        for row in csv.DictReader(f):
            if row.get("object") == "ALL":
                return row.get("auc_adds", ""), row.get("auc_add_or_s", "")
    return None


def copy_learning_curve() -> None:
    """The run's ``learning_curve.csv/.png`` into the results folder (written atomically)."""
    from sphpose_cli.utils.atomic import write_bytes

    for name in ("learning_curve.csv", "learning_curve.png"):
        if (RUN / name).is_file():
            write_bytes(RES / name, (RUN / name).read_bytes())


def steps():
    def prepare():
        if (DATA / "dataset.json").is_file():
            return f"skipped ({DATA.relative_to(ROOT)} is complete)"
        sh(["prepare", "synthetic", "--profile", PROFILE, "--out", DATA])

    def train():
        if training_done():
            copy_learning_curve()
            return f"skipped ({RUN.relative_to(ROOT)} is trained)"
        sh(["train", "--data", DATA, "--out", RUN, "--profile", PROFILE, "--resume"]
           + (["--epochs", QUICK_EPOCHS] if QUICK_EPOCHS else []))
        copy_learning_curve()

    def infer():
        ck = RUN / "checkpoints" / "best.pt"
        if newer(PREDS, ck):
            return "skipped (predictions are newer than the checkpoint)"
        sh(["infer", "--run", RUN, "--data", DATA, "--split", "test", "--out", PREDS, *JOBS])

    def evaluate():
        if newer(RES / "table_ycb.csv", PREDS):
            return "skipped (table is newer than the predictions)"
        sh(["eval", "--data", DATA, "--predictions", PREDS, "--split", "test", "--table", "ycb", "--out", RES,
            "--name", label()])

    def icp():
        preds = ICP / "predictions.csv"
        if newer(ICP / "table_ycb.csv", RUN / "checkpoints" / "best.pt"):
            return "skipped (the ICP table is newer than the checkpoint)"
        sh(["infer", "--run", RUN, "--data", DATA, "--split", "test", "--out", preds, "--set", "model.icp=true", *JOBS])
        sh(["eval", "--data", DATA, "--predictions", preds, "--split", "test", "--table", "ycb", "--out", ICP,
            "--name", label(" + ICP")])

    def verified():
        preds = VERIFIED / "predictions.csv"
        if newer(VERIFIED / "table_ycb.csv", RUN / "checkpoints" / "best.pt"):
            return "skipped (the verified table is newer than the checkpoint)"
        sh(["infer", "--run", RUN, "--data", DATA, "--split", "test", "--out", preds,
            "--set", f"model.hypotheses={HYPOTHESES}", "--set", "model.icp=true", *JOBS])
        sh(["eval", "--data", DATA, "--predictions", preds, "--split", "test", "--table", "ycb", "--out", VERIFIED,
            "--name", label(f" + {HYPOTHESES} hypotheses verified by depth and colour")])

    def overlay():
        out = RES / "overlay.png"
        if newer(out, RUN / "checkpoints" / "best.pt"):
            return "skipped (overlay is newer than the checkpoint)"
        rgb, depth, K, scale = first_test_frame()
        frame_dir = RES / "frame"
        sh(["infer", "--run", RUN, "--rgb", rgb, "--depth", depth, "--depth-scale", scale, "--K", K,
            "--out", frame_dir])
        shutil.copyfile(frame_dir / "overlay.png", out)

    # the ICP-only pass is small's only: the demo's 15 minutes keep the verified pass, which includes ICP
    # (`sphpose infer ... --set model.icp=true` gives that row; session 17)
    with_icp = [("the same with ICP refinement (--set model.icp=true)", icp)] if PROFILE == "small" else []
    return [(f"render the {PROFILE} synthetic dataset", prepare), (f"train the {PROFILE} profile", train),
            ("infer the test split", infer), ("score it (YCB-Video table)", evaluate), *with_icp,
            (f"the same with {HYPOTHESES} rotation hypotheses verified by depth (colour among twins)", verified),
            ("draw one overlay", overlay)]


def main() -> int:
    if "--fresh" in sys.argv:
        shutil.rmtree(RUN, ignore_errors=True)
        shutil.rmtree(RES, ignore_errors=True)
    RES.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    timings = []
    todo = steps()
    for i, (name, fn) in enumerate(todo, 1):
        print(f"[{i}/{len(todo)}] {name}", flush=True)
        t0 = time.perf_counter()
        note = fn()
        dt = time.perf_counter() - t0
        timings.append((name, dt, note))
        print(f"      {note or 'done'} — {dt:.0f} s", flush=True)
    md = RES / "table_ycb.md"
    print()
    print(md.read_text() if md.is_file() else (RES / "table_ycb.csv").read_text())
    icp_all = _all_row(ICP / "table_ycb.csv") if PROFILE == "small" else None
    if icp_all:
        print(f"with ICP (--set model.icp=true): ALL ADD-S AUC {float(icp_all[0]):.1f}, "
              f"ADD(-S) AUC {float(icp_all[1]):.1f} "
              f"({(ICP / 'table_ycb.md').relative_to(ROOT)})")
    ver_all = _all_row(VERIFIED / "table_ycb.csv")
    if ver_all:
        print(f"with {HYPOTHESES} hypotheses verified by depth (--set model.hypotheses={HYPOTHESES} "
              f"--set model.icp=true): ALL ADD-S AUC {float(ver_all[0]):.1f}, ADD(-S) AUC {float(ver_all[1]):.1f} "
              f"({(VERIFIED / 'table_ycb.md').relative_to(ROOT)})")
    print("step times: " + "; ".join(f"{n}: {dt:.0f} s" for n, dt, _ in timings))
    print(f"demo done in {time.perf_counter() - t_all:.0f} s — {RES.relative_to(ROOT)}/ (table_ycb.*, plots, overlay.png)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
