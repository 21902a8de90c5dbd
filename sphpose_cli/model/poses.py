"""Step 5 of the object stage (inference): from the heads of N objects to ``R_m2c, t_m2c``.

Per object: keypoint voting (MeanShift) → Kabsch with depth, EPnP + RANSAC without → [the
translation re-centred on or fitted to the depth, ``model.t_align``] → [ICP, on the visible surface with
``graph.icp_visible``], or
the direct pose of the parameter / baseline heads, and the ``model.refine=false`` variant; then,
with ``model.hypotheses > 1`` and depth, the verification of rotation hypotheses
(``model/hypotheses.py``); without depth, with ``model.rgb_translation=silhouette``, the translation
refitted to the mask (``model/silhouette.py``). The stage's outputs ``out`` are :meth:`PoseNet._objects`'s (leading N);
numpy, float64, metres.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from sphpose_cli.errors import SphposeError
from sphpose_cli.geometry.camera import depth_to_points, facing_camera, project
from sphpose_cli.model.graph import fit_pose, fit_pose_rgb, icp, params_to_pose, points_in_mask, vote_keypoints
from sphpose_cli.model.graph.fitting import icp_radii
from sphpose_cli.model.hypotheses import verified_pose
from sphpose_cli.model.meta import visible_surface
from sphpose_cli.model.silhouette import silhouette_translation, silhouette_verified_pose


def _np(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().double().numpy()


def final_pose(out: dict, i: int, mask: np.ndarray, K: np.ndarray, depth_m: np.ndarray | None,
               kp_model: np.ndarray, diam_m: float, model_pts: np.ndarray, cfg,
               rgb: np.ndarray | None = None, model_rgb: np.ndarray | None = None,
               twins: np.ndarray | None = None, model_nrm: np.ndarray | None = None,
               fg: np.ndarray | None = None, axis: tuple[int, np.ndarray] | None = None,
               mesh: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(R_m2c (3, 3), t_m2c (3,) metres) of object ``i`` of ``out``.

    Args:
        out: the object stage's dict (N objects). mask: (H, W) bool, the object's mask.
        K: (3, 3) its image's intrinsics. depth_m: (H, W) metres of its image, None without depth.
        kp_model: (K+1, 3) metres model frame (row K: the centre). diam_m: diameter, metres.
        model_pts: (M, 3) metres model frame (ICP). cfg: the :class:`~sphpose_cli.config.Config`.
        rgb: (H, W, 3) float in [0, 1], the image, and model_rgb: (M, 3) in [0, 1], the model
            points' albedo — the verification's colour term (``model.hypothesis_colour``).
        twins: (S, 3, 3) the model's geometric twins (``model.hypothesis_twins``).
        model_nrm: (M, 3) the model points' outward normals (ICP with ``graph.icp_visible``).
        fg: (H, W) bool, the image's segmented foreground (``model.rgb_translation=silhouette``, ``model.mask_shift``).
        axis: the model's near-symmetry axis (``model.hypothesis_axis_turns``), or None.
        mesh: ((V, 3) vertices metres, (F, 3) triangles) of the model, the silhouettes' with
            ``model.silhouette_raster=mesh`` (None: its surface points').

    ``model.refine=false``: the coarse rotation with the baseline head's translation when the
    network has one (trained with refine off); a network trained with refinement and
    inferred with ``--set model.refine=false`` has no baseline head, so the coarse rotation
    keeps the refined pose's object centre (only the rotation differs from the refined row).

    ``out["R_hyp"]`` (per object (k, 3, 3), set by the network when ``model.hypotheses > 1``
    and depth is used, or without depth with ``rgb_translation=silhouette``): the pose above and
    the hypotheses go through :func:`~sphpose_cli.model.hypotheses.verified_pose` (at least 10
    masked depth points, else the pose above is kept); without depth through
    :func:`~sphpose_cli.model.silhouette.silhouette_verified_pose`.
    """
    R, t = pipeline_pose(out, i, mask, K, depth_m, kp_model, diam_m, model_pts, cfg, model_nrm)
    sil_pts, faces = silhouette_model(cfg, model_pts, mesh)
    if depth_m is None and cfg.model.rgb_translation == "silhouette":
        t, score = silhouette_translation(mask, K, sil_pts, R, t, fg=fg, faces=faces)
        if "R_hyp" in out:               # without depth the mask verifies the hypotheses
            R, t, _ = silhouette_verified_pose(R, t, score, out["R_hyp"][i], mask, K, sil_pts, fg, faces=faces)
    if depth_m is None or ("R_hyp" not in out and cfg.model.mask_shift <= 0):
        return R, t
    obs, rc = depth_to_points(depth_m, K, mask)   # the masked depth, once: verification and mask shift
    if "R_hyp" in out and len(obs) >= 10:
        colour = None if rgb is None or model_rgb is None else (model_rgb, rgb[rc[:, 0], rc[:, 1], :3])
        R, t, _ = verified_pose((R, t), out["R_hyp"][i], obs, model_pts, kp_model[-1], cfg,
                                lambda o, p, R0, t0: icp_to_depth(o, p, R0, t0, cfg.graph, model_nrm), (depth_m, K),
                                colour=colour, twins=twins, normals=model_nrm, axis=axis)
    if cfg.model.mask_shift > 0:
        R, t = mask_shifted_pose(mask, K, obs, model_pts, R, t, cfg, fg, model_nrm, mesh)
    return R, t


