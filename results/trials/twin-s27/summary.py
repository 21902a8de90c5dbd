"""Session 27's twin-check trial: three mini trainings (seeds 0-2), each inferred with the arms below on
the test split and on the held-out renders s7-s9 (scripts/heldout.py); one row per arm and seed, then the
mean over the seeds. Run from the repo root after mini.sh, verified.sh and arms2.sh here (README.md):

    PYTHONPATH=$PWD .venv/bin/python results/trials/twin-s27/summary.py runs/mini-s{0,1,2} results/trials/twin-s27/*.log
"""
import csv
import importlib.util
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
_spec = importlib.util.spec_from_file_location("heldout", ROOT / "scripts" / "heldout.py")
heldout = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(heldout)

ARMS = ("base", "twin_noflip", "twin", "icp", "icp_twin", "verified")
OBJECTS = ("print_box", "drill", "mug")


def main(argv):
    runs = [Path(a) for a in argv if not a.startswith("--") and not a.endswith(".log")]
    secs = {}
    for log in [a for a in argv if a.endswith(".log")]:
        for m in re.finditer(r"^s(\d) (\w+) test infer ([\d.]+) s$", Path(log).read_text(), re.M):
            secs[(f"mini-s{m[1]}", m[2])] = float(m[3])
    rows = []
    for arm in ARMS:
        per = []
        for run in runs:
            test, held = run / "test" / arm / "table_ycb.csv", run / "heldout" / arm
            if not test.is_file():
                continue
            nan = float("nan")
            if (held / "heldout.csv").is_file():
                w = heldout.with_test_split(test, held)
                h = {r["split"]: r for r in csv.DictReader(open(held / "heldout.csv"))}["pooled"]
            else:          # the test split alone (its held-out renders not scored)
                t = next(r for r in csv.DictReader(open(test)) if r["object"] == "ALL")
                w = {"test_adds": float(t["auc_adds"]), "test_add_s": float(t["auc_add_or_s"])}
                h = {}
            r = {"arm": arm, "run": run.name, "test_s": secs.get((run.name, arm), nan),
                 **{k: w.get(k, nan) for k in ("test_adds", "test_add_s", "heldout_adds", "heldout_add_s", "all_adds",
                                               "all_add_s")},
                 **{f"held_{o}": float(h[o]) if o in h else nan for o in OBJECTS}}
            per.append(r)
        rows += per
        if len(per) > 1:               # per column over the runs that have it
            mean = {}
            for k in per[0]:
                if k not in ("arm", "run"):
                    v = [p[k] for p in per if p[k] == p[k]]
                    mean[k] = sum(v) / len(v) if v else float("nan")
            rows.append({"arm": arm, "run": f"mean of {len(per)} (held out: {sum(p['all_adds'] == p['all_adds'] for p in per)})",
                         **mean})
    out = csv.writer(sys.stdout, lineterminator="\n")
    out.writerow(rows[0].keys())
    for r in rows:
        out.writerow([f"{v:.2f}" if isinstance(v, float) else v for v in r.values()])


if __name__ == "__main__":
    main(sys.argv[1:])
