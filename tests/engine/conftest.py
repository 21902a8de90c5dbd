"""Engine test fixtures: the toy BOP dataset (``tests/toy_bop.py``) and a stand-in network with the contract's
interface (``forward(batch)`` → losses, ``predict(rgb, depth, K, gt_instances)`` → detections),
so that the training engine is tested on its own."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from sphpose_cli.engine.runconfig import Factory
from sphpose_cli.model.network import Detection  # the stand-in returns the real record
from tests.toy_bop import make_toy_bop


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
