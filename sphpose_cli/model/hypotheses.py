"""Rotation hypotheses verified by depth (issue #13 item 1; ours, not the paper's).

A classifier over the rotation grid is multimodal where the image is ambiguous (a box and its
flip). With ``model.hypotheses = K > 1`` and depth, inference takes the spherical head's top-K
*distinct* grid cells (greedy non-maximum suppression on SO(3): a cell is skipped when it lies
within ``model.hypothesis_nms_cells · 2π / sphere.grid`` radians, geodesically, of a cell
already taken), turns each into ``R_m2c = R_ray · R_cell``, gives it the pipeline pose's object
centre, refines it by ICP against the object's masked depth points, and keeps, among these and
the pipeline's own pose, the one the depth explains best (:func:`depth_fitness`), less what it
would hide of the depth seen behind it (:func:`free_space_violation`, ``model.hypothesis_free_space``),
plus how much of it matches in colour too (``model.hypothesis_colour``, ``model/colour.py``); with
``model.hypothesis_twins`` every candidate's geometric twins (the model's half turns that depth
cannot tell apart) are candidates too, which only colour can then separate; with
``model.hypothesis_flips = n`` the n best-explained candidates' other half turns about the model's
axes are fitted and verified too (:func:`flipped_candidates`), and with ``model.hypothesis_axis_turns``
the best one's turns about a mug's body axis (``model/axis_turns.py``).

Without depth (``model.use_depth=false`` or no depth image) the mask verifies them instead when
the translation is fitted to it (``model.rgb_translation=silhouette``:
:func:`~sphpose_cli.model.silhouette.silhouette_verified_pose`, the silhouette's score in place of
the fitness); else, and with the MLP rotation head or without the spherical head, K > 1 falls back
to K = 1: the pipeline's pose, unchanged.
Numpy float64, metres, unless stated.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from scipy.spatial import cKDTree

from sphpose_cli.geometry.camera import facing_camera, project, transform_points
from sphpose_cli.geometry.torch_rotations import geodesic_angle
from sphpose_cli.model.axis_turns import axis_turn_candidates
from sphpose_cli.model.colour import chromaticity, colour_fitness
from sphpose_cli.model.sphere.so3grid import grid_rotations


def nms_radius(cfg) -> float:
    """The suppression radius, radians: ``model.hypothesis_nms_cells · 2π / sphere.grid``."""
    return float(cfg.model.hypothesis_nms_cells) * 2.0 * math.pi / int(cfg.sphere.grid)


def nms_cells(logits: torch.Tensor, G: int, k: int, radius_rad: float,
              first: torch.Tensor | None = None) -> list[torch.Tensor]:
    """Greedy non-maximum suppression on the SO(3) grid.

    Args:
        logits: (B, G³) scores of the cells (flat index ``(a G + j) G + c``).
        k: at most this many cells per row. radius_rad: cells within this geodesic angle
            (radians, ``<=``) of a chosen cell are suppressed.
        first: optional (B,) long: the first pick of each row (the head's own argmax index, so
            hypothesis 0 is exactly its coarse cell); default the row's argmax.
    Returns:
        per row, a (k',) long tensor of cell indices, k' <= k (fewer when the radius leaves
        no cell), in decreasing score; any two are more than ``radius_rad`` apart.
    """
    cells = grid_rotations(G)
    out = []
    for b in range(logits.shape[0]):
        score = logits[b].detach().to(torch.float64).cpu().clone()
        picks = []
        for n in range(k):
            i = int(first[b]) if (n == 0 and first is not None) else int(score.argmax())
            if n > 0 and not math.isfinite(float(score[i])):
                break
            picks.append(i)
            score[geodesic_angle(cells[i], cells) <= radius_rad] = -math.inf
        out.append(torch.tensor(picks, dtype=torch.long))
    return out


def hypothesis_rotations(rot_head, out: dict, cfg) -> list[np.ndarray]:
    """The K hypotheses of each of the N objects of the object stage's ``out``, camera frame.

    Returns:
        per object, (k', 3, 3) float64 ``R_m2c = R_ray · R_cell`` of its top cells (see
        :func:`nms_cells`); row 0, the head's argmax cell, is the coarse rotation as read out
        (``out["R_coarse"]``: the cell itself, or with ``sphere.readout_*`` its finer estimate).
    """
    cells = rot_head.top_cells(out["rot_out"], int(cfg.model.hypotheses), nms_radius(cfg))
    grid = grid_rotations(int(cfg.sphere.grid))
    R_ray, R_c = out["R_ray"].detach().cpu().double(), out["R_coarse"].detach().cpu().double()
    return [torch.cat([R_c[i, None], R_ray[i] @ grid[c[1:]]]).numpy() for i, c in enumerate(cells)]


def verification_rotations(rot_head, out: dict, cfg, n: int, use_depth: bool) -> list[np.ndarray] | None:
    """The rotations the verification weighs against each of the ``n`` objects' pipeline pose, or
    None when there is no verification (the paper's pipeline).

    ``model.hypotheses > 1`` (with depth, or without it with ``model.rgb_translation=silhouette``)
    and a spherical head: :func:`hypothesis_rotations`. Else, with depth and ``model.twin_check``:
    per object a (0, 3, 3) array — no hypothesis, so :func:`verified_pose` weighs the pipeline's pose
    against its own twins and half turns only.
    """
    m = cfg.model
    if m.hypotheses > 1 and (use_depth or m.rgb_translation == "silhouette") and hasattr(rot_head, "top_cells"):
        return hypothesis_rotations(rot_head, out, cfg)
    if m.twin_check and use_depth:
        return [np.zeros((0, 3, 3))] * n
    return None


def depth_fitness(tree: cKDTree, obs: np.ndarray, R: np.ndarray, t: np.ndarray,
                  inlier_m: float) -> tuple[float, float]:
    """How well the pose (R, t) explains the observed points.

    Args:
        tree: KD-tree of the model's surface points (M, 3), metres, model frame.
        obs: (N, 3) observed depth points on the object's mask, metres, camera frame.
        R: (3, 3), t: (3,) metres, ``R_m2c, t_m2c``. inlier_m: threshold, metres.
    Returns:
        (fitness, rmse): fitness = the fraction of observed points whose nearest model surface
        point, posed by (R, t), is within ``inlier_m`` metres; rmse = root mean square of those
        inliers' distances, metres (inf without inliers). The model's hidden side costs nothing:
        only observed points are asked to be explained.
    """
    d, _ = tree.query((np.asarray(obs, np.float64) - t) @ R)       # Rᵀ (obs − t): model frame
    ok = d <= inlier_m
    rmse = float(np.sqrt(np.mean(d[ok] ** 2))) if ok.any() else math.inf
    return float(ok.mean()), rmse


def free_space_violation(model_pts: np.ndarray, R: np.ndarray, t: np.ndarray, depth_m: np.ndarray,
                         K: np.ndarray, tol_m: float) -> float:
    """How much of the posed model would hide what the camera sees behind it.

    Args:
        model_pts: (M, 3) model surface points, metres, model frame; R (3, 3), t (3,) metres the
            ``R_m2c, t_m2c`` to test; depth_m: (H, W) metres, 0 invalid, the whole image's depth;
            K: (3, 3) pixels; tol_m: metres.
    Returns:
        The fraction, among the posed points in front of the camera that project (rounded) onto
        a valid depth pixel, of those whose observed depth lies more than ``tol_m`` *behind* them:
        a surface seen through where the pose puts the object (the free-space violation of the
        hypothesis-verification literature, e.g. Vidal et al. 2018). Points on the object's hidden
        side project onto its own visible surface, which lies in front of them, and count
        nothing; an occluder in front costs nothing either. 0 when no point lands on valid depth.
    """
    p = transform_points(np.asarray(model_pts, np.float64), R, t)
    p = p[p[:, 2] > 1e-6]
    H, W = depth_m.shape
    uv = np.rint(project(p, K)).astype(np.int64)
    u, v = uv[:, 0], uv[:, 1]
    inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    d = depth_m[v[inside], u[inside]]
    valid = d > 0
    if not valid.any():
        return 0.0
    return float(np.mean(d[valid] > p[inside][valid, 2] + tol_m))


#: the half turns about the model frame's axes (x, y, z)
HALF_TURNS = np.stack([np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])])


def flipped_candidates(cands: list, scores: list[float], obs: np.ndarray, model_pts: np.ndarray,
                       centre_m: np.ndarray, fit, n: int, twins: np.ndarray | None = None) -> list:
    """The half-turned versions of the ``n`` best-explained candidates (``model.hypothesis_flips``).

    A wrong mode of an elongated object is most often its true pose turned half about one of the
    model's axes (session 13: the mini drill's verified errors above 140°, 9 of 13 about x, y or z
    within ~20°): each of the ``n`` candidates with the highest ``scores`` gives ``R · F`` for
    the half turns ``F`` about the model's x, y, z axes (:data:`HALF_TURNS`) that are not its
    geometric ``twins`` (S, 3, 3; those are verified by colour instead), placed on the same object
    centre ``centre_m`` (3,) metres model frame and refined by ``fit``.

    Args:
        cands: the candidates ``(R_m2c (3, 3), t_m2c (3,))``; scores: one per candidate, higher
            is better explained; obs: (N, 3) observed points, metres, camera frame;
            model_pts: (M, 3) metres, model frame; fit: as in :func:`verified_pose`.
    Returns:
        the new candidates ``(R, t)``, at most 3 ``n``.
    """
    turns = [F for F in HALF_TURNS if twins is None or not any(np.allclose(F, S, atol=1e-6) for S in twins)]
    out = []
    for j in sorted(range(len(cands)), key=lambda j: -scores[j])[:n]:
        R, t = cands[j]
        c = R @ centre_m + t
        for F in turns:
            out.append(fit(obs, model_pts, R @ F, c - R @ F @ centre_m))
    return out


def verified_pose(base: tuple[np.ndarray, np.ndarray], R_hyp: np.ndarray, obs: np.ndarray,
                  model_pts: np.ndarray, centre_m: np.ndarray, cfg, fit,
                  view: tuple[np.ndarray, np.ndarray] | None = None,
                  colour: tuple[np.ndarray, np.ndarray] | None = None,
                  twins: np.ndarray | None = None,
                  normals: np.ndarray | None = None,
                  axis: tuple[int, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """The best-explained of the pipeline's pose and the rotation hypotheses.

    Args:
        base: the pipeline's (R_m2c (3, 3), t_m2c (3,)), candidate 0, kept as it is.
        R_hyp: (k, 3, 3) hypothesis rotations, camera frame. Candidate ``m + 1``: ``R_hyp[m]``
            with ``t`` putting the model centre ``centre_m`` (3,) where the base pose puts it,
            then ``fit(obs, model_pts, R, t)`` (ICP against the depth, ``model/poses.py``) on at
            most ``model.hypothesis_fit_points`` of the points (:func:`fit_points`; the chosen
            candidate, unless the base, is then refitted on all).
        obs: (N, 3) observed masked depth points, metres, camera frame.
        model_pts: (M, 3) model surface points, metres, model frame.
        view: ``(depth_m (H, W) metres, K (3, 3))`` of the image, for the free-space term.
        colour: ``(model_rgb (M, 3), obs_rgb (N, 3))`` in [0, 1], the model points' albedo and
            the observed points' image colours, for the colour term.
        twins: (S, 3, 3) model-frame rotations that map the model's surface onto itself
            (:func:`~sphpose_cli.model.colour.geometric_twins`); with ``model.hypothesis_twins``
            every candidate ``(R, t)`` above also gives ``R · R_sym`` (the same centre; it places
            the same surface, so it is scored as it is and ``fit`` only once chosen), after all of
            them; a candidate and its twins form a group.
        normals: (M, 3) the model points' outward normals: with ``model.hypothesis_visible`` a
            candidate's fitness counts only the model points facing the camera under it (a pose
            too near the camera no longer explains the seen surface with its far side).
        axis: the model's near-symmetry axis (:func:`~sphpose_cli.model.axis_turns.near_symmetry_axis`)
            or None.
    With ``model.hypothesis_flips`` > 0, :func:`flipped_candidates` of the candidates above (ranked
    by the score below) follow them, each fitted and each a group of its own; then, with ``axis``
    and ``model.hypothesis_axis_turns = n`` ≥ 2, the best-scored candidate so far turned about the
    axis (:func:`~sphpose_cli.model.axis_turns.axis_turn_candidates`), likewise.

    Returns:
        (R_m2c, t_m2c, index of the chosen candidate). The score is the :func:`depth_fitness`
        fitness at ``model.hypothesis_inlier_m`` minus ``model.hypothesis_free_space`` times the
        :func:`free_space_violation` at the same tolerance (with ``view``; 0 = fitness alone).
        Groups are ranked by their best score; within a group, which depth cannot rank, the
        score plus ``model.hypothesis_colour`` times the
        :func:`~sphpose_cli.model.colour.colour_fitness` (chromaticity tolerance
        ``model.hypothesis_colour_tol``; with ``colour`` and twins, else the score alone) picks
        the member. Ties are broken by the lower rmse, then by the earlier candidate (the
        pipeline's pose first, then the head's ranking). Colour never ranks poses that depth
        can tell apart: measured, it then overrode the small fitness gap a mug's handle makes.
    """
    R0, t0 = base
    m = cfg.model
    centre_cam = R0 @ centre_m + t0
    obs_fit = fit_points(obs, int(m.hypothesis_fit_points))
    cands = [(np.asarray(R0, np.float64), np.asarray(t0, np.float64))]
    for R in np.asarray(R_hyp, np.float64):
        cands.append(fit(obs_fit, model_pts, R, centre_cam - R @ centre_m))
    tree = cKDTree(np.asarray(model_pts, np.float64))
    w_free = float(m.hypothesis_free_space) if view is not None else 0.0

    def fitness(R, t):
        facing = facing_camera(normals, model_pts, R, t) if m.hypothesis_visible and normals is not None else None
        seen = tree if facing is None or facing.sum() < 10 else cKDTree(np.asarray(model_pts, np.float64)[facing])
        return depth_fitness(seen, obs, R, t, m.hypothesis_inlier_m)

    keys, geo = [], []

    def score_new():                                # each candidate is scored once, when it joins
        for R, t in cands[len(keys):]:
            keys.append(fitness(R, t))
            geo.append(keys[-1][0] - (w_free * free_space_violation(model_pts, R, t, view[0], view[1],
                                                                    m.hypothesis_inlier_m) if w_free > 0 else 0.0))

    score_new()
    if m.hypothesis_flips > 0:
        cands += flipped_candidates(cands, geo, obs_fit, model_pts, centre_m, fit, int(m.hypothesis_flips), twins)
    if axis is not None and m.hypothesis_axis_turns >= 2:
        score_new()
        top = max(range(len(cands)), key=lambda j: (geo[j], -keys[j][1], -j))
        cands += axis_turn_candidates(cands[top], axis, int(m.hypothesis_axis_turns), obs_fit, model_pts, fit)
    group = list(range(len(cands)))                 # twins join the group of the pose they turn
    if m.hypothesis_twins and twins is not None and len(twins):
        for g, (R0_, t0_) in enumerate(list(cands)):      # the same surface: no fit until chosen
            c = R0_ @ centre_m + t0_
            for S in np.asarray(twins, np.float64):
                cands.append((R0_ @ S, c - R0_ @ S @ centre_m))
                group.append(g)
    score_new()
    within = list(geo)                              # how a group's members are ranked among themselves
    w_col = float(m.hypothesis_colour) if colour is not None else 0.0
    if w_col > 0 and len(set(group)) < len(group):
        model_chroma, obs_chroma = chromaticity(colour[0]), chromaticity(colour[1])
        within = [sc + w_col * colour_fitness(tree, model_chroma, obs, obs_chroma, R, t, m.hypothesis_inlier_m,
                                              m.hypothesis_colour_tol) for sc, (R, t) in zip(geo, cands)]
    members = {g: [j for j in range(len(cands)) if group[j] == g] for g in sorted(set(group))}
    chosen = {g: max(js, key=lambda j: (within[j], -keys[j][1], -j)) for g, js in members.items()}
    g_best = max(members, key=lambda g: (max(geo[j] for j in members[g]), -keys[chosen[g]][1], -g))
    best = chosen[g_best]
    # a twin is fitted now; a candidate fitted on a subsample, refitted on every point
    refit = best != g_best or (best > 0 and len(obs_fit) < len(obs))
    R, t = fit(obs, model_pts, *cands[best]) if refit else cands[best]
    return np.asarray(R, np.float64), np.asarray(t, np.float64), best


def fit_points(obs: np.ndarray, n: int) -> np.ndarray:
    """At most ``n`` of the (N, 3) observed points, evenly spaced in their (raster) order, for the
    candidates' fits (``model.hypothesis_fit_points``; 0 or N ≤ n: all of them)."""
    if n <= 0 or len(obs) <= n:
        return obs
    return obs[np.linspace(0, len(obs) - 1, n).round().astype(np.int64)]
