"""The built-in object set: procedural YCB-sized meshes (5-25 cm) with true symmetries.

| name        | size (cm)        | symmetry (model frame)                                  |
|-------------|------------------|---------------------------------------------------------|
| bowl        | 16 x 16 x 5.5    | continuous about z                                      |
| can         | 7 x 7 x 11       | continuous about z (no label; lid differs from bottom)  |
| block       | 6 x 6 x 15       | discrete: the 7 non-identity rotations of a square prism (D4) |
| foam_brick  | 5 x 7.5 x 6      | discrete: 180 deg about x, y, z (D2)                   |
| clamp       | 16 x 11.5 x 2.5  | discrete: 180 deg about z (a Z-shaped two-jaw clamp)   |
| print_box   | 16 x 6 x 21      | none: each face carries its own printed texture        |
| drill       | 16 x 5 x 17      | none: chuck, trigger and battery break every symmetry  |
| mug         | 11 x 8 x 9.5     | none listed (symmetric=false): the handle, when hidden by the cup, makes views ambiguous |

Symmetric objects are symmetric in shape and colour (colours depend only on quantities the
symmetry keeps); every model is centred on its bounding box. Each :class:`Mesh` carries
``meta["symmetries_discrete"]`` (list of (4, 4), t in metres), ``meta["symmetries_continuous"]``
(list of {"axis", "offset" (metres)}) and ``meta["symmetric"]`` (the ADD(-S) flag).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from sphpose_cli.data.synthetic.mesh import Mesh, concatenate
from sphpose_cli.data.synthetic.primitives import box_mesh, revolve, tube_arc
from sphpose_cli.geometry.rotations import rotation_about

N_SEG = 64  # ring resolution of revolved objects (sag at r = 8 cm: 0.1 mm)


def _c(*rgb) -> np.ndarray:
    return np.array(rgb, dtype=np.uint8)


def _centre(mesh: Mesh) -> Mesh:
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    mesh.vertices = mesh.vertices - (lo + hi) / 2
    return mesh


def _sym4(R: np.ndarray) -> np.ndarray:
    S = np.eye(4)
    S[:3, :3] = R
    return S


def _with_meta(mesh: Mesh, name: str, disc=(), cont=(), symmetric: bool | None = None) -> Mesh:
    mesh.name = name
    mesh.meta = {"symmetries_discrete": [_sym4(R) for R in disc],
                 "symmetries_continuous": [dict(c) for c in cont],
                 "symmetric": bool(disc or cont) if symmetric is None else symmetric}
    return mesh


_Z_AXIS = {"axis": np.array([0.0, 0.0, 1.0]), "offset": np.zeros(3)}


def make_bowl() -> Mesh:
    R, H, th, foot = 0.08, 0.055, 0.004, 0.035
    t = np.linspace(0, np.pi / 2, 12)
    outer = np.stack([foot + (R - foot) * np.sin(t), H * (1 - np.cos(t))], 1)
    inner = np.stack([foot + (R - th - foot) * np.sin(t), th + (H - th) * (1 - np.cos(t))], 1)[::-1]
    out_c, in_c, rim_c = _c(40, 90, 170), _c(235, 225, 200), _c(200, 60, 40)
    prof = [np.array([[0.0, 0.0]]), outer, outer[-1:], np.array([[R - th, H]]), np.array([[R - th, H]]),
            inner, np.array([[0.0, th]])]
    cols = [out_c[None], np.tile(out_c, (len(outer), 1)), rim_c[None], rim_c[None], in_c[None],
            np.tile(in_c, (len(inner), 1)), in_c[None]]
    m = revolve(np.concatenate(prof), np.concatenate(cols), N_SEG)
    return _with_meta(_centre(m), "bowl", cont=[_Z_AXIS])


def make_can() -> Mesh:
    r, H, lip, rec = 0.035, 0.11, 0.003, 0.004
    side, base, lid, ring = _c(150, 160, 175), _c(90, 95, 105), _c(205, 205, 210), _c(60, 60, 70)
    zs = np.linspace(0, H, 6)
    prof = [[0, 0], [r, 0], [r, 0]] + [[r, z] for z in zs] + [[r, H], [r - lip, H], [r - lip, H],
                                                                [r - lip, H - rec], [r - lip, H - rec], [0, H - rec]]
    cols = [base, base, side] + [side] * len(zs) + [ring, ring, lid, lid, lid, lid]
    m = revolve(np.array(prof, dtype=np.float64), np.array(cols), N_SEG)
    return _with_meta(_centre(m), "can", cont=[_Z_AXIS])


def make_block() -> Mesh:
    end, side = _c(190, 140, 80), _c(215, 170, 110)
    m = box_mesh((0.06, 0.06, 0.15), [side, side, side, side, end, end], segments=(3, 3, 6))
    disc = [rotation_about("z", a) for a in (np.pi / 2, np.pi, 3 * np.pi / 2)]
    flip = rotation_about("x", np.pi)
    disc += [R @ flip for R in [np.eye(3)] + disc]
    return _with_meta(m, "block", disc=disc)


def make_foam_brick() -> Mesh:
    a, b, c = _c(200, 40, 40), _c(170, 30, 30), _c(230, 70, 60)
    m = box_mesh((0.05, 0.075, 0.06), [a, a, b, b, c, c], segments=(2, 3, 3))
    return _with_meta(m, "foam_brick", disc=[rotation_about(ax, np.pi) for ax in "xyz"])


def make_clamp() -> Mesh:
    bar_c, jaw_c, pad_c = _c(230, 120, 20), _c(245, 150, 40), _c(30, 30, 30)
    L, w, jaw = 0.16, 0.025, 0.06
    parts = [box_mesh((L, w, w), [bar_c] * 6, (8, 1, 1))]
    for s in (1, -1):
        x, y = s * (L / 2 - w / 2), s * (jaw / 2 - w / 2)
        parts.append(box_mesh((w, jaw, w), [jaw_c] * 6, (1, 3, 1), center=(x, y, 0)))
        parts.append(box_mesh((w * 0.8, 0.01, w * 0.8), [pad_c] * 6, (1, 1, 1),
                              center=(x, s * (jaw - w / 2 + 0.005), 0)))
    m = concatenate(parts)
    return _with_meta(_centre(m), "clamp", disc=[rotation_about("z", np.pi)])


def print_texture(size: int = 128) -> np.ndarray:
    """The print box's texture atlas: (2*size, 3*size, 3) uint8, a different design per face."""
    import cv2

    tex = np.zeros((2 * size, 3 * size, 3), np.uint8)
    designs = [("FRONT", (200, 30, 30)), ("BACK", (30, 120, 200)), ("LEFT", (240, 200, 40)),
               ("RIGHT", (40, 160, 60)), ("TOP", (140, 60, 160)), ("BASE", (90, 90, 90))]
    for k, (text, bg) in enumerate(designs):
        x0, y0 = (k % 3) * size, (k // 3) * size
        cell = np.full((size, size, 3), bg, np.uint8)
        cv2.putText(cell, text, (6, size // 2), cv2.FONT_HERSHEY_SIMPLEX, size / 200, (255, 255, 255), 2)
        cv2.rectangle(cell, (4, 4), (4 + size // 4, 4 + size // 6), (255, 255, 255), -1)  # corner badge
        pts = np.array([[size - 10, size - 10], [size - 10 - size // 3, size - 10], [size - 10, size - 10 - size // 4]])
        cv2.fillPoly(cell, [pts.astype(np.int32)], (20, 20, 20))
        cv2.circle(cell, (size // 3 + 8 * k, 3 * size // 4), size // 10, (250, 250, 250), -1)
        tex[y0:y0 + size, x0:x0 + size] = cell
    return tex


def make_print_box() -> Mesh:
    m = box_mesh((0.16, 0.06, 0.21), None, segments=(4, 2, 5), atlas=(3, 2))
    m.texture = print_texture()
    return _with_meta(m, "print_box")


def make_drill() -> Mesh:
    body_c, dark, chuck_c, trig_c = _c(240, 190, 30), _c(35, 35, 35), _c(150, 150, 155), _c(200, 30, 30)
    body = revolve(np.array([[0, 0], [0.025, 0], [0.025, 0], [0.025, 0.12], [0.025, 0.12], [0, 0.12]]),
                   np.array([dark, dark, body_c, body_c, body_c, body_c]), 32)
    body.vertices = body.vertices @ rotation_about("y", np.pi / 2).T + np.array([-0.06, 0, 0.13])
    chuck = revolve(np.array([[0, 0], [0.013, 0], [0.013, 0.05], [0.006, 0.05], [0, 0.05]]),
                    np.array([chuck_c] * 5), 24)
    chuck.vertices = chuck.vertices @ rotation_about("y", np.pi / 2).T + np.array([0.06, 0, 0.13])
    parts = [body, chuck,
             box_mesh((0.035, 0.04, 0.10), [body_c] * 6, (1, 1, 3), center=(-0.03, 0, 0.06)),
             box_mesh((0.075, 0.05, 0.03), [dark] * 6, (2, 1, 1), center=(-0.025, 0, 0.0)),
             box_mesh((0.01, 0.012, 0.025), [trig_c] * 6, (1, 1, 1), center=(-0.008, 0, 0.095))]
    return _with_meta(_centre(concatenate(parts)), "drill")


def make_mug() -> Mesh:
    r, H, th = 0.04, 0.095, 0.004
    col, inside = _c(190, 40, 50), _c(230, 220, 215)
    zs = np.linspace(0, H, 8)
    prof = [[0, 0], [r, 0]] + [[r, z] for z in zs] + [[r - th, H], [r - th, H]] + \
        [[r - th, z] for z in zs[::-1] if z >= th] + [[r - th, th], [0, th]]
    cols = [col, col] + [col] * len(zs) + [col, inside] + [inside] * int(np.sum(zs >= th)) + [inside, inside]
    cup = revolve(np.array(prof, dtype=np.float64), np.array(cols), N_SEG)
    handle = tube_arc((r - 0.002, 0, H / 2), 0.03, 0.006, -np.pi / 2, np.pi / 2, col)
    return _with_meta(_centre(concatenate([cup, handle])), "mug", symmetric=False)


CATALOGUE: dict[str, Callable[[], Mesh]] = {
    "bowl": make_bowl, "can": make_can, "block": make_block, "foam_brick": make_foam_brick,
    "clamp": make_clamp, "print_box": make_print_box, "drill": make_drill, "mug": make_mug,
}


def build_objects(names: list[str]) -> list[Mesh]:
    """Build the named built-in objects (metres, model frame, meta set), in the given order."""
    unknown = [n for n in names if n not in CATALOGUE]
    if unknown:
        raise KeyError(f"unknown built-in objects {unknown}; have {sorted(CATALOGUE)}")
    return [CATALOGUE[n]() for n in names]
