"""A fake ``sphpose`` for the ablation tests: train/infer/eval/prepare/mnist in milliseconds.

Usable in-process (:func:`main`) or as a script (``python fake_sphpose.py train ...``).
Behaviour is steered by environment variables:

- ``FAKE_CALLS``: a file; every call appends one JSON line ``{"cmd": ..., "argv": [...]}``.
- ``FAKE_INFER_SET=1``: ``infer --help`` lists ``--set``.
- ``FAKE_FAIL``: a substring; a ``train`` whose argv contains it exits 1.
- ``FAKE_KILL_ONCE=1``: a fresh ``train`` writes ``checkpoints/latest.pt`` and exits 130.
- ``FAKE_HANG``: a substring; a fresh ``train`` whose argv contains it writes
  ``checkpoints/latest.pt`` and ``hanging`` in its run, then waits (up to 120 s) — like the real
  trainer, SIGINT makes it exit 130 with the checkpoint kept.

Errors: every instance of object k has ADD-S ``scale × (i+1)/n`` (i its index), ADD = 1.5 × that.
``scale`` depends on the switches in the predictions (``SCALES``), so a table's ordering is known.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

N_INST = 30
#: override substring -> error scale (metres); first match wins; default 0.02.
SCALES = {"sphere.head=mlp": 0.05, "sphere.grid=10": 0.03, "matching=closest": 0.01,
          "refine=false": 0.06, "use_depth=false": 0.08, "target=parameter": 0.07}


def _opt(argv: list[str], name: str, default=None):
    return argv[argv.index(name) + 1] if name in argv else default


def _sets(argv: list[str]) -> list[str]:
    return [argv[i + 1] for i, a in enumerate(argv) if a == "--set"]


def _record(cmd: str, argv: list[str]) -> None:
    path = os.environ.get("FAKE_CALLS")
    if path:
        with open(path, "a") as fh:
            fh.write(json.dumps({"cmd": cmd, "argv": argv}) + "\n")


def _prepare(argv):
    out = Path(_opt(argv, "--out"))
    (out / "models").mkdir(parents=True, exist_ok=True)
    info = {str(k): {"diameter": 105.0, **({"symmetries_continuous": [{"axis": [0, 0, 1]}]}
                                            if k == 2 else {})} for k in (1, 2, 3)}
    (out / "models" / "models_info.json").write_text(json.dumps(info))
    (out / "dataset.json").write_text(json.dumps({
        "sphpose_manifest": 1, "name": "fake-synthetic",
        "objects": [{"obj_id": k, "name": f"o{k}", "symmetric": k == 2} for k in (1, 2, 3)]}))
    return 0


def _train(argv):
    run = Path(_opt(argv, "--out"))
    if os.environ.get("FAKE_FAIL") and os.environ["FAKE_FAIL"] in " ".join(argv):
        return 1
    ck = run / "checkpoints" / "latest.pt"
    ck.parent.mkdir(parents=True, exist_ok=True)
    if os.environ.get("FAKE_KILL_ONCE") == "1" and not ck.exists():
        ck.write_text("partial")
        return 130
    if os.environ.get("FAKE_HANG") and os.environ["FAKE_HANG"] in " ".join(argv) and not ck.exists():
        signal.signal(signal.SIGINT, lambda *a: sys.exit(130))
        ck.write_text("partial")
        (run / "hanging").write_text(str(os.getpid()))
        time.sleep(120)
        return 1
    if ck.exists() and "--resume" not in argv:
        return 3  # a real trainer would refuse to overwrite silently; the runner must resume
    (run / "config.json").write_text(json.dumps({"overrides": _sets(argv)}))
    ck.write_text("done")
    return 0


def _infer(argv):
    run = Path(_opt(argv, "--run"))
    cfg = json.loads((run / "config.json").read_text())
    out = Path(_opt(argv, "--out"))
    out.parent.mkdir(parents=True, exist_ok=True)
    switches = cfg["overrides"] + _sets(argv)
    out.write_text("# " + " ".join(switches) + "\nscene_id,im_id,obj_id,score,R,t,time\n")
    return 0


def _eval(argv):
    preds = Path(_opt(argv, "--predictions")).read_text().splitlines()[0]
    scale = next((v for k, v in SCALES.items() if k in preds), 0.02)
    out = Path(_opt(argv, "--out"))
    out.mkdir(parents=True, exist_ok=True)
    lines = ["scene_id,im_id,obj_id,object,found,add_m,adds_m,re_deg,te_m"]
    for k in (1, 2, 3):
        for i in range(N_INST):
            adds = scale * (i + 1) / N_INST
            lines.append(f"1,{i},{k},o{k},1,{1.5 * adds:.6f},{adds:.6f},1.0,0.01")
    (out / "errors.csv").write_text("\n".join(lines) + "\n")
    table = _opt(argv, "--table")
    (out / f"table_{table}.csv").write_text(f"object,obj_id,auc\no1,1,{100 - 100 * scale:.1f}\n")
    return 0


def _mnist(argv):
    out = Path(_opt(argv, "--out"))
    out.mkdir(parents=True, exist_ok=True)
    (out / "table_mnist.csv").write_text("model,nr_nr,r_r,nr_r\nflat,0.97,0.20,0.12\n"
                                         "spherical,0.95,0.90,0.30\n")
    return 0


HELP = {"infer": lambda: "--run --data --out" + (" --set" if os.environ.get("FAKE_INFER_SET") == "1" else ""),
        "mnist": lambda: "--profile --out --seed"}


def main(argv: list[str]) -> int:
    """Dispatch ``argv`` (without the program name); return the exit code."""
    if argv[:2] == ["prepare", "synthetic"]:
        cmd, rest = "prepare", argv[2:]
    else:
        cmd, rest = argv[0], argv[1:]
    if "--help" in rest:
        print(HELP.get(cmd, lambda: "")())
        return 0
    _record(cmd, rest)
    return {"prepare": _prepare, "train": _train, "infer": _infer, "eval": _eval,
            "mnist": _mnist}[cmd](rest)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
