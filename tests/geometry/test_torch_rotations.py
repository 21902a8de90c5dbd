"""Differentiable rotations as specs: 6D ↔ R (round trip, convention, gradcheck, finite
gradients at angles 0 and π) and viewing-ray rotations (geometry, gradcheck, batching)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from sphpose_cli.geometry.torch_rotations import R_to_rot6d, ray_rotation, rot6d_to_R

D = torch.float64


def _rot(axis, angle) -> torch.Tensor:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return torch.tensor(Rotation.from_rotvec(axis * angle).as_matrix(), dtype=D)


# --------------------------------------------------------------------------- 6D ↔ R


def test_rot6d_gives_rotations_with_any_leading_dims():
    R = rot6d_to_R(torch.randn(2, 5, 6, dtype=D, generator=torch.Generator().manual_seed(0)))
    assert R.shape == (2, 5, 3, 3)
    torch.testing.assert_close(R @ R.transpose(-1, -2), torch.eye(3, dtype=D).expand(2, 5, 3, 3))
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(2, 5, dtype=D))


def test_rot6d_hand_values_gram_schmidt():
    R0 = torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=D)      # 90° about z
    # a1 = 2·col0 (scale is removed), a2 = col1 + col0 (the col0 part is removed)
    torch.testing.assert_close(rot6d_to_R(torch.cat([2 * R0[:, 0], R0[:, 1] + R0[:, 0]])), R0)
    torch.testing.assert_close(rot6d_to_R(torch.tensor([2.0, 0, 0, 3.0, 5.0, 0], dtype=D)), torch.eye(3, dtype=D))


def test_rot6d_convention_is_columns_not_rows():
    R = _rot([1.0, 2.0, 3.0], 0.7)
    six = R_to_rot6d(R)
    torch.testing.assert_close(six, torch.cat([R[:, 0], R[:, 1]]))
    assert not torch.allclose(rot6d_to_R(torch.cat([R[0], R[1]])), R)   # the row reading is R.T


@pytest.mark.parametrize("angle", [0.0, 1e-7, 1.3, math.pi - 1e-7, math.pi])
def test_round_trip_R_to_6d_to_R(angle):
    R = _rot([0.3, -0.5, 0.8], angle)
    torch.testing.assert_close(rot6d_to_R(R_to_rot6d(R)), R, rtol=0, atol=1e-12)


def test_rot6d_gradcheck_float64():
    x = torch.randn(4, 6, dtype=D, generator=torch.Generator().manual_seed(1), requires_grad=True)
    assert torch.autograd.gradcheck(rot6d_to_R, (x,))


@pytest.mark.parametrize("axis", [[1.0, 0, 0], [0, 0, 1.0], [1.0, 1.0, 1.0]])
@pytest.mark.parametrize("angle", [0.0, math.pi])
def test_rot6d_gradients_finite_at_angles_0_and_pi(axis, angle):
    x = R_to_rot6d(_rot(axis, angle)).requires_grad_()
    w = torch.randn(3, 3, dtype=D, generator=torch.Generator().manual_seed(2))
    (g,) = torch.autograd.grad((rot6d_to_R(x) * w).sum(), x)
    assert torch.isfinite(g).all() and g.abs().sum() > 0
    assert torch.autograd.gradcheck(rot6d_to_R, (x,))


# --------------------------------------------------------------------------- viewing rays

K1 = torch.tensor([[100.0, 0, 32], [0, 120.0, 24], [0, 0, 1]], dtype=D)


def test_ray_rotation_turns_the_axis_onto_the_ray():
    K = K1.expand(3, 3, 3)
    uv = torch.tensor([[32.0, 24.0], [80.0, 3.0], [0.0, 40.0]], dtype=D)
    R = ray_rotation(uv, K)
    d = torch.stack([(uv[:, 0] - 32) / 100, (uv[:, 1] - 24) / 120, torch.ones(3, dtype=D)], 1)
    d = d / d.norm(dim=1, keepdim=True)
    torch.testing.assert_close(R[:, :, 2], d)                        # e_z → the ray
    torch.testing.assert_close(R[0], torch.eye(3, dtype=D))           # principal point: identity
    torch.testing.assert_close(R @ R.transpose(1, 2), torch.eye(3, dtype=D).expand(3, 3, 3))
    torch.testing.assert_close(torch.det(R), torch.ones(3, dtype=D))


def test_ray_rotation_is_the_minimal_one():
    """The axis is e_z × d: vectors perpendicular to both e_z and d are left fixed, and the
    angle is the ray's angle to the optical axis."""
    uv = torch.tensor([[132.0, 84.0]], dtype=D)                        # x = 1, y = 0.5
    R = ray_rotation(uv, K1[None])[0]
    d = torch.tensor([1.0, 0.5, 1.0], dtype=D) / 1.5
    axis = torch.linalg.cross(torch.tensor([0.0, 0, 1], dtype=D), d)
    torch.testing.assert_close(R @ axis, axis)
    assert math.acos((torch.trace(R).item() - 1) / 2) == pytest.approx(math.acos(d[2].item()), abs=1e-12)


def test_ray_rotation_leading_dims_are_per_element():
    g = torch.Generator().manual_seed(3)
    uv = torch.rand(2, 4, 2, dtype=D, generator=g) * 64
    K = K1.expand(2, 4, 3, 3)
    R = ray_rotation(uv, K)
    assert R.shape == (2, 4, 3, 3)
    torch.testing.assert_close(R[1, 2], ray_rotation(uv[1, 2:3], K[1, 2:3])[0], rtol=0, atol=1e-15)


def test_ray_rotation_gradcheck_float64():
    uv = torch.tensor([[10.0, 5.0], [60.0, 44.0], [32.0, 24.0]], dtype=D, requires_grad=True)
    K = K1.expand(3, 3, 3).clone().requires_grad_()
    assert torch.autograd.gradcheck(ray_rotation, (uv, K))


@pytest.mark.parametrize("uv", [[32.0, 24.0], [1e6, -1e6]])
def test_ray_rotation_gradients_finite_on_axis_and_at_grazing_rays(uv):
    """Angle 0 (the principal point) and nearly π/2 (a pixel 10⁴ focal lengths off axis): the
    1 / (1 + c) factor stays in (1/2, 1), the gradient stays finite."""
    p = torch.tensor([uv], dtype=D, requires_grad=True)
    R = ray_rotation(p, K1[None])
    (g,) = torch.autograd.grad((R * torch.arange(9, dtype=D).reshape(3, 3)).sum(), p)
    assert torch.isfinite(R).all() and torch.isfinite(g).all()


# --------------------------------------------------------------------------- numpy side


def test_eval_uses_the_one_numpy_point_transform_and_geometry_stays_torch_free():
    from sphpose_cli.eval import metrics
    from sphpose_cli.geometry import camera

    assert metrics.transform_points is camera.transform_points
    x = camera.transform_points(np.ones((2, 3), np.float32), np.eye(3, dtype=np.float32), np.zeros(3, np.float32))
    assert x.dtype == np.float64
    code = ("import sys, sphpose_cli.geometry.camera, sphpose_cli.geometry.rotations; "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
