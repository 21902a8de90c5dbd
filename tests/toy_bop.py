"""The one toy BOP dataset of the test suite (generated, seeded, a few kB to a few hundred kB).

:func:`make_toy_bop` writes ``models/`` (PLY in mm, ``models_info.json``), ``camera.json``,
``dataset.json`` (manifest with ``frame_lists.keyframe`` = every test frame in order) and
``keyframe.txt`` (``SSSS/FFFFFF`` lines), and per split ``scene_gt.json`` /
``scene_camera.json`` / ``scene_gt_info.json``; with ``render=True`` also ``rgb/`` (flat colours
per object), 16-bit ``depth/`` (0.1 mm units) and ``mask_visib/``, so that training runs on it.

Two object sets:

- :data:`BOXES` (the engine tests, 64x48 images): boxes ``box1`` (6x4x3 cm), ``box2`` (5 cm cube,
  flagged symmetric), ``box3`` (8x2x2 cm), 0.35-0.5 m from the camera.
- :data:`SOLIDS` (the evaluator tests, 640x480, no images): ``toy_box`` (obj 1, 12x8x5 cm),
  ``toy_cylinder`` (obj 2, radius 3 cm, height 10 cm; symmetric: continuous about z, discrete
  flip), ``toy_lshape`` (obj 3, an L of two boxes); subdivided to a few hundred vertices (the
  ADD/ADD-S point sets), 0.6-1.2 m from the camera.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from sphpose_cli.data.bop import (CameraInfo, GtInstance, gt_info_from_masks, object_info_from_points,
                                  write_camera_json, write_models_info, write_scene)
from sphpose_cli.data.images import metres_to_depth, write_mask, write_rgb, write_u16
from sphpose_cli.data.manifest import Manifest, ManifestObject
from sphpose_cli.data.ply import PlyData, write_ply
from sphpose_cli.engine.overlay import silhouette
from sphpose_cli.geometry.rotations import random_rotations
from sphpose_cli.utils.atomic import write_text

Mesh = tuple[np.ndarray, np.ndarray]  # vertices (N, 3) float64 metres, faces (M, 3) int64


@dataclass(frozen=True)
class ToySet:
    """An object set: meshes by obj_id, names, symmetric flags, camera and pose ranges."""

    meshes: Callable[[], dict[int, Mesh]]
    names: dict[int, str]
    symmetric: frozenset
    K: np.ndarray
    size: tuple[int, int]                 # (W, H) pixels
    t_low_m: tuple[float, float, float]   # uniform translation range, camera frame
    t_high_m: tuple[float, float, float]


def box_mesh(sx: float, sy: float, sz: float) -> Mesh:
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * [sx, sy, sz] / 2
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, f


def _boxes() -> dict[int, Mesh]:
    return {1: box_mesh(0.06, 0.04, 0.03), 2: box_mesh(0.05, 0.05, 0.05), 3: box_mesh(0.08, 0.02, 0.02)}


def _solids() -> dict[int, Mesh]:
    import trimesh

    box = trimesh.creation.box(extents=(0.12, 0.08, 0.05)).subdivide().subdivide().subdivide()
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.10, sections=24).subdivide()
    a = trimesh.creation.box(extents=(0.10, 0.03, 0.03))
    b = trimesh.creation.box(extents=(0.03, 0.07, 0.03))
    b.apply_translation((-0.035, 0.05, 0.0))
    ell = trimesh.util.concatenate([a, b]).subdivide().subdivide().subdivide()
    ell.apply_translation(-ell.vertices.mean(axis=0))
    return {k + 1: (np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64))
            for k, m in enumerate((box, cyl, ell))}


BOXES = ToySet(_boxes, {1: "box1", 2: "box2", 3: "box3"}, frozenset({2}),
               np.array([[60.0, 0, 32.0], [0, 60.0, 24.0], [0, 0, 1]]), (64, 48),
               (-0.06, -0.04, 0.35), (0.06, 0.04, 0.5))
SOLIDS = ToySet(_solids, {1: "toy_box", 2: "toy_cylinder", 3: "toy_lshape"}, frozenset({2}),
                np.array([[572.4, 0.0, 320.0], [0.0, 573.6, 240.0], [0.0, 0.0, 1.0]]), (640, 480),
                (-0.15, -0.1, 0.6), (0.15, 0.1, 1.2))
K_TOY = BOXES.K
COLOURS = {1: (200, 40, 40), 2: (40, 200, 60), 3: (50, 60, 220)}


def make_toy_bop(root: str | Path, obj_ids=(1, 2), train_scenes: int = 2, train_images: int = 5,
                 test_scenes: int = 1, test_images: int = 3, seed: int = 0, name: str = "toy",
                 objects: ToySet = BOXES, render: bool = True, first_scene: int = 0,
                 first_image: int = 0) -> Path:
    """Write a toy BOP dataset under ``root`` (see the module docstring) and return ``root``.

    Args:
        obj_ids: which objects of ``objects``; each appears once in every image.
        train_scenes / train_images, test_scenes / test_images: scenes per split, images per scene.
        render: write rgb, depth and visible masks (False: annotations only, visib_fract 1.0).
        first_scene, first_image: the first scene id and image id of each split.
    """
    root = Path(root)
    rng = np.random.default_rng(seed)
    all_meshes = objects.meshes()
    meshes = {i: all_meshes[i] for i in obj_ids}
    W, H = objects.size
    K = objects.K
    infos = []
    for i, (v, f) in meshes.items():
        write_ply(root / "models" / f"obj_{i:06d}.ply", PlyData(v * 1000.0, f))
        info = object_info_from_points(i, objects.names[i], v)
        if objects is SOLIDS and i == 2:  # the cylinder: continuous about z, a discrete flip
            info.symmetries_continuous = [{"axis": [0.0, 0.0, 1.0], "offset": [0.0, 0.0, 0.0]}]
            info.symmetries_discrete = [np.diag([1.0, -1.0, -1.0, 1.0])]
        infos.append(info)
    write_models_info(root, infos)
    write_camera_json(root, K, W, H, 0.1)
    keyframes = []
    for split, scenes, n_im in (("train", train_scenes, train_images), ("test", test_scenes, test_images)):
        for sc in range(first_scene, first_scene + scenes):
            gts, cams, gtinfo = {}, {}, {}
            d = root / split / f"{sc:06d}"
            for im in range(first_image, first_image + n_im):
                Rs = random_rotations(len(obj_ids), rng)
                ts = rng.uniform(objects.t_low_m, objects.t_high_m, (len(obj_ids), 3))
                inst = [GtInstance(o, Rs[j], ts[j]) for j, o in enumerate(obj_ids)]
                gts[im], cams[im] = inst, CameraInfo(K.copy(), 0.1)
                gtinfo[im] = _render(d, im, inst, meshes, K, (H, W), rng) if render else \
                    [{"visib_fract": 1.0} for _ in inst]
                if split == "test":
                    keyframes.append([sc, im])
            write_scene(d, gts, cams, gtinfo)
    Manifest([ManifestObject(i, objects.names[i], i in objects.symmetric) for i in obj_ids], name=name,
             splits={"train": ["train"], "test": ["test"]}, frame_lists={"keyframe": keyframes},
             model_frame="centred at the mesh's vertex mean",
             provenance={"generator": "tests/toy_bop.py make_toy_bop", "seed": seed}).save(root)
    write_text(root / "keyframe.txt", "".join(f"{s:04d}/{i:06d}\n" for s, i in keyframes))
    return root


def _render(d: Path, im: int, inst: list[GtInstance], meshes: dict[int, Mesh], K, hw, rng) -> list[dict]:
    """Flat-coloured rgb, depth (far objects first) and visible masks of one image; its gt_info."""
    H, W = hw
    rgb = np.full((H, W, 3), 90, np.uint8) + rng.integers(0, 20, (H, W, 3)).astype(np.uint8)
    depth = np.zeros((H, W), np.float64)
    full = [silhouette(meshes[g.obj_id][0], g.R_m2c, g.t_m2c, K, (H, W), meshes[g.obj_id][1]) for g in inst]
    owner = -np.ones((H, W), int)
    for j in sorted(range(len(inst)), key=lambda j: -inst[j].t_m2c[2]):  # far first
        owner[full[j]] = j
        rgb[full[j]] = COLOURS[inst[j].obj_id]
        depth[full[j]] = inst[j].t_m2c[2]
    write_rgb(d / "rgb" / f"{im:06d}.png", rgb)
    write_u16(d / "depth" / f"{im:06d}.png", metres_to_depth(depth, 0.1))
    info = []
    for j in range(len(inst)):
        vis = owner == j
        write_mask(d / "mask_visib" / f"{im:06d}_{j:06d}.png", vis)
        info.append(gt_info_from_masks(full[j], vis))
    return info


def make_solids_bop(root: str | Path, n_scenes: int = 2, n_images: int = 4, seed: int = 0) -> Path:
    """The evaluator's toy: :data:`SOLIDS`, test scenes 48, 49, ... with im_ids 1..n_images, no images."""
    return make_toy_bop(root, obj_ids=(1, 2, 3), train_scenes=0, test_scenes=n_scenes, test_images=n_images,
                        seed=seed, objects=SOLIDS, render=False, first_scene=48, first_image=1)
