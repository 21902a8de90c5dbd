"""Turns about a model's near-symmetry axis, for hypothesis verification (ours, issue #13; inference only).

A mug is round but for its handle: every turn about its body's axis places nearly the same surface,
so the rotation head, and ICP (which is local), often get the axis right and the handle wrong
(session 28: the mini mug on held-out frames, ICP with ``model.twin_check``: the body axis within 15°
for 51–61 % of the instances, yet 20–39 % of all of them more than 30° off in all). Where the handle
is seen, depth tells the turns apart, so with ``model.hypothesis_axis_turns = n`` the verification
fits and scores the best-explained candidate turned by ``k · 2π / n`` about that axis too.

- :func:`near_symmetry_axis`: the model's bounding-box axis, and a point on it, about which every
  turn maps all but a small part of its surface onto itself (None for most shapes);
- :func:`axis_turn_candidates`: a pose's turns about it, each fitted.

Numpy float64, metres, model frame unless stated.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sphpose_cli.geometry.rotations import rotation_about

#: the share of the surface that must map onto itself under every turn (a handle may not)
SURFACE_QUANTILE = 0.8
#: ... within this many times the surface sampling's own spacing (at the same quantile)
SPACING_RATIO = 1.5
#: the turns checked: multiples of 45°
CHECK_TURNS = np.radians(np.arange(45.0, 360.0, 45.0))
#: the centre search's (step, half span) levels, in diameters, coarse to fine
_SEARCH = ((0.1, 0.5), (0.02, 0.1), (0.005, 0.02))
_SEARCH_POINTS = 600


def axis_rotation(axis: int, angle: float) -> np.ndarray:
    """(3, 3) the rotation by ``angle`` radians about the model's x (0), y (1) or z (2) axis."""
    return rotation_about("xyz"[axis], angle)


def _turn_spread(tree: cKDTree, pts: np.ndarray, axis: int, point: np.ndarray, angles) -> float:
    """The largest, over ``angles``, ``SURFACE_QUANTILE`` quantile of the distances from ``pts``
    turned about the line (``point``, axis) to the nearest surface point in ``tree``, metres."""
    return max(float(np.quantile(tree.query((pts - point) @ axis_rotation(axis, a).T + point)[0], SURFACE_QUANTILE))
               for a in angles)


def near_symmetry_axis(pts: np.ndarray, diameter_m: float) -> tuple[int, np.ndarray] | None:
    """The axis about which the model is round but for a small part (a mug's body, not its handle).

    For each bounding-box axis, the line parallel to it that a quarter turn moves the surface least
    is searched (coarse to fine over the plane across it, from the model origin); about that line
    every multiple of 45° (:data:`CHECK_TURNS`) must move :data:`SURFACE_QUANTILE` of the surface
    points within :data:`SPACING_RATIO` times the points' own spacing (the same quantile of each
    point's distance to its nearest neighbour) of the surface. Of the axes that pass, the one that
    fits best.

    Args:
        pts: (M, 3) surface points (M ≥ 10), metres, model frame; diameter_m: the model's diameter.
    Returns:
        ``(axis (0, 1, 2), point (3,) metres, model frame, on the line)`` or None. A body of
        revolution passes too (the caller skips objects scored as symmetric); a box, a drill, a
        clamp do not.
    """
    pts = np.asarray(pts, np.float64)
    if len(pts) < 10:
        return None
    tree = cKDTree(pts)
    spacing = float(np.quantile(tree.query(pts, k=2)[0][:, 1], SURFACE_QUANTILE))
    probe = pts[np.linspace(0, len(pts) - 1, min(len(pts), _SEARCH_POINTS)).round().astype(np.int64)]
    best: tuple[float, int, np.ndarray] | None = None
    for axis in range(3):
        i, j = [k for k in range(3) if k != axis]
        point = np.zeros(3)
        for step, span in _SEARCH:
            grid = np.arange(-span, span + 1e-9, step) * diameter_m
            trials = []
            for du in grid:
                for dv in grid:
                    p = point.copy()
                    p[i] += du
                    p[j] += dv
                    trials.append((_turn_spread(tree, probe, axis, p, [np.pi / 2]), p))
            point = min(trials, key=lambda x: x[0])[1]
        spread = _turn_spread(tree, pts, axis, point, CHECK_TURNS) / max(spacing, 1e-12)
        if spread <= SPACING_RATIO and (best is None or spread < best[0]):
            best = (spread, axis, point)
    return None if best is None else (best[1], best[2])


def axis_turn_candidates(pose: tuple[np.ndarray, np.ndarray], axis: tuple[int, np.ndarray], n: int,
                         obs: np.ndarray, model_pts: np.ndarray, fit) -> list:
    """The pose turned by ``k · 2π / n`` (k = 1 … n − 1) about the model's near-symmetry axis, each fitted.

    A model point ``p`` turned about the line (``c``, axis) is ``A (p − c) + c``; posed by (R, t) that
    is the pose ``(R A, t + R (c − A c))``, then ``fit(obs, model_pts, R, t)`` (ICP against the depth).

    Args:
        pose: ``(R_m2c (3, 3), t_m2c (3,) metres)``; axis: :func:`near_symmetry_axis`'s ``(axis, c)``;
            n: turns in a full circle (``model.hypothesis_axis_turns``; < 2: none); obs: (N, 3) observed
            points, metres, camera frame; model_pts: (M, 3) metres, model frame; fit: as in
            :func:`~sphpose_cli.model.hypotheses.verified_pose`.
    Returns:
        the ``n − 1`` fitted candidates ``(R, t)``.
    """
    R, t = (np.asarray(x, np.float64) for x in pose)
    k, c = axis
    out = []
    for step in range(1, max(int(n), 1)):
        A = axis_rotation(k, 2 * np.pi * step / n)
        out.append(fit(obs, model_pts, R @ A, t + R @ (c - A @ c)))
    return out
