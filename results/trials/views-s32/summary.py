"""Session 32's trial: views × epoch steps on the RGB-only recipe (and the object phase's steps traded for epoch steps), one seed (0), the arms ``r1`` (the pipeline,
one refiner round) and ``mesh_k10_r1`` (10 mask-verified hypotheses, the mesh's silhouette), ALL ADD-S / ADD(-S)
AUC on the mini test split (200), the held-out renders s7-s9 (584, where run) and all 784:

    .venv/bin/python results/trials/views-s32/summary.py > results/trials/views-s32/summary.csv
"""
import csv
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
_spec = importlib.util.spec_from_file_location("heldout", ROOT / "scripts" / "heldout.py")
heldout = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(heldout)

# (run, training frames, object steps, epoch steps)
RUNS = (("rgb-seg-s0", 400, 1500, 168), ("rgb-x4m-s0", 1600, 1500, 168), ("rgb-s693-s0", 400, 1500, 693),
        ("rgb-x4-s0", 1600, 1500, 693), ("rgb-o750-s0", 400, 750, 450), ("rgb-s336-s0", 400, 1500, 336))
ARMS = ("r1", "mesh_k10_r1")
COLS = ("test_adds", "test_add_s", "heldout_adds", "heldout_add_s", "all_adds", "all_add_s")


def scores(run: str, arm: str) -> dict:
    """``heldout.with_test_split``'s scores of one arm; the test split's alone where its held-out splits were not
    scored; empty where the arm did not run."""
    test, held = ROOT / "runs" / run / "test" / arm / "table_ycb.csv", ROOT / "runs" / run / "heldout" / arm
    if not test.is_file():
        return {}
    if (held / "heldout.csv").is_file():
        return heldout.with_test_split(test, held)
    t = next(r for r in csv.DictReader(test.open()) if r["object"] == "ALL")
    return {"test_adds": float(t["auc_adds"]), "test_add_s": float(t["auc_add_or_s"])}


if __name__ == "__main__":
    print("run,train_frames,object_steps,epoch_steps,arm," + ",".join(COLS))
    for run, frames, ostep, steps in RUNS:
        for arm in ARMS:
            w = scores(run, arm)
            print(",".join([run, str(frames), str(ostep), str(steps), arm]
                           + [f"{w[k]:.2f}" if k in w else "" for k in COLS]))
