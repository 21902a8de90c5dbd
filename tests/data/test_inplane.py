"""The in-plane roll augmentation is a camera rolled about its optical axis: points project where
the rolled pose puts them, depth is unchanged, and the loader's rolled ground truth agrees."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphpose_cli.data.inplane import roll_affine, roll_frame, roll_rotation
from sphpose_cli.geometry.rotations import is_rotation, random_rotations

H, W = 120, 160
K = np.array([[210.0, 0, 77.5], [0, 200.0, 61.0], [0, 0, 1]])   # fx != fy, off-centre principal point


def _project(X):
    x = X @ K.T
    return x[:2] / x[2]


def _blob(uv, sigma=2.0):
    v, u = np.mgrid[0:H, 0:W]
    return np.exp(-((u - uv[0]) ** 2 + (v - uv[1]) ** 2) / (2 * sigma ** 2)).astype(np.float32)


def _centroid(img):
    v, u = np.mgrid[0:H, 0:W]
    return np.array([(u * img).sum(), (v * img).sum()]) / img.sum()


def test_roll_rotation_is_about_the_optical_axis():
    Rz = roll_rotation(0.7)
    assert is_rotation(Rz, 1e-12)
    assert np.allclose(Rz @ [0, 0, 1], [0, 0, 1]) and np.allclose(Rz @ [1, 0, 0], [math.cos(0.7), math.sin(0.7), 0])
    assert np.array_equal(roll_affine(K, 0.0), np.array([[1.0, 0, 0], [0, 1.0, 0]]))


@pytest.mark.parametrize("theta_deg", [30.0, -120.0, 180.0])
def test_rolled_image_shows_the_rolled_pose(theta_deg):
    """A blob drawn at a model point's projection lands, after the warp, at the projection of the
    same point under the rolled pose (to a tenth of a pixel); the pose is the rolled one."""
    th = math.radians(theta_deg)
    rng = np.random.default_rng(3)
    R = random_rotations(1, rng)[0]
    t = np.array([0.03, -0.02, 0.6])
    X_model = np.array([0.02, 0.01, -0.015])
    X = R @ X_model + t
    uv = _project(X)
    rgb = np.repeat(_blob(uv)[..., None], 3, axis=2)
    depth = np.full((H, W), 0.6, np.float32)
    label = (_blob(uv) > 0.5).astype(np.int64)
    mask = label.astype(bool)
    rgb2, depth2, label2, (mask2,), ((R2, t2),) = roll_frame(rgb, depth, label, [mask], [(R, t)], K, th)
    assert np.allclose(R2, roll_rotation(th) @ R) and np.allclose(t2, roll_rotation(th) @ t)
    uv2 = _project(R2 @ X_model + t2)
    assert np.linalg.norm(_centroid(rgb2[..., 0]) - uv2) < 0.1
    assert rgb2.shape == rgb.shape and rgb2.dtype == np.float32
    assert np.array_equal(mask2, label2 == 1)
    # depth values are unchanged where defined (a roll keeps every point's z); new pixels are 0
    vals = np.unique(depth2)
    assert set(vals.tolist()) <= {0.0, np.float32(0.6)}


def test_loader_rolls_frames_consistently(tmp_path):
    """Training items with the roll on: every kept instance's projected centre lies in its rolled
    mask's bounding box (within 3 px), and the same (seed, index) gives the same item."""
    from tests.toy_bop import make_toy_bop
    from sphpose_cli.config import load_config
    from sphpose_cli.data.bop import BopDataset
    from sphpose_cli.data.loader import PoseDataset
    from sphpose_cli.model.meta import DatasetMeta

    root = make_toy_bop(tmp_path / "toy", train_scenes=1, train_images=4, test_images=1)
    ds = BopDataset(root)
    meta = DatasetMeta.from_dataset(ds)
    cfg = load_config("mini", overrides=["data.inplane_rot_deg=180", "data.color_jitter=0", "data.depth_noise_m=0"])
    pd = PoseDataset(ds, ds.split_role("train"), meta, cfg, train=True)
    n_checked = 0
    for i in range(len(pd)):
        item = pd[(i, 7)]
        K_ = item["K"].numpy().astype(float)
        for inst in item["instances"]:
            c = K_ @ inst["t_m2c"].numpy()
            u, v = c[:2] / c[2]
            rows, cols = np.nonzero(inst["mask"].numpy())
            assert cols.min() - 3 <= u <= cols.max() + 3 and rows.min() - 3 <= v <= rows.max() + 3
            n_checked += 1
        again = pd[(i, 7)]
        assert np.array_equal(item["rgb"].numpy(), again["rgb"].numpy())
    assert n_checked >= 4