def silhouette_model(cfg, model_pts: np.ndarray, mesh: tuple[np.ndarray, np.ndarray] | None
                     ) -> tuple[np.ndarray, np.ndarray | None]:
    """What the silhouettes are drawn from (``model.silhouette_raster``): ``(vertices, faces)`` of the
    mesh with ``mesh`` and a mesh given, else ``(model_pts, None)`` (the surface points)."""
    if cfg.model.silhouette_raster == "mesh" and mesh is not None:
        return np.asarray(mesh[0], np.float64), np.asarray(mesh[1])
    return model_pts, None


def mask_shifted_pose(mask: np.ndarray, K: np.ndarray, obs: np.ndarray, model_pts: np.ndarray, R: np.ndarray,
                      t: np.ndarray, cfg, fg: np.ndarray | None, model_nrm: np.ndarray | None = None,
                      mesh: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``model.mask_shift`` (with depth; ours, issue #13): the pose moved in the image plane, at its depth,
    by the shift (up to ``mask_shift`` of the mask box's side) that best fits the model's silhouette to the
    mask (:func:`~sphpose_cli.model.silhouette.silhouette_translation` with the depth held; ``fg``: the
    segmentation's foreground, possible occluders), then ICP-fitted again with ``model.icp``. The depth
    pins a box seen face-on only across its face: ICP slides along it freely; the mask's outline does not.
    ``obs``: (N, 3) the masked depth points, metres, camera frame (the ICP's; fewer than 10: no ICP);
    ``mesh``: as :func:`final_pose`'s."""
    sil_pts, faces = silhouette_model(cfg, model_pts, mesh)
    t2, score = silhouette_translation(mask, K, sil_pts, R, t, fg=fg, z_range=0.0, steps=2, rounds=1,
                                       max_shift=float(cfg.model.mask_shift), faces=faces)
    if not np.isfinite(score):
        return R, t
    if cfg.model.icp and len(obs) >= 10:
        return icp_to_depth(obs, model_pts, R, t2, cfg.graph, model_nrm)
    return R, t2


def pipeline_pose(out: dict, i: int, mask: np.ndarray, K: np.ndarray, depth_m: np.ndarray | None,
                  kp_model: np.ndarray, diam_m: float, model_pts: np.ndarray, cfg,
                  model_nrm: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The pipeline's pose (the paper's, today's output): :func:`final_pose` without ``R_hyp``."""
    if not cfg.model.refine:
        R_c = _np(out["R_coarse"][i])
        if "base_t" in out:
            return R_c, _np(out["base_t"][i])
        R, t = refined_pose(out, i, mask, K, depth_m, kp_model, diam_m, model_pts, cfg, icp_ok=False,
                            model_nrm=model_nrm)
        c = kp_model[-1]                                                # the model's centre keypoint
        return R_c, R @ c + t - R_c @ c
    return refined_pose(out, i, mask, K, depth_m, kp_model, diam_m, model_pts, cfg, model_nrm=model_nrm)


def weighted_median(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per-column weighted median of x (N, D) with weights w (N,) ≥ 0 (sum > 0): the smallest
    value whose cumulative weight reaches half the total. Returns (D,)."""
    order = np.argsort(x, axis=0)
    cw = np.cumsum(np.asarray(w, np.float64)[order], axis=0)
    pick = (cw >= 0.5 * cw[-1]).argmax(axis=0)
    return np.take_along_axis(x, order, 0)[pick, np.arange(x.shape[1])]


def centroid_translation(obs: np.ndarray, mask: np.ndarray, K: np.ndarray, model_pts: np.ndarray,
                         normals: np.ndarray | None, R: np.ndarray, t: np.ndarray, diam_m: float,
                         rounds: int = 3, along_ray: bool = False, centre_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """``t_m2c`` re-centred on the depth under the rotation ``R`` (``model.t_align=centroid``).

    The per-axis median of the observed points is matched with that of the model surface the pose
    shows *inside the mask* (:func:`~sphpose_cli.model.meta.visible_surface`, projected
    and kept where the mask is; so an occluder hides as much of the model as of the object), and
    ``t`` is shifted by the difference; visibility changes with ``t``, so ``rounds`` times. The
    model's points sample its area uniformly, a depth image its projected area: each visible
    model point weighs ``|cos θ| / z²`` (θ between its normal and the ray; 1 / z² without normals).

    Args:
        obs: (N, 3) masked depth points, metres, camera frame. mask: (H, W) bool. K: (3, 3).
        model_pts: (M, 3) metres, model frame; normals: (M, 3) or None. R: (3, 3), t: (3,)
            metres, ``R_m2c, t_m2c``. diam_m: diameter, metres.
        along_ray: keep only the shift's component along the ray through the model's centre
            ``centre_m`` (3,) metres model frame (``model.t_align=ray``): an occluder, which the
            mask cuts the model's points by, leaves the depth nearly right but the lateral median
            ambiguous.
    Returns:
        (3,) float64 metres; ``t`` unchanged when fewer than 10 model points land in the mask.
    """
    H, W = mask.shape
    R, t = np.asarray(R, np.float64), np.asarray(t, np.float64).copy()
    target = np.median(np.asarray(obs, np.float64), axis=0)
    for _ in range(rounds):
        x, seen = visible_surface(model_pts, normals, R, t, K, diam_m)
        x = x[seen]
        uv = np.rint(project(x, K)).astype(np.int64)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H) & (x[:, 2] > 1e-6)
        ok[ok] = mask[uv[ok, 1], uv[ok, 0]]
        if ok.sum() < 10:
            break
        w = 1.0 / x[ok, 2] ** 2
        if normals is not None:
            n = np.asarray(normals, np.float64)[seen][ok] @ R.T
            w = w * np.abs(np.einsum("ij,ij->i", n, x[ok])) / np.linalg.norm(x[ok], axis=1)
        shift = target - weighted_median(x[ok], w + 1e-12)
        if along_ray:
            ray = (R @ np.asarray(centre_m, np.float64) + t)
            ray = ray / np.linalg.norm(ray)
            shift = ray * float(shift @ ray)
        t = t + shift
    return t


def surface_translation(obs: np.ndarray, model_pts: np.ndarray, normals: np.ndarray | None,
                        R: np.ndarray, t: np.ndarray, g) -> np.ndarray:
    """``t_m2c`` fitted to the depth with the rotation ``R`` held (``model.t_align=surface``).

    Every observed point finds its nearest point of the model surface facing the camera under
    the current pose (within the radius of that round, :func:`~sphpose_cli.model.graph.fitting.icp_radii`
    from ``g.icp_start_corr_m`` to ``g.icp_max_corr_m``), and ``t`` moves by the mean residual: the
    least-squares translation of point-to-point pairs; the facing set is re-selected every round.

    Args:
        obs: (N, 3) masked depth points, metres, camera frame. model_pts: (M, 3) metres, model
            frame; normals: (M, 3) or None (all points then). R: (3, 3), t: (3,) metres.
        g: the graph config (``icp_max_corr_m``, ``icp_max_iter``, ``icp_start_corr_m``).
    Returns:
        (3,) float64 metres; ``t`` unchanged where fewer than 10 pairs are found.
    """
    R, t = np.asarray(R, np.float64), np.asarray(t, np.float64).copy()
    obs, model_pts = np.asarray(obs, np.float64), np.asarray(model_pts, np.float64)
    for r in icp_radii(g.icp_max_corr_m, g.icp_max_iter, g.icp_start_corr_m):
        pts = model_pts
        if normals is not None:
            facing = facing_camera(normals, model_pts, R, t)
            pts = model_pts[facing] if facing.sum() >= 10 else model_pts
        x = pts @ R.T + t
        d, j = cKDTree(x).query(obs, k=1, distance_upper_bound=r)
        ok = np.isfinite(d)
        if ok.sum() < 10:
            break
        step = (obs[ok] - x[j[ok]]).mean(axis=0)
        t = t + step
        if np.linalg.norm(step) < 1e-6 and r <= g.icp_max_corr_m:
            break
    return t


def aligned_translation(how: str, then_icp: bool, obs: np.ndarray, mask: np.ndarray, K: np.ndarray,
                        model_pts: np.ndarray, normals: np.ndarray | None, R: np.ndarray, t: np.ndarray,
                        diam_m: float, centre_m, g) -> np.ndarray:
    """``t_m2c`` aligned to the masked depth as ``model.t_align = how`` says, the rotation held.

    ``none``: ``t``; ``centroid`` / ``ray``: :func:`centroid_translation` (all axes / along the
    ray); ``surface``: :func:`surface_translation` from ``t``; ``ray_surface``: ``ray``, then
    ``surface`` (the surface fit reaches ``g.icp_start_corr_m`` at most, the ray's re-centring
    has no reach limit). Before ICP (``then_icp``) both ``*surface`` values are ``ray``.

    Args: as :func:`centroid_translation` (``centre_m`` (3,) metres, model frame) and ``g``, the
    graph config. Returns: (3,) float64 metres.
    """
    if how == "none":
        return np.asarray(t, np.float64)
    if how != "surface" or then_icp:
        t = centroid_translation(obs, mask, K, model_pts, normals, R, t, diam_m,
                                 along_ray=how != "centroid", centre_m=centre_m)
    if how.endswith("surface") and not then_icp:
        t = surface_translation(obs, model_pts, normals, R, t, g)
    return np.asarray(t, np.float64)


def refined_pose(out: dict, i: int, mask: np.ndarray, K: np.ndarray, depth_m: np.ndarray | None,
                 kp_model: np.ndarray, diam_m: float, model_pts: np.ndarray, cfg,
                 icp_ok: bool = True, model_nrm: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The refined pose of object ``i`` (arguments as :func:`final_pose`): the keypoint fit, then
    with depth ``model.t_align`` and ICP (``model.icp``; ``icp_ok=False`` skips it).

    ``t_align=surface`` fits the translation to the depth only where no ICP follows (ICP fits it,
    with the rotation; started from the surface fit instead of the ray's re-centring, the demo's
    ICP and verified passes scored 81.6 / 65.9 and 86.4 / 78.0 against 82.5 / 67.8 and 86.7 / 79.3):
    before ICP it re-centres along the ray as ``ray`` does."""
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
    need = depth_m is not None and (m.t_align != "none" or (icp_ok and m.icp))
    obs = depth_to_points(depth_m, K, mask)[0] if need else np.zeros((0, 3))
    then_icp = icp_ok and m.icp and len(obs) >= 10
    if len(obs) >= 10:
        t = aligned_translation(m.t_align, then_icp, obs, mask, K, model_pts, model_nrm, R, t, diam_m,
                                kp_model[-1], g)
    if then_icp:
        R, t = icp_to_depth(obs, model_pts, R, t, g, model_nrm)
    return np.asarray(R, np.float64), np.asarray(t, np.float64)


def icp_to_depth(obs: np.ndarray, model_pts: np.ndarray, R: np.ndarray, t: np.ndarray,
                 g, normals: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """ICP of the pose (R, t) against observed points obs (N, 3) metres camera frame, for the
    model points (M, 3) metres model frame; ``g`` the graph config (``icp_max_corr_m``,
    ``icp_max_iter``, ``icp_start_corr_m``, ``icp_visible``). Returns the refined
    (R_m2c (3, 3), t_m2c (3,)).

    With ``g.icp_visible`` and the model's normals (M, 3), the depth is matched only to the
    model points facing the camera, re-selected under the current pose in three rounds of a
    third of the iterations each: a pose too near the camera otherwise settles with the seen
    surface on the model's far side (the depth points are nearest to it)."""
    rounds = 3 if g.icp_visible and normals is not None else 1
    iters = max(int(g.icp_max_iter) // rounds, 1)
    for r in range(rounds):
        pts = model_pts
        if rounds > 1:
            facing = facing_camera(normals, model_pts, R, t)
            pts = model_pts[facing] if facing.sum() >= 10 else model_pts
        # Observed → model: every depth point finds its nearest model point, so the model's
        # hidden back side (absent from the depth) pulls nothing; then invert.
        Ri, ti = icp(obs, pts, R.T, -R.T @ t, g.icp_max_corr_m, iters,
                     start_corr_m=g.icp_start_corr_m if r == 0 else 0.0)
        R, t = Ri.T, -Ri.T @ ti
    return R, t
