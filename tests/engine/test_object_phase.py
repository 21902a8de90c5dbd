"""The object phase's crop roll is the camera roll about the crop's ray (``data/inplane.py``)."""

from __future__ import annotations

import math

import numpy as np
import torch

from sphpose_cli.data.inplane import roll_frame
from sphpose_cli.engine.object_phase import roll_about_ray
from sphpose_cli.geometry.rotations import random_rotations
from sphpose_cli.geometry.torch_rotations import ray_rotation
from sphpose_cli.model.crops import crop_maps


def test_rolling_a_crop_on_the_optical_axis_equals_rolling_the_frame():
    """For a crop centred on the principal point the ray is the optical axis: the rolled crop is
    the crop of the rolled frame (inside the disc both cover) and the poses agree exactly."""
    H, W = 96, 128
    K = np.array([[150.0, 0, 63.5], [0, 150.0, 47.5], [0, 0, 1]])
    v, u = np.mgrid[0:H, 0:W]
    img = (np.sin(u / 5.0) + np.cos(v / 7.0) + 0.01 * u).astype(np.float32)
    rgb = np.repeat(img[..., None], 3, axis=2)
    R = random_rotations(1, np.random.default_rng(1))[0]
    t = np.array([0.0, 0.0, 0.5])
    th = math.radians(40.0)
    rgb2, _, _, _, ((R2, t2),) = roll_frame(rgb, np.ones((H, W), np.float32), np.zeros((H, W), np.int64), [],
                                            [(R, t)], K, th)
    box = torch.tensor([[63.5, 47.5, 64.0]])
    Kt = torch.tensor(K, dtype=torch.float32)[None]
    to_t = lambda a: torch.from_numpy(np.ascontiguousarray(a.transpose(2, 0, 1)))[None]  # noqa: E731
    crop = crop_maps(to_t(rgb), torch.tensor([0]), box, 32)
    crop_of_rolled = crop_maps(to_t(rgb2), torch.tensor([0]), box, 32)
    R_ray = ray_rotation(box[:, :2], Kt)
    x2, Rr, tr = roll_about_ray(crop, R_ray, torch.tensor(R, dtype=torch.float32)[None],
                                torch.tensor(t, dtype=torch.float32)[None], torch.tensor([th]))
    yy, xx = torch.meshgrid(torch.arange(32) - 15.5, torch.arange(32) - 15.5, indexing="ij")
    inner = (xx ** 2 + yy ** 2) < 12 ** 2
    diff = (x2[0, 0] - crop_of_rolled[0, 0])[inner].abs()
    assert float(diff.mean()) < 0.05 and float(diff.max()) < 0.3   # two bilinear resamplings apart
    np.testing.assert_allclose(Rr[0].numpy(), R2, atol=1e-5)
    np.testing.assert_allclose(tr[0].numpy(), t2, atol=1e-6)
