"""Poisson-disc sampling in a mask and bilinear feature look-up (paper §3.3)."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from scipy.spatial.distance import pdist

from sphpose_cli.errors import SphposeError
from sphpose_cli.model.graph.sampling import (points_in_mask, poisson_disc_in_mask,
                                              sample_feature_maps, uv_to_grid)


def ellipse_mask(H=120, W=160, cx=80, cy=60, ax=50, ay=30):
    yy, xx = np.mgrid[:H, :W]
    return ((xx - cx) / ax) ** 2 + ((yy - cy) / ay) ** 2 < 1


def test_points_in_mask_rounds_to_pixel_centres():
    mask = np.zeros((4, 5), bool)
    mask[2, 3] = True
    uv = np.array([[3.0, 2.0], [3.49, 2.49], [2.51, 1.51], [3.5, 2.0], [-7.0, 2.0], [3, 9]])
    assert points_in_mask(uv, mask).tolist() == [True, True, True, False, False, False]


def test_poisson_exact_count_inside_mask_and_spread():
    mask = ellipse_mask()
    n = 200
    pts = poisson_disc_in_mask(mask, n, np.random.default_rng(1))
    assert pts.shape == (n, 2)
    assert points_in_mask(pts, mask).all()
    # A Poisson-disc set keeps a minimum spacing; i.i.d. uniform points of the same count
    # would have a closest pair ~20x closer than this bound.
    r_target = np.sqrt(0.5 * mask.sum() / n)
    assert pdist(pts).min() > 0.8 ** 6 * r_target
    assert pdist(pts).min() > 1.0


def test_poisson_seeded_and_random():
    mask = ellipse_mask()
    a = poisson_disc_in_mask(mask, 100, np.random.default_rng(5))
    b = poisson_disc_in_mask(mask, 100, np.random.default_rng(5))
    c = poisson_disc_in_mask(mask, 100, np.random.default_rng(6))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_poisson_tiny_mask_still_n_points_on_mask():
    mask = np.zeros((10, 10), bool)
    mask[4:6, 4:6] = True
    pts = poisson_disc_in_mask(mask, 50, np.random.default_rng(0))
    assert pts.shape == (50, 2) and points_in_mask(pts, mask).all()
    with pytest.raises(SphposeError):
        poisson_disc_in_mask(np.zeros((3, 3), bool), 5, np.random.default_rng(0))


def test_uv_to_grid_pixel_edges_and_centres():
    g = uv_to_grid(torch.tensor([[-0.5, -0.5], [9.5, 3.5], [4.5, 1.5]]), (4, 10))
    np.testing.assert_allclose(g.view(-1, 2).numpy(), [[-1, -1], [1, 1], [0, 0]], atol=1e-7)


@pytest.mark.parametrize("stride", [1, 2, 4, 8])
def test_sampling_reproduces_linear_map_at_every_stride(stride):
    # f(u, v) = 2u − 3v + 1 at pixel centres; average-pooling a linear function gives its value
    # at each cell's centre, so bilinear look-up must return f(u, v) at any interior point.
    H, W = 32, 48
    vv, uu = torch.meshgrid(torch.arange(H, dtype=torch.float64),
                            torch.arange(W, dtype=torch.float64), indexing="ij")
    f = (2 * uu - 3 * vv + 1)[None, None]
    fm = F.avg_pool2d(f, stride) if stride > 1 else f
    lo = (stride - 1) / 2
    uv = torch.tensor([[lo + 0.3, lo + 0.1], [20.25, 13.7], [W - 1 - lo - 0.2, H - 1 - lo]],
                      dtype=torch.float64)
    out = sample_feature_maps([fm, 10 * fm], uv, (H, W))
    want = 2 * uv[:, 0] - 3 * uv[:, 1] + 1
    torch.testing.assert_close(out[:, 0], want)
    torch.testing.assert_close(out[:, 1], 10 * want)


def test_sampling_gradient_reaches_the_map():
    fm = torch.zeros(1, 1, 4, 4, requires_grad=True)
    out = sample_feature_maps([fm], torch.tensor([[1.0, 2.0]]), (4, 4))
    out.sum().backward()
    expect = torch.zeros(4, 4)
    expect[2, 1] = 1.0           # pixel centre (u=1, v=2) hits cell (row 2, col 1) only
    torch.testing.assert_close(fm.grad[0, 0], expect)
