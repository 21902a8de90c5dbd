"""`make bench`: run every benchmark in benchmarks/ (bench_*.py), each writing results/bench/.

Each benchmark module has a `main()` that writes `results/bench/<name>.json` and `.md` with the
command, the machine (cores, torch version) and its numbers. Run one with
`python benchmarks/bench_eval.py`.
"""

from __future__ import annotations

import runpy
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    only = set(sys.argv[1:])
    failed = []
    for path in sorted((ROOT / "benchmarks").glob("bench_*.py")):
        name = path.stem
        if only and name not in only and name.removeprefix("bench_") not in only:
            continue
        print(f"== {name}", flush=True)
        t0 = time.perf_counter()
        try:
            runpy.run_path(str(path), run_name="__main__")
        except SystemExit as exc:
            if exc.code not in (0, None):
                failed.append(name)
        except Exception as exc:  # a broken benchmark must not hide the others
            print(f"{name} failed: {exc!r}", flush=True)
            failed.append(name)
        print(f"== {name} done in {time.perf_counter() - t0:.1f} s", flush=True)
    if failed:
        print("failed:", ", ".join(failed))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
