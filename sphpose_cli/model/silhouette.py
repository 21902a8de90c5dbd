"""The translation fitted to the mask without depth (``model.rgb_translation=silhouette``; ours, issue #13).

On the RGB-only path the depth of an object comes from its apparent size: the size prior
``fx · diameter / box side`` and the baseline head's learned correction, which learns slowly and
is thrown far off by a mask whose box is wrong. With the rotation ``R`` held, the model's
projected silhouette under ``t`` should cover the object's mask and nothing else: this fits
``t`` to it, searching the depth along the ray through the pose's centre (coarse to fine, on
a log scale) and, at each depth, the image-plane shift (an exhaustive cross-correlation over
shifts up to ``max_shift`` of the mask's box side).

The score of a silhouette ``S`` against the mask ``M``, over the other pixels split into the
segmentation's foreground ``F`` (other objects: possible occluders) and the background::

    score = 2 |S ∩ M| − |S ∩ background| − occluder_weight · |S ∩ (F \\ M)| − |M|

which is ``|M|`` where ``S = M`` and lower for a silhouette too large (it spills over the
background) or too small (it leaves mask pixels uncovered); a silhouette over a neighbouring
object costs only ``occluder_weight`` a pixel, since that object may hide this one.

The silhouette is drawn from the model's surface points (:func:`rasterise`: every pixel a point
falls in, closed; it covers pixels the outline only grazes and, where the points are sparser than
the pixels, keeps holes the closing leaves: at the mini camera and 0.8 m its area is 8 % short of
the mesh's (the print box's 2,000 points) to 8 % over it (the clamp's thin arms), a few per cent of
the depth) or, given the mesh's triangles, by the renderers' own rule (:func:`rasterise_mesh`: the
pixels whose centre the projected mesh covers; ``model.silhouette_raster=mesh``, session 31).
Numpy float64; metres, pixels.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_closing
from scipy.signal import fftconvolve

from sphpose_cli.geometry.camera import project


def rasterise(uv: np.ndarray, shape: tuple[int, int], origin: tuple[int, int]) -> np.ndarray:
    """Points' pixels as a closed silhouette.

    Args:
        uv: (N, 2) pixels (column, row), image frame; shape: (h, w) of the window;
            origin: (row, column) of the window's top-left pixel in the image.
    Returns:
        (h, w) bool: the pixels hit by a point, closed by a 3 × 3 square (the holes a finite
        sample of the surface leaves).
    """
    h, w = shape
    c = np.rint(uv[:, 0]).astype(np.int64) - origin[1]
    r = np.rint(uv[:, 1]).astype(np.int64) - origin[0]
    ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    out = np.zeros((h, w), bool)
    out[r[ok], c[ok]] = True
    return binary_closing(out, np.ones((3, 3), bool), border_value=0) | out


def rasterise_mesh(uv: np.ndarray, faces: np.ndarray, shape: tuple[int, int], origin: tuple[int, int]) -> np.ndarray:
    """A mesh's silhouette by the pixel-centre rule (the renderers' rule: one ray per pixel centre).

    Scan lines: for every triangle and every pixel row its span crosses, the columns whose centres
    lie between the row's crossings of the triangle's edges (edges included), accumulated as +1 / −1
    at the ends of the run and summed along the row.

    Args:
        uv: (V, 2) float pixels (column, row) of the vertices, image frame; faces: (F, 3) int
            vertex indices; shape: (h, w) of the window; origin: (row, column) of its top-left pixel.
    Returns:
        (h, w) bool: the pixels whose centre lies in a projected triangle.
    """
    h, w = shape
    tri = np.asarray(uv, np.float64)[np.asarray(faces, np.int64)] - np.array([origin[1], origin[0]], np.float64)
    ys = tri[:, :, 1]
    r_lo = np.maximum(np.ceil(ys.min(1) - 1e-9), 0).astype(np.int64)
    r_hi = np.minimum(np.floor(ys.max(1) + 1e-9), h - 1).astype(np.int64)
    n = np.maximum(r_hi - r_lo + 1, 0)
    out = np.zeros((h, w), bool)
    if n.sum() == 0:
        return out
    f = np.repeat(np.arange(len(tri)), n)                     # one entry per (triangle, row it crosses)
    row = r_lo[f] + np.arange(len(f)) - np.repeat(np.cumsum(n) - n, n)
    x0, y0 = tri[:, :, 0], ys
    x1, y1 = np.roll(x0, -1, 1), np.roll(y0, -1, 1)           # (F, 3): edge k runs vertex k → k + 1
    dy = y1 - y0
    slope = np.where(np.abs(dy) < 1e-12, 0.0, (x1 - x0) / np.where(np.abs(dy) < 1e-12, 1.0, dy))
    e_lo, e_hi = np.minimum(y0, y1) - 1e-9, np.maximum(y0, y1) + 1e-9
    e_lo[np.abs(dy) < 1e-12] = np.inf                         # an edge along a row: its ends are the other
    y = row.astype(np.float64)[:, None]                       # edges' ends, crossed there at t = 0 or 1
    x = x0[f] + (y - y0[f]) * slope[f]
    on = (y >= e_lo[f]) & (y <= e_hi[f])                      # the row crosses edge k here
    lo_x = np.where(on, x, np.inf).min(1)
    hi_x = np.where(on, x, -np.inf).max(1)
    c_lo = np.maximum(np.ceil(lo_x - 1e-9), 0)
    c_hi = np.minimum(np.floor(hi_x + 1e-9), w - 1)
    run = c_lo <= c_hi                                        # (False where the row met no edge: ±inf)
    row, c_lo, c_hi = row[run], c_lo[run].astype(np.int64), c_hi[run].astype(np.int64)
    diff = np.bincount(row * (w + 1) + c_lo, minlength=h * (w + 1)) \
        - np.bincount(row * (w + 1) + c_hi + 1, minlength=h * (w + 1))
    return np.cumsum(diff.reshape(h, w + 1)[:, :w], 1) > 0


def _weights(mask: np.ndarray, fg: np.ndarray | None, occluder_weight: float) -> np.ndarray:
    """(H, W) per-pixel gain of a silhouette pixel: +2 on the mask, −occluder_weight on the
    other objects' foreground, −1 on the background."""
    w = np.full(mask.shape, -1.0)
    if fg is not None:
        w[fg & ~mask] = -float(occluder_weight)
    w[mask] = 2.0
    return w


