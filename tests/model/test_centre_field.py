"""The centre field (``model.centre_field``): crop points, votes, loss, the rolled targets of the
object phase, and the network's use of it as the keypoints' anchor."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sphpose_cli.errors import SphposeError
from sphpose_cli.engine.object_phase import CropCache, object_phase_losses, roll_about_ray, roll_vectors
from sphpose_cli.geometry.torch_rotations import ray_rotation
from sphpose_cli.model.centre_field import crop_points, field_centre, field_loss
from sphpose_cli.model.crops import object_geometry
from sphpose_cli.model.instances import as_bool_mask
from sphpose_cli.model.network import build_model
from sphpose_cli.model.zoom import zoom_inputs

ZOOM = ["model.crop_input=image", "model.zoom_size=16", "model.zoom_widths=4,6,8", "model.kp_anchor=true"]
K1 = torch.tensor([[[100.0, 0, 40], [0, 100.0, 30], [0, 0, 1]]], dtype=torch.float64)


def _plane_crop(z: float = 0.5, size: int = 16, box=(50.0, 35.0, 20.0)):
    """One zoom-in crop of a fronto-parallel plane at depth ``z`` metres filling the image."""
    depth = torch.full((1, 1, 60, 80), z, dtype=torch.float64)
    rgb = torch.zeros((1, 3, 60, 80), dtype=torch.float64)
    mask = torch.ones((1, 1, 60, 80), dtype=torch.float64)
    boxes = torch.tensor([box], dtype=torch.float64)
    x = zoom_inputs(rgb, depth, mask, torch.zeros(1, dtype=torch.long), boxes, size,
                    torch.tensor([z], dtype=torch.float64), torch.tensor([0.1], dtype=torch.float64))
    return x, boxes


def test_crop_points_back_project_each_crop_pixel():
    """A plane at z = 0.5 m: every pixel is valid and its point, turned back to the camera frame,
    is ``z · K⁻¹ (u, v, 1)`` at the crop pixel's image coordinates (box (50, 35), side 20 px:
    pixel column j sits at u = 50 + ((2j + 1)/16 − 1)·10)."""
    x, boxes = _plane_crop()
    R_ray = ray_rotation(boxes[:, :2], K1)
    pts, ok = crop_points(x, boxes, K1, torch.tensor([0.5], dtype=torch.float64),
                          torch.tensor([0.1], dtype=torch.float64), R_ray)
    assert ok.shape == (1, 1, 16, 16) and bool((ok == 1).all())
    cam = torch.einsum("nij,njhw->nihw", R_ray, pts)[0]
    j, i = 3, 11
    u, v = 50 + ((2 * j + 1) / 16 - 1) * 10, 35 + ((2 * i + 1) / 16 - 1) * 10
    torch.testing.assert_close(cam[:, i, j], torch.tensor([(u - 40) / 100 * 0.5, (v - 30) / 100 * 0.5, 0.5],
                                                          dtype=torch.float64))


def test_exact_field_votes_the_centre_and_has_zero_loss():
    """Offsets equal to (c − p) / diameter vote c from every pixel (median = c) at zero loss; the
    zero field's loss is the mean of |c − p|₁ / diameter over the ok pixels (hand-summed)."""
    g = torch.Generator().manual_seed(0)
    pts = torch.randn((2, 3, 4, 4), generator=g, dtype=torch.float64)
    ok = torch.ones((2, 1, 4, 4), dtype=torch.float64)
    ok[1, :, :2] = 0                                  # crop 1: only the lower 8 pixels count
    c = torch.tensor([[0.1, -0.2, 0.7], [0.0, 0.3, 0.9]], dtype=torch.float64)
    diam = torch.tensor([0.2, 0.5], dtype=torch.float64)
    exact = (c[:, :, None, None] - pts) / diam[:, None, None, None]
    torch.testing.assert_close(field_centre(exact, pts, ok, diam), c)
    assert float(field_loss(exact, pts, ok, c, diam)) == pytest.approx(0.0, abs=1e-12)
    e0 = (c[0, :, None, None] - pts[0]).abs().sum(0).mean() / 0.2
    e1 = (c[1, :, None, None] - pts[1, :, 2:]).abs().sum(0).mean() / 0.5
    assert float(field_loss(torch.zeros_like(exact), pts, ok, c, diam)) == pytest.approx(float(e0 + e1) / 2)
    none = torch.zeros_like(ok)
    assert torch.isnan(field_centre(exact, pts, none, diam)).all()
    assert float(field_loss(exact, pts, none, c, diam)) == 0.0


