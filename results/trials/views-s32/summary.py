"""Session 32's trial: views × epoch steps on the RGB-only recipe (and the object phase's steps traded for epoch steps), one seed (0), the arms ``r1`` (the pipeline,
one refiner round) and ``mesh_k10_r1`` (10 mask-verified hypotheses, the mesh's silhouette), ALL ADD-S / ADD(-S)
AUC on the mini test split (200), the held-out renders s7-s9 (584, where run) and all 784:

    .venv/bin/python results/trials/views-s32/summary.py > results/trials/views-s32/summary.csv
"""
import csv
from pathlib import Path

# (run, training frames, object steps, epoch steps)
RUNS = (("rgb-seg-s0", 400, 1500, 168), ("rgb-x4m-s0", 1600, 1500, 168), ("rgb-s693-s0", 400, 1500, 693),
        ("rgb-x4-s0", 1600, 1500, 693), ("rgb-o750-s0", 400, 750, 450), ("rgb-s336-s0", 400, 1500, 336))
ARMS = ("r1", "mesh_k10_r1")


def all_row(path: Path):
    """(instances, ADD-S, ADD(-S)) of a table_ycb.csv's ALL row or a heldout.csv's pooled row; None if absent."""
    if not path.is_file():
        return None
    for r in csv.DictReader(path.open()):
        if r.get("object") == "ALL":
            return int(r["instances"]), float(r["auc_adds"]), float(r["auc_add_or_s"])
        if r.get("split") == "pooled":
            return int(r["instances"]), float(r["adds"]), float(r["add_s"])
    return None


def fmt(x):
    return "" if x is None else f"{x:.2f}"


print("run,train_frames,object_steps,epoch_steps,arm,test_adds,test_add_s,heldout_adds,heldout_add_s,all_adds,all_add_s")
for run, frames, ostep, steps in RUNS:
    for arm in ARMS:
        t = all_row(Path("runs") / run / "test" / arm / "table_ycb.csv")
        h = all_row(Path("runs") / run / "heldout" / arm / "heldout.csv")
        both = None
        if t and h:
            n = t[0] + h[0]
            both = ((t[1] * t[0] + h[1] * h[0]) / n, (t[2] * t[0] + h[2] * h[0]) / n)
        print(",".join([run, str(frames), str(ostep), str(steps), arm, fmt(t and t[1]), fmt(t and t[2]), fmt(h and h[1]),
                        fmt(h and h[2]), fmt(both and both[0]), fmt(both and both[1])]))