def silhouette_score(sil: np.ndarray, weights: np.ndarray, max_shift: int) -> tuple[float, float, float]:
    """The best score of a silhouette over image-plane shifts.

    Args:
        sil: (h, w) bool silhouette in a window; weights: (h + 2 s, w + 2 s) the pixel gains of
            the same window padded by ``s = max_shift`` on every side (:func:`_weights`).
    Returns:
        (score without the constant −|M|, d_row, d_col): the silhouette moved by (d_row, d_col)
        pixels, |d| ≤ max_shift, scores best; the shift to a fraction of a pixel (the vertex of
        the parabola through the best integer shift and its two neighbours, per axis).
    """
    if not sil.any():
        return -np.inf, 0.0, 0.0
    corr = fftconvolve(weights, sil[::-1, ::-1].astype(np.float64), mode="valid")   # (2s+1, 2s+1)
    i, j = divmod(int(np.argmax(corr)), corr.shape[1])
    return float(corr[i, j]), i - max_shift + _vertex(corr[:, j], i), j - max_shift + _vertex(corr[i], j)


def _vertex(f: np.ndarray, k: int) -> float:
    """The offset in [−0.5, 0.5] of the maximum of the parabola through f[k − 1], f[k], f[k + 1]
    (0 at the ends of f or where f is flat there)."""
    if k == 0 or k == len(f) - 1:
        return 0.0
    a, b, c = f[k - 1], f[k], f[k + 1]
    den = a - 2 * b + c
    return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) if den < 0 else 0.0


