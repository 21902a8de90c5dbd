"""Step 5 of the object stage (inference): from the heads of N objects to ``R_m2c, t_m2c``.

Per object: keypoint voting (MeanShift) → Kabsch with depth, EPnP + RANSAC without → [ICP], or
the direct pose of the parameter / baseline heads, and the ``model.refine=false`` variant; then,
with ``model.hypotheses > 1`` and depth, the verification of rotation hypotheses
(``model/hypotheses.py``). The stage's outputs ``out`` are :meth:`PoseNet._objects`'s (leading N);
numpy, float64, metres.
"""

from __future__ import annotations

import numpy as np
import torch

from sphpose_cli.errors import SphposeError
from sphpose_cli.geometry.camera import depth_to_points
from sphpose_cli.model.graph import fit_pose, fit_pose_rgb, icp, params_to_pose, points_in_mask, vote_keypoints
from sphpose_cli.model.hypotheses import verified_pose


def _np(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().double().numpy()


def final_pose(out: dict, i: int, mask: np.ndarray, K: np.ndarray, depth_m: np.ndarray | None,
               kp_model: np.ndarray, diam_m: float, model_pts: np.ndarray, cfg,
               rgb: np.ndarray | None = None, model_rgb: np.ndarray | None = None,
               twins: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(R_m2c (3, 3), t_m2c (3,) metres) of object ``i`` of ``out``.

    Args:
        out: the object stage's dict (N objects). mask: (H, W) bool, the object's mask.
        K: (3, 3) its image's intrinsics. depth_m: (H, W) metres of its image, None without depth.
        kp_model: (K+1, 3) metres model frame (row K: the centre). diam_m: diameter, metres.
        model_pts: (M, 3) metres model frame (ICP). cfg: the :class:`~sphpose_cli.config.Config`.
        rgb: (H, W, 3) float in [0, 1], the image, and model_rgb: (M, 3) in [0, 1], the model
            points' albedo — the verification's colour term (``model.hypothesis_colour``).
        twins: (S, 3, 3) the model's geometric twins (``model.hypothesis_twins``).

    ``model.refine=false``: the coarse rotation with the baseline head's translation when the
    network has one (trained with refine off); a network trained with refinement and
    inferred with ``--set model.refine=false`` has no baseline head, so the coarse rotation
    keeps the refined pose's object centre (only the rotation differs from the refined row).

    ``out["R_hyp"]`` (per object (k, 3, 3), set by the network when ``model.hypotheses > 1``
    and depth is used): the pose above and the hypotheses go through
    :func:`~sphpose_cli.model.hypotheses.verified_pose` (at least 10 masked depth points, else
    the pose above is kept).
    """
    R, t = pipeline_pose(out, i, mask, K, depth_m, kp_model, diam_m, model_pts, cfg)
    if "R_hyp" in out and depth_m is not None:
        obs, rc = depth_to_points(depth_m, K, mask)
        if len(obs) >= 10:
            colour = None if rgb is None or model_rgb is None else (model_rgb, rgb[rc[:, 0], rc[:, 1], :3])
            R, t, _ = verified_pose((R, t), out["R_hyp"][i], obs, model_pts, kp_model[-1], cfg,
                                    lambda o, p, R0, t0: icp_to_depth(o, p, R0, t0, cfg.graph), (depth_m, K),
                                    colour=colour, twins=twins)
    return R, t


def pipeline_pose(out: dict, i: int, mask: np.ndarray, K: np.ndarray, depth_m: np.ndarray | None,
                  kp_model: np.ndarray, diam_m: float, model_pts: np.ndarray, cfg) -> tuple[np.ndarray, np.ndarray]:
    """The pipeline's pose (the paper's, today's output): :func:`final_pose` without ``R_hyp``."""
    if not cfg.model.refine:
        R_c = _np(out["R_coarse"][i])
        if "base_t" in out:
            return R_c, _np(out["base_t"][i])
        R, t = refined_pose(out, i, mask, K, depth_m, kp_model, diam_m, model_pts, cfg, icp_ok=False)
        c = kp_model[-1]                                                # the model's centre keypoint
        return R_c, R @ c + t - R_c @ c
    return refined_pose(out, i, mask, K, depth_m, kp_model, diam_m, model_pts, cfg)


def refined_pose(out: dict, i: int, mask: np.ndarray, K: np.ndarray, depth_m: np.ndarray | None,
                 kp_model: np.ndarray, diam_m: float, model_pts: np.ndarray, cfg,
                 icp_ok: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The refined pose of object ``i`` (arguments as :func:`final_pose`; ``icp_ok=False``
    skips ICP)."""
    m, g = cfg.model, cfg.graph
    if "heads" not in out:                       # cnn × parameter: the baseline is the pose
        return _np(out["base_R"][i]), _np(out["base_t"][i])
    h = {k: (None if v is None else v[i]) for k, v in out["heads"].items()}
    if m.target == "parameter":
        R, t = params_to_pose(h["params"], h["centre"])
        return _np(R), _np(t)
    verts = (h["init"] + h["offsets"] * diam_m).cpu().double().numpy()
    kp_off = h["kp_offsets"].cpu().double().numpy() * diam_m
    voters = points_in_mask(h["uv"].cpu().double().numpy(), mask)
    kp_cam = vote_keypoints(verts, kp_off, g, voters, np.random.default_rng(g.eval_seed))
    try:
        if depth_m is not None:
            R, t = fit_pose(kp_model, kp_cam, inlier_m=g.fit_inlier_m)
            if m.t_from_centre:      # the centre vote is the best-localised keypoint
                t = kp_cam[-1] - R @ kp_model[-1]
        else:
            R, t = fit_pose_rgb(kp_model, kp_cam, K, g.pnp_reproj_px, g.fit_inlier_m, g.pnp_max_depth_ratio)
    except SphposeError:                         # PnP found no consensus: keep the coarse R
        R, t = _np(out["R_coarse"][i]).astype(np.float64), kp_cam[-1]
    if icp_ok and m.icp and depth_m is not None:
        obs, _ = depth_to_points(depth_m, K, mask)
        if len(obs) >= 10:
            R, t = icp_to_depth(obs, model_pts, R, t, g)
    return np.asarray(R, np.float64), np.asarray(t, np.float64)


def icp_to_depth(obs: np.ndarray, model_pts: np.ndarray, R: np.ndarray, t: np.ndarray,
                 g) -> tuple[np.ndarray, np.ndarray]:
    """ICP of the pose (R, t) against observed points obs (N, 3) metres camera frame, for the
    model points (M, 3) metres model frame; ``g`` the graph config (``icp_max_corr_m``,
    ``icp_max_iter``). Returns the refined (R_m2c (3, 3), t_m2c (3,))."""
    # Observed → model: every depth point finds its nearest model point, so the model's
    # hidden back side (absent from the depth) pulls nothing; then invert.
    Ri, ti = icp(obs, model_pts, R.T, -R.T @ t, g.icp_max_corr_m, g.icp_max_iter)
    return Ri.T, -Ri.T @ ti
