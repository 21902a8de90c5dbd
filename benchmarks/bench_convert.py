"""Conversion speed of `sphpose prepare ycb` on a generated 2,000-frame YCB-Video fixture.

Goal (issue #4): the whole real YCB-Video (133,936 frames, metadata and links only) in under
10 minutes on 2 cores, i.e. >= 223 frames/s. The fixture has real-format meta.mat files
(compressed, with a full-size vertmap that the converter must skip) and hard-linked images.
Run: `.venv/bin/python benchmarks/bench_convert.py [--frames 2000]`.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "convert"))

REAL_FRAMES = 133_936


def main(argv: list[str] | None = None) -> None:
    import numpy as np

    import ycb_fixtures as yf
    from benchmarks._common import write_result
    from sphpose_cli.data.convert.ycb import prepare_ycb

    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=2000)
    args = ap.parse_args(argv)
    per = args.frames // 4
    tmp = Path(tempfile.mkdtemp(prefix="bench_convert_"))
    try:
        t0 = time.perf_counter()
        yf.make_ycb(tmp / "src", np.random.default_rng(0), videos={0: per, 1: per, 48: per, 60: per},
                    share_images=True)
        gen_s = time.perf_counter() - t0
        rows = []
        for masks, workers in ((False, 1), (False, 2), (True, 2)):
            out = tmp / f"out_{masks}_{workers}"
            t0 = time.perf_counter()
            rep = prepare_ycb(tmp / "src", out, splits=("train", "keyframe"), masks=masks, workers=workers)
            dt = time.perf_counter() - t0
            n = rep.counts["frames_written"]
            t1 = time.perf_counter()
            prepare_ycb(tmp / "src", out, splits=("train", "keyframe"), masks=masks, workers=workers)
            resume_s = time.perf_counter() - t1
            rows.append({"mode": "masks + links" if masks else "metadata + links", "workers": workers,
                         "frames": n, "seconds": round(dt, 2), "frames_per_s": round(n / dt, 1),
                         "real_ycb_min": round(REAL_FRAMES / (n / dt) / 60, 1),
                         "rerun_noop_s": round(resume_s, 2)})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    write_result("convert", f"python benchmarks/bench_convert.py --frames {args.frames}", rows,
                 notes=f"Fixture generation {gen_s:.1f} s (not timed). real_ycb_min = {REAL_FRAMES} frames / "
                       "frames_per_s; goal < 10 min on 2 cores for metadata + links. Times include model "
                       "conversion (21 tiny models) and the 2 x 2 s of validation + writing passes.")


if __name__ == "__main__":
    main()
