"""Why a verified pose is wrong: the depth fitness and free-space violation of the chosen pose and of the GT pose.

    PYTHONPATH=. OMP_NUM_THREADS=2 .venv/bin/python results/trials/flips/fitness_at_gt.py RUN OUT [--set k=v ...]

Runs the verified inference (10 hypotheses + ICP) of RUN on the mini test split, records every call of
``verified_pose`` and prints, for the drill (5) and the mug (6): the chosen pose's rotation and translation error,
the number of masked depth points, the fraction they explain at 1 cm for the chosen and the GT pose, and their
free-space violations (session 13, with flips=3 and free space 1: the seed-1 drill's 14 worst poses explain the depth
about as well as the GT, but hide 0.9-47 % of what the camera sees behind them, the GT 0.3-8.7 %).
"""
import csv
import sys

import numpy as np
from scipy.spatial import cKDTree

import sphpose_cli.model.poses as poses
from sphpose_cli.cli.main import app
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.geometry.rotations import angle_between
from sphpose_cli.model.hypotheses import depth_fitness, free_space_violation

calls = []
_verified = poses.verified_pose


def _recording(base, R_hyp, obs, model_pts, centre, cfg, fit, view=None, **kw):
    R, t, j = _verified(base, R_hyp, obs, model_pts, centre, cfg, fit, view, **kw)
    calls.append((obs, model_pts, R, t, view))
    return R, t, j


def main(run: str, out: str, extra: list[str]) -> None:
    poses.verified_pose = _recording
    try:
        app(["infer", "--run", run, "--data", "datasets/synthetic-mini", "--split", "test", "--out", out + "/p.csv",
             "--set", "model.hypotheses=10", "--set", "model.icp=true", *extra])
    except SystemExit:
        pass
    ds = BopDataset("datasets/synthetic-mini")
    gt = {(scene, im, g.obj_id): (g.R_m2c, g.t_m2c) for scene in ds.scene_ids("test")
          for im, lst in ds.scene_gt("test", scene).items() for g in lst}
    for r in csv.DictReader(open(out + "/p.csv")):
        key = (int(r["scene_id"]), int(r["im_id"]), int(r["obj_id"]))
        R = np.array(r["R"].split(), float).reshape(3, 3)
        hit = [c for c in calls if np.allclose(c[2], R)]
        if key not in gt or key[2] not in (5, 6) or not hit:
            continue
        obs, pts, Rc, tc, (depth, K) = hit[0]
        Rg, tg = gt[key]
        tree = cKDTree(pts)
        err = np.degrees(angle_between(Rg, Rc))
        print(key[2], f"err {err:5.0f} deg te {np.linalg.norm(tc - tg) * 1e3:5.0f} mm n_obs {len(obs):4d}",
              f"fit chosen {depth_fitness(tree, obs, Rc, tc, 0.01)[0]:.2f}",
              f"gt {depth_fitness(tree, obs, Rg, tg, 0.01)[0]:.2f}",
              f"free chosen {free_space_violation(pts, Rc, tc, depth, K, 0.01):.3f}",
              f"gt {free_space_violation(pts, Rg, tg, depth, K, 0.01):.3f}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
