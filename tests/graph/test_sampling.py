"""Poisson-disc and stratified sampling in a mask, bilinear feature look-up of N objects (§3.3)."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from scipy.spatial.distance import pdist

from sphpose_cli.errors import SphposeError
from sphpose_cli.model.graph.sampling import (mask_samples, points_in_mask, poisson_disc_in_mask,
                                              sample_feature_maps, stratified_mask_samples, uv_to_grid)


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
    np.testing.assert_allclose(g.numpy(), [[-1, -1], [1, 1], [0, 0]], atol=1e-7)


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
    out = sample_feature_maps([fm, 10 * fm], torch.tensor([0]), uv[None], (H, W))[0]
    want = 2 * uv[:, 0] - 3 * uv[:, 1] + 1
    torch.testing.assert_close(out[:, 0], want)
    torch.testing.assert_close(out[:, 1], 10 * want)


def test_sampling_reads_each_object_in_its_own_image():
    """N objects in B images: object n reads image img_idx[n]; equal to N = 1 calls."""
    g = torch.Generator().manual_seed(0)
    maps = [torch.randn(3, 4, 6, 8, generator=g, dtype=torch.float64),
            torch.randn(3, 2, 12, 16, generator=g, dtype=torch.float64)]
    img_idx = torch.tensor([2, 0, 2, 1])
    uv = torch.rand(4, 5, 2, generator=g, dtype=torch.float64) * torch.tensor([16.0, 12.0])
    out = sample_feature_maps(maps, img_idx, uv, (12, 16))
    assert out.shape == (4, 5, 6)
    for n, b in enumerate(img_idx.tolist()):
        one = sample_feature_maps(maps, img_idx[n:n + 1], uv[n:n + 1], (12, 16))[0]
        torch.testing.assert_close(out[n], one, rtol=0, atol=1e-12)
        ref = F.grid_sample(maps[0][b:b + 1], uv_to_grid(uv[n], (12, 16))[None, None], padding_mode="border",
                            align_corners=False)[0, :, 0].T
        torch.testing.assert_close(out[n, :, :4], ref, rtol=0, atol=1e-12)


def test_sampling_gradient_reaches_the_map():
    fm = torch.zeros(1, 1, 4, 4, requires_grad=True)
    out = sample_feature_maps([fm], torch.tensor([0]), torch.tensor([[[1.0, 2.0]]]), (4, 4))
    out.sum().backward()
    expect = torch.zeros(4, 4)
    expect[2, 1] = 1.0           # pixel centre (u=1, v=2) hits cell (row 2, col 1) only
    torch.testing.assert_close(fm.grad[0, 0], expect)


def test_stratified_samples_are_on_the_mask_and_spread(rng):
    m = np.zeros((60, 80), bool)
    m[10:50, 5:70] = True
    m[20:30, 20:40] = False
    p = stratified_mask_samples(m, 150, rng)
    assert p.shape == (150, 2) and points_in_mask(p, m).all()
    from scipy.spatial import cKDTree
    d, _ = cKDTree(p).query(p, k=2)
    assert d[:, 1].min() > 0.3 and d[:, 1].mean() > 0.6 * np.sqrt(m.sum() / 150)   # well spread
    tiny = np.zeros((5, 5), bool)
    tiny[2, 2] = True
    assert points_in_mask(stratified_mask_samples(tiny, 10, rng), tiny).all()
    assert np.array_equal(stratified_mask_samples(m, 50, np.random.default_rng(1)),
                          stratified_mask_samples(m, 50, np.random.default_rng(1)))
    with pytest.raises(SphposeError):
        stratified_mask_samples(np.zeros((4, 4), bool), 3, rng)


def test_mask_samples_dispatches_on_the_sampler_name():
    m = ellipse_mask()
    for name, fn in (("poisson", poisson_disc_in_mask), ("stratified", stratified_mask_samples)):
        np.testing.assert_array_equal(mask_samples(m, 40, np.random.default_rng(3), name),
                                      fn(m, 40, np.random.default_rng(3)))
    with pytest.raises(SphposeError, match="model.sampler"):
        mask_samples(m, 40, np.random.default_rng(3), "grid")
