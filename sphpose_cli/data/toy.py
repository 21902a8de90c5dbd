"""A tiny BOP dataset for tests and demos: three meshes, GT poses, a manifest, no images.

Objects (dataset order): ``toy_box`` (obj 1, 12×8×5 cm box), ``toy_cylinder`` (obj 2, radius
3 cm, height 10 cm; symmetric: continuous about z, discrete flip), ``toy_lshape`` (obj 3, an L
of two boxes). Each mesh is subdivided to a few hundred vertices, the ADD/ADD-S point set.

Written: ``models/obj_*.ply`` (mm) + ``models_info.json``, ``camera.json``,
``test/<scene>/scene_gt.json`` / ``scene_camera.json`` / ``scene_gt_info.json`` (visib 1.0, no
masks), and ``dataset.json`` with ``frame_lists.keyframe`` = every test frame in order (what the
YCB-Video converter keeps), and ``keyframe.txt`` (``SSSS/FFFFFF`` lines) at the root.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sphpose_cli.data.bop import (CameraInfo, GtInstance, object_info_from_points, write_camera_json,
                                  write_models_info, write_scene)
from sphpose_cli.data.manifest import Manifest, ManifestObject
from sphpose_cli.data.ply import PlyData, write_ply
from sphpose_cli.geometry.rotations import random_rotations
from sphpose_cli.utils.atomic import write_text

TOY_NAMES = ("toy_box", "toy_cylinder", "toy_lshape")
TOY_K = np.array([[572.4, 0.0, 320.0], [0.0, 573.6, 240.0], [0.0, 0.0, 1.0]])
TOY_SCENE0 = 48


def _toy_meshes() -> list[tuple[np.ndarray, np.ndarray]]:
    """(vertices (N, 3) metres, faces (M, 3)) of the three objects, centred at the origin."""
    import trimesh

    box = trimesh.creation.box(extents=(0.12, 0.08, 0.05)).subdivide().subdivide().subdivide()
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.10, sections=24).subdivide()
    a = trimesh.creation.box(extents=(0.10, 0.03, 0.03))
    b = trimesh.creation.box(extents=(0.03, 0.07, 0.03))
    b.apply_translation((-0.035, 0.05, 0.0))
    ell = trimesh.util.concatenate([a, b]).subdivide().subdivide().subdivide()
    ell.apply_translation(-ell.vertices.mean(axis=0))
    return [(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)) for m in (box, cyl, ell)]


def make_toy_dataset(root: str | Path, n_scenes: int = 2, n_images: int = 4, seed: int = 0) -> Path:
    """Write the toy BOP dataset under ``root`` and return ``root``.

    Args:
        root: output folder (created).
        n_scenes: test scenes, ids 48, 49, ...
        n_images: images per scene, im_ids 1..n_images; every object appears once per image.
        seed: RNG seed for the GT poses.
    """
    root = Path(root)
    rng = np.random.default_rng(seed)
    infos = []
    for k, (v, f) in enumerate(_toy_meshes()):
        obj_id = k + 1
        write_ply(root / "models" / f"obj_{obj_id:06d}.ply", PlyData(v * 1000.0, f))
        info = object_info_from_points(obj_id, TOY_NAMES[k], v)
        if TOY_NAMES[k] == "toy_cylinder":
            info.symmetries_continuous = [{"axis": [0.0, 0.0, 1.0], "offset": [0.0, 0.0, 0.0]}]
            info.symmetries_discrete = [np.diag([1.0, -1.0, -1.0, 1.0])]
        infos.append(info)
    write_models_info(root, infos)
    write_camera_json(root, TOY_K, 640, 480, 0.1)
    frames = []
    for s in range(n_scenes):
        scene = TOY_SCENE0 + s
        gt, cams, info = {}, {}, {}
        for im in range(1, n_images + 1):
            Rs = random_rotations(len(infos), rng)
            ts = np.stack([rng.uniform(-0.15, 0.15, len(infos)), rng.uniform(-0.1, 0.1, len(infos)),
                           rng.uniform(0.6, 1.2, len(infos))], axis=1)
            gt[im] = [GtInstance(o.obj_id, Rs[j], ts[j]) for j, o in enumerate(infos)]
            cams[im] = CameraInfo(TOY_K.copy(), 0.1)
            info[im] = [{"visib_fract": 1.0} for _ in infos]
            frames.append([scene, im])
        write_scene(root / "test" / f"{scene:06d}", gt, cams, info)
    Manifest(objects=[ManifestObject(o.obj_id, o.name, o.name == "toy_cylinder") for o in infos],
             name="toy", splits={"train": [], "val": [], "test": ["test"]},
             frame_lists={"keyframe": frames},
             model_frame="centred at the mesh's vertex mean (box, cylinder: their centres)",
             provenance={"generator": "sphpose_cli.data.toy.make_toy_dataset", "seed": seed}).save(root)
    write_text(root / "keyframe.txt", "".join(f"{s:04d}/{i:06d}\n" for s, i in frames))
    return root