def test_rolled_points_match_the_points_of_the_rolled_crop():
    """Rolling a crop about its ray moves its content and turns its points by Rz(θ); the rolled
    point maps (``roll_vectors`` of the rolled channels) equal the points read from the rolled
    crop's own depth, and the GT centre moves by the same rotation (the field's target is exact).
    A tilted plane, a crop on the optical axis (the crop's pinhole then is the camera's)."""
    H, W, z0 = 60, 80, 0.5
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64), indexing="ij")
    # plane z = z0 + a·X: depth per pixel solves z = z0 + a (u − cx)/fx z
    a = 0.4
    depth = (z0 / (1 - a * (u - 40) / 100))[None, None]
    rgb = torch.zeros((1, 3, H, W), dtype=torch.float64)
    mask = torch.ones((1, 1, H, W), dtype=torch.float64)
    boxes = torch.tensor([[40.0, 30.0, 24.0]], dtype=torch.float64)
    diam = torch.tensor([0.2], dtype=torch.float64)
    z_ref = torch.tensor([z0], dtype=torch.float64)
    x = zoom_inputs(rgb, depth, mask, torch.zeros(1, dtype=torch.long), boxes, 32, z_ref, diam)
    R_ray = ray_rotation(boxes[:, :2], K1)
    pts, ok = crop_points(x, boxes, K1, z_ref, diam, R_ray)
    theta = torch.tensor([math.radians(30.0)], dtype=torch.float64)
    R, t = torch.eye(3, dtype=torch.float64)[None], torch.tensor([[0.02, -0.01, 0.55]], dtype=torch.float64)
    x2, _, t2 = roll_about_ray(torch.cat([x, pts, ok], 1), R_ray, R, t, theta)
    rolled = roll_vectors(x2[:, 6:9], theta)
    direct, ok2 = crop_points(x2[:, :6], boxes, K1, z_ref, diam, R_ray)
    inner = (x2[:, 9:10] > 0.999) & (ok2 > 0.5)
    inner[..., :8, :] = inner[..., -8:, :] = inner[..., :, :8] = inner[..., :, -8:] = False
    assert int(inner.sum()) > 100
    err = (rolled - direct).abs().amax(1, keepdim=True)[inner]
    assert float(err.max()) < 2e-3                     # metres; bilinear resampling of a tilted plane
    torch.testing.assert_close((R_ray.transpose(1, 2) @ t2[:, :, None])[:, :, 0],
                               roll_vectors((R_ray.transpose(1, 2) @ t[:, :, None])[:, :, 0, None, None], theta)[..., 0, 0])


def _objs(batch):
    return [dict(b=b, cls=int(i["cls"]), obj_id=int(i["obj_id"]), mask=as_bool_mask(i["mask"]), R=i["R_m2c"],
                 t=i["t_m2c"]) for b, lst in enumerate(batch["instances"]) for i in lst]


def crop_cache(net, batch) -> CropCache:
    """The object phase's cache of ``batch``'s GT crops, as ``build_crop_cache`` makes it."""
    objs, depth = _objs(batch), batch["depth"][:, 0].numpy()
    geo = object_geometry(objs, batch["K"], depth, net.diam, net.cfg.model.crop_margin, batch["rgb"], True)
    return CropCache(net.object_crops(geo, batch["rgb"], depth), geo["boxes"], geo["K"], geo["z_ref"], geo["cls"],
                     torch.stack([o["R"] for o in objs]).float(), torch.stack([o["t"] for o in objs]).float())


def test_network_field_trains_and_anchors_the_keypoints(tiny):
    """With ``model.centre_field`` the object stage adds the field, its loss reaches the field's
    and the object CNN's parameters, and the keypoints' anchor is the field's translation; off,
    or on the RGB-only path, there is no field."""
    torch.manual_seed(0)
    cfg = tiny.config(*ZOOM, "model.centre_field=true")
    net = build_model(cfg, tiny.meta())
    assert net.field is not None
    batch = tiny.batch()
    res = net(batch)
    assert "loss_field" in res and torch.isfinite(res["loss_field"])
    res["loss"].backward()
    assert all(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in net.field.parameters())
    objs = _objs(batch)
    with torch.no_grad():
        out = net._objects(net.seg(batch["rgb"]), objs, batch["K"], batch["depth"][:, 0].numpy(),
                           np.random.default_rng(0), rgb=batch["rgb"])
    assert torch.isfinite(out["field_t"]).all() and not torch.allclose(out["field_t"], out["base_t"])
    assert build_model(tiny.config(*ZOOM), tiny.meta()).field is None
    assert build_model(tiny.config(*ZOOM, "model.centre_field=true", "model.use_depth=false"), tiny.meta()).field is None
    with pytest.raises(SphposeError, match="model.centre_field"):
        tiny.config("model.centre_field=true", "model.crop_input=features")


def test_object_phase_trains_the_field(tiny):
    """The object phase's losses include the field's (on the rolled crops) and reach its weights."""
    torch.manual_seed(0)
    net = build_model(tiny.config(*ZOOM, "model.centre_field=true"), tiny.meta())
    batch = tiny.batch()
    cache = crop_cache(net, batch)
    idx = torch.arange(len(cache))
    out = object_phase_losses(net, cache, idx, torch.full((len(cache),), 0.4))
    assert "loss_field" in out and float(out["loss_field"].detach()) > 0
    out["loss"].backward()
    assert all(float(p.grad.abs().sum()) > 0 for p in net.field.parameters())
