"""Does the graph stage refine the coarse pose? (issue #13, item 4)

For a trained run with ``model.kp_anchor``: on the first ``frames=`` test frames, with GT masks,
each object's keypoints under the coarse pose (``R_coarse`` and the baseline's / centre field's
translation: the anchor the graph's residuals are added to) against the keypoints the graph's
vertices vote (the median vote per keypoint, as the fit sees them). Printed per object: the
median error of the centre keypoint (cm; symmetric objects too, since the centre is on every
symmetry axis), the median mean error of all keypoints (asymmetric objects only, diameters) and
the median size of the graph's residual (diameters). A graph that refines makes the votes'
errors smaller than the anchor's; equal numbers with a small residual mean the refined pose is
the coarse one.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/refine_check.py RUN [data=DIR] [frames=40]

``data`` defaults to ``datasets/synthetic-mini``.
"""
import sys

import numpy as np
import torch

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import PoseDataset, collate
from sphpose_cli.engine.infer import load_run
from sphpose_cli.model.graph import points_in_mask
from sphpose_cli.model.graph.anchor_frame import anchor_pose

torch.set_num_threads(2)


def capture_objects(model) -> dict:
    """Wrap ``model._objects`` so that every call leaves its ``objs`` (set before the call runs)
    and its output ``out`` in the returned dict."""
    seen, inner = {}, model._objects

    def capture(seg_out, objs, *a, **k):
        seen["objs"] = objs
        seen["out"] = inner(seg_out, objs, *a, **k)
        return seen["out"]

    model._objects = capture
    return seen


def instance_errors(model, out: dict, objs: list[dict], instances: list[dict]) -> list[tuple]:
    """Per object of one frame predicted with GT masks: ``(class index, centre error of the
    anchor, of the votes (metres), mean keypoint error of the anchor, of the votes (diameters),
    mean |vote − anchor keypoint| (diameters))``; ``out`` is ``PoseNet._objects``' output."""
    gts, heads, rows = {int(g["cls"]): g for g in instances if g["mask"].any()}, out["heads"], []
    for j, o in enumerate(objs):
        g, ci = gts[o["cls"]], o["cls"] - 1
        kp, diam = model.kp_model[ci].double(), float(model.diam[ci])
        kp_gt = kp @ g["R_m2c"].double().T + g["t_m2c"].double()
        R_a, t_a = (x[j].double() for x in anchor_pose(out))
        kp_anchor = kp @ R_a.T + t_a
        votes = heads["vertices"][j].double()[:, None] + heads["kp_offsets"][j].double() * diam
        voters = torch.as_tensor(points_in_mask(heads["uv"][j].double().numpy(), o["mask"]))
        if voters.any():     # the vertices that vote in the pipeline (poses.refined_pose)
            votes = votes[voters]
        kp_voted = votes.median(0).values
        rows.append((ci, float((kp_anchor[-1] - kp_gt[-1]).norm()), float((kp_voted[-1] - kp_gt[-1]).norm()),
                     float((kp_anchor - kp_gt).norm(dim=-1).mean()) / diam,
                     float((kp_voted - kp_gt).norm(dim=-1).mean()) / diam,
                     float((votes - kp_anchor[None]).norm(dim=-1).mean()) / diam))
    return rows


def main(argv: list[str]) -> None:
    run = argv[0]
    opts = dict(a.split("=", 1) for a in argv[1:])
    loaded = load_run(run, overrides=["model.oracle_masks=true"])
    model, cfg, meta = loaded.model, loaded.cfg, loaded.meta
    if not cfg.model.kp_anchor or not model.use_graph_stage:
        sys.exit(f"{run}: needs a run with model.kp_anchor and the graph stage")
    ds = BopDataset(opts.get("data", "datasets/synthetic-mini"))
    test = PoseDataset(ds, ds.split_role("test"), meta, cfg, train=False)
    seen = capture_objects(model)
    rows = []
    for i in range(min(int(opts.get("frames", 40)), len(test))):
        b = collate([test[i]])
        model.predict(b["rgb"], b["depth"], b["K"], b["instances"])
        rows += instance_errors(model, seen["out"], seen["objs"], b["instances"][0])
    r = np.array(rows)
    print(f"{run}: {len(r)} instances on {min(int(opts.get('frames', 40)), len(test))} test frames, GT masks")
    print(f"{'object':12s} {'n':>4s} {'centre: anchor':>15s} {'votes (cm)':>11s} {'kp: anchor':>11s} "
          f"{'votes (diam)':>13s} {'|residual|':>11s}")
    for ci in sorted(set(r[:, 0].astype(int))):
        s = r[r[:, 0] == ci]
        kp = (f"{np.median(s[:, 3]):11.3f} {np.median(s[:, 4]):13.3f}" if not meta.symmetric[ci]
              else f"{'—':>11s} {'—':>13s}")
        print(f"{meta.names[ci][:12]:12s} {len(s):4d} {np.median(s[:, 1]) * 100:15.2f} {np.median(s[:, 2]) * 100:11.2f} "
              f"{kp} {np.median(s[:, 5]):11.3f}")
    asym = np.array([not meta.symmetric[int(c)] for c in r[:, 0]])
    print(f"{'ALL':12s} {len(r):4d} {np.median(r[:, 1]) * 100:15.2f} {np.median(r[:, 2]) * 100:11.2f} "
          f"{np.median(r[asym, 3]):11.3f} {np.median(r[asym, 4]):13.3f} {np.median(r[:, 5]):11.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