def silhouette_translation(mask: np.ndarray, K: np.ndarray, model_pts: np.ndarray, R: np.ndarray,
                           t: np.ndarray, fg: np.ndarray | None = None, z_range: float = 0.5,
                           steps: int = 11, rounds: int = 3, max_shift: float = 0.3,
                           occluder_weight: float = 0.25, faces: np.ndarray | None = None
                           ) -> tuple[np.ndarray, float]:
    """``t_m2c`` fitted to the mask with ``R`` held.

    Args:
        mask: (H, W) bool, the object's mask; K: (3, 3); model_pts: (M, 3) metres, model frame
            (surface samples); R: (3, 3) ``R_m2c``; t: (3,) metres, the start (``t_z > 0``);
        fg: (H, W) bool, the segmentation's foreground (any object), or None (all but the mask
            is background).
        z_range: the depths searched are ``t_z · e^u``, ``|u| ≤ z_range``; steps: depths per round;
        rounds: each round searches ``steps`` depths along the ray through the previous round's
            best pose (its shift applied), over ± one of that round's steps;
        max_shift: the largest image-plane shift searched, a fraction of the mask box's side;
        occluder_weight: the cost of a silhouette pixel on another object (see the module);
        faces: (F, 3) int, the mesh's triangles, ``model_pts`` then its vertices: the silhouette
            is the mesh's by the pixel-centre rule (:func:`rasterise_mesh`); None: the points'
            pixels, closed (:func:`rasterise`).
    Returns:
        (t (3,) metres, score ``/ |M|`` in (−∞, 1]: 1 where the silhouette is the mask); the
        start unchanged (score −inf) when the mask is empty or the start is behind the camera.
    """
    mask = np.asarray(mask, bool)
    t = np.asarray(t, np.float64)
    rows, cols = np.nonzero(mask)
    if len(rows) == 0 or t[2] <= 1e-6:
        return t.copy(), -np.inf
    side = max(rows.max() - rows.min(), cols.max() - cols.min()) + 1
    s = max(int(np.ceil(max_shift * side)), 1)
    pts = np.asarray(model_pts, np.float64) @ np.asarray(R, np.float64).T
    H, W = mask.shape
    # The gains, padded by 2 s + 2 with 0 (beyond the image: unknown). A silhouette pixel more than s
    # outside the image stays outside it at every shift searched, so such points are dropped.
    pad = 2 * s + 2
    gains = np.zeros((H + 2 * pad, W + 2 * pad))
    gains[pad:pad + H, pad:pad + W] = _weights(mask, fg, occluder_weight)

    def score(tz: np.ndarray) -> tuple[float, float, float]:
        """The silhouette of ``(R, tz)`` on its own box (one pixel of margin) against the gains there."""
        uv = project(pts + tz, K) + pad
        if faces is None:                   # the points' pixels: those that stay within s of the image
            uv = np.rint(uv)
            uv = uv[((uv >= pad - s) & (uv < np.array([W, H]) + pad + s)).all(1)]
            if not len(uv):
                return -np.inf, 0.0, 0.0
            lo, hi = uv.min(0).astype(np.int64) - 1, uv.max(0).astype(np.int64) + 1
        else:                               # the mesh's box, cut to the same reach
            lo = np.maximum(np.floor(uv.min(0)).astype(np.int64) - 1, pad - s)
            hi = np.minimum(np.ceil(uv.max(0)).astype(np.int64) + 1, np.array([W, H]) + pad + s - 1)
            if (hi < lo).any():
                return -np.inf, 0.0, 0.0
        (c0, r0), (c1, r1) = lo, hi
        shape, origin = (r1 - r0 + 1, c1 - c0 + 1), (r0, c0)
        sil = rasterise(uv, shape, origin) if faces is None else rasterise_mesh(uv, faces, shape, origin)
        return silhouette_score(sil, gains[r0 - s:r1 + s + 1, c0 - s:c1 + s + 1], s)

    base, span, best = t.copy(), float(z_range), -np.inf
    for _ in range(max(int(rounds), 1)):
        us = np.linspace(-span, span, max(int(steps), 2))
        found = None
        for u in us:
            tz = base * np.exp(u)               # along the ray through the round's start
            sc, dr, dc = score(tz)
            if sc > best:
                best, found = sc, (tz, dr, dc)
        if found is None:                       # no depth of this round beat the last round's
            break
        tz, dr, dc = found
        base = tz + np.array([dc * tz[2] / K[0, 0], dr * tz[2] / K[1, 1], 0.0])
        span = us[1] - us[0]
    if not np.isfinite(best):
        return t.copy(), -np.inf
    return base, (best - mask.sum()) / mask.sum()


def silhouette_verified_pose(R: np.ndarray, t: np.ndarray, score: float, R_hyp: np.ndarray, mask: np.ndarray,
                             K: np.ndarray, model_pts: np.ndarray,
                             fg: np.ndarray | None = None, faces: np.ndarray | None = None
                             ) -> tuple[np.ndarray, np.ndarray, int]:
    """Rotation hypotheses verified by the mask (``model.hypotheses > 1`` without depth; ours).

    Each hypothesis's translation is fitted to the mask (:func:`silhouette_translation` from ``t``)
    and the pose whose silhouette explains the mask best is kept, the pipeline's included: what
    the depth's fitness does on the RGB-D path (``model/hypotheses.py``), done by the silhouette,
    so a rotation the spherical head ranked second but whose outline is the object's wins.

    Args:
        R: (3, 3), t: (3,) metres, the pipeline's pose with its translation fitted to the mask,
            and ``score``, that fit's (:func:`silhouette_translation`'s second value);
        R_hyp: (k, 3, 3) ``R_m2c`` hypotheses (the head's top cells); mask, K, model_pts, fg, faces: as
            :func:`silhouette_translation`.
    Returns:
        ``(R, t, index)``: the kept pose; index 0 the pipeline's (also on ties), ``j ≥ 1`` hypothesis ``j − 1``.
    """
    best = (np.asarray(R, np.float64), np.asarray(t, np.float64), float(score))
    pick = 0
    for j, Rj in enumerate(R_hyp, start=1):
        Rj = np.asarray(Rj, np.float64)
        tj, sj = silhouette_translation(mask, K, model_pts, Rj, t, fg=fg, faces=faces)
        if sj > best[2]:
            best, pick = (Rj, tj, sj), j
    return best[0], best[1], pick
