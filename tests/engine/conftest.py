"""Engine test fixtures: a tiny rendered BOP dataset and a stand-in network with the contract's
interface (``forward(batch)`` → losses, ``predict(rgb, depth, K, gt_instances)`` → detections),
so that the training engine is tested on its own."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from sphpose_cli.data.bop import CameraInfo, GtInstance, gt_info_from_masks, object_info_from_points
from sphpose_cli.data.bop import write_camera_json, write_models_info, write_scene
from sphpose_cli.data.images import metres_to_depth, write_mask, write_rgb, write_u16
from sphpose_cli.data.manifest import Manifest, ManifestObject
from sphpose_cli.data.ply import PlyData, write_ply
from sphpose_cli.engine.overlay import silhouette
from sphpose_cli.engine.runconfig import Factory
from sphpose_cli.geometry.rotations import random_rotations

W, H = 64, 48
K_TOY = np.array([[60.0, 0, 32.0], [0, 60.0, 24.0], [0, 0, 1]])
COLOURS = {1: (200, 40, 40), 2: (40, 200, 60), 3: (50, 60, 220)}


def _box(sx, sy, sz):
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * [sx, sy, sz] / 2
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, f


def make_toy_bop(root: Path, obj_ids=(1, 2), train_scenes=2, train_images=5, test_images=3, seed=0,
                 name="toy") -> Path:
    """A BOP folder (64x48) with box objects: rgb, 16-bit depth (0.1 mm units), visible masks, gt_info."""
    rng = np.random.default_rng(seed)
    shapes = {1: (0.06, 0.04, 0.03), 2: (0.05, 0.05, 0.05), 3: (0.08, 0.02, 0.02)}
    meshes, infos = {}, []
    for i in obj_ids:
        v, f = _box(*shapes[i])
        meshes[i] = (v, f)
        write_ply(root / "models" / f"obj_{i:06d}.ply", PlyData(v * 1000.0, f))
        infos.append(object_info_from_points(i, f"box{i}", v))
    write_models_info(root, infos)
    write_camera_json(root, K_TOY, W, H, 0.1)
    Manifest([ManifestObject(i, f"box{i}", i == 2) for i in obj_ids], name=name,
             splits={"train": ["train"], "test": ["test"]}).save(root)
    for split, scenes, n_im in (("train", train_scenes, train_images), ("test", 1, test_images)):
        for sc in range(scenes):
            gts, cams, gtinfo = {}, {}, {}
            d = root / split / f"{sc:06d}"
            for im in range(n_im):
                Rs = random_rotations(len(obj_ids), rng)
                inst = [GtInstance(o, Rs[j], np.array([rng.uniform(-0.06, 0.06), rng.uniform(-0.04, 0.04),
                                                       rng.uniform(0.35, 0.5)])) for j, o in enumerate(obj_ids)]
                rgb = np.full((H, W, 3), 90, np.uint8) + rng.integers(0, 20, (H, W, 3)).astype(np.uint8)
                depth = np.zeros((H, W), np.float64)
                full = [silhouette(meshes[g.obj_id][0], g.R_m2c, g.t_m2c, K_TOY, (H, W), meshes[g.obj_id][1])
                        for g in inst]
                owner = -np.ones((H, W), int)
                for j in sorted(range(len(inst)), key=lambda j: -inst[j].t_m2c[2]):  # far first
                    owner[full[j]] = j
                    rgb[full[j]] = COLOURS[inst[j].obj_id]
                    depth[full[j]] = inst[j].t_m2c[2]
                write_rgb(d / "rgb" / f"{im:06d}.png", rgb)
                write_u16(d / "depth" / f"{im:06d}.png", metres_to_depth(depth, 0.1))
                gtinfo[im] = []
                for j in range(len(inst)):
                    vis = owner == j
                    write_mask(d / "mask_visib" / f"{im:06d}_{j:06d}.png", vis)
                    gtinfo[im].append(gt_info_from_masks(full[j], vis))
                gts[im], cams[im] = inst, CameraInfo(K_TOY, 0.1)
            write_scene(d, gts, cams, gtinfo)
    return root


# --------------------------------------------------------------------------- stand-in network


from sphpose_cli.model.network import Detection  # noqa: E402  (the stand-in returns the real record)


@dataclass
class ToyMeta:
    obj_ids: list
    names: list
    symmetric: list
    model_points: dict
    diameters_m: dict
    image_size: tuple
    mean_depth_m: float = 0.4
    dataset_name: str = ""

    @classmethod
    def from_dataset(cls, ds, cfg=None):
        ids = list(ds.obj_ids)
        return cls(ids, [ds.name(i) for i in ids], [ds.objects[i].symmetric for i in ids],
                   {i: ds.model_points(i).astype(np.float32) for i in ids},
                   {i: ds.objects[i].diameter_m for i in ids},
                   (int(ds.camera_json()["width"]), int(ds.camera_json()["height"])),
                   dataset_name=ds.manifest.name if ds.manifest else "")

    def to_dict(self):
        return {"obj_ids": self.obj_ids, "names": self.names, "symmetric": self.symmetric,
                "model_points": {str(k): v.tolist() for k, v in self.model_points.items()},
                "diameters_m": {str(k): v for k, v in self.diameters_m.items()},
                "image_size": list(self.image_size), "dataset_name": self.dataset_name}

    @classmethod
    def from_dict(cls, d):
        return cls(d["obj_ids"], d["names"], d["symmetric"],
                   {int(k): np.asarray(v, np.float32) for k, v in d["model_points"].items()},
                   {int(k): v for k, v in d["diameters_m"].items()}, tuple(d["image_size"]),
                   dataset_name=d["dataset_name"])


class ToyPoseNet(torch.nn.Module):
    """Per-pixel classifier + a translation regressor from masked depth; dropout draws from the
    global torch RNG (so resume must restore it to be bit-for-bit)."""

    def __init__(self, cfg, meta):
        super().__init__()
        self.meta = meta
        n = len(meta.obj_ids) + 1
        self.seg = torch.nn.Sequential(torch.nn.Conv2d(4, 8, 3, padding=1), torch.nn.ReLU(),
                                       torch.nn.Dropout2d(0.2), torch.nn.Conv2d(8, n, 1))
        self.t_head = torch.nn.Linear(3, 3)

    def _t(self, rgb, depth, K, mask):
        ys, xs = torch.nonzero(mask, as_tuple=True)
        z = depth[0][ys, xs].mean() if depth is not None else torch.tensor(0.4)
        feat = torch.stack([(xs.float().mean() - K[0, 2]) / K[0, 0], (ys.float().mean() - K[1, 2]) / K[1, 1], z])
        return self.t_head(feat) + torch.stack([feat[0] * feat[2], feat[1] * feat[2], feat[2]])

    def forward(self, batch):
        x = torch.cat([batch["rgb"], batch["depth"]], 1)
        loss_seg = torch.nn.functional.cross_entropy(self.seg(x), batch["label"])
        losses = []
        for b, insts in enumerate(batch["instances"]):
            for inst in insts:
                t = self._t(batch["rgb"][b], batch["depth"][b], batch["K"][b], inst["mask"])
                losses.append((t - inst["t_m2c"]).abs().sum())
        loss_t = torch.stack(losses).mean() if losses else loss_seg * 0
        return {"loss": loss_seg + loss_t, "loss_seg": loss_seg, "loss_kp": loss_t}

    @torch.no_grad()
    def predict(self, rgb, depth, K, gt_instances=None):
        d = depth if depth is not None else torch.zeros_like(rgb[:, :1])
        lab = self.seg(torch.cat([rgb, d], 1)).argmax(1)
        out = []
        for b in range(rgb.shape[0]):
            dets = []
            masks = ([(i["cls"], i["mask"]) for i in gt_instances[b]] if gt_instances is not None
                     else [(c, lab[b] == c) for c in range(1, len(self.meta.obj_ids) + 1)])
            for c, m in masks:
                if int(m.sum()) < 5:
                    continue
                t = self._t(rgb[b], depth[b] if depth is not None else None, K[b], m).numpy().astype(np.float64)
                dets.append(Detection(self.meta.obj_ids[c - 1], float(m.float().mean()), np.eye(3), t,
                                      np.eye(3), m.numpy()))
            out.append(dets)
        return out


def toy_factory() -> Factory:
    from sphpose_cli import config as C

    return Factory(C.load_config, C.config_to_dict, C.config_from_dict, C.config_hash,
                   lambda ds, cfg: ToyMeta.from_dataset(ds, cfg), ToyMeta.from_dict, ToyPoseNet)


@pytest.fixture(scope="session")
def toy_data(tmp_path_factory) -> Path:
    return make_toy_bop(tmp_path_factory.mktemp("toy"))


@pytest.fixture
def factory() -> Factory:
    return toy_factory()
