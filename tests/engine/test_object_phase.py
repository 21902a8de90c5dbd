"""The object phase's crop roll is the camera roll about the crop's ray (``data/inplane.py``); the
epochs' learning rate of the branches the phase trained (``train.object_lr_scale``) and the phase's
own (``train.object_phase_lr_scale``)."""

from __future__ import annotations

import math

import numpy as np
import torch

from sphpose_cli.data.inplane import roll_frame
from sphpose_cli.config import load_config
from sphpose_cli.engine.object_phase import param_groups, phase_param_groups, roll_about_ray
from sphpose_cli.engine.schedule import lr_factor
from sphpose_cli.geometry.rotations import random_rotations
from sphpose_cli.geometry.torch_rotations import ray_rotation
from sphpose_cli.model.crops import crop_maps, follow_box, jitter_boxes
from sphpose_cli.model.heads import reference_depth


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


def test_jittered_box_by_hand():
    """``jitter_boxes``: ``a = 2u − 1`` scales the largest move and resize (u = 0.5: unchanged)."""
    box = torch.tensor([[50.0, 40.0, 20.0], [50.0, 40.0, 20.0], [50.0, 40.0, 20.0]])
    u = torch.tensor([[0.5, 0.5, 0.5], [1.0, 0.0, 1.0], [0.75, 0.25, 0.0]])
    out = jitter_boxes(box, 0.25, 0.2, u)
    np.testing.assert_allclose(out.numpy(), [[50, 40, 20], [55, 35, 24], [52.5, 37.5, 16]], atol=1e-5)


def test_size_prior_of_a_resized_box_by_hand():
    """``follow_box``: the size prior ``fx · d / side`` of a box grown from 20 to 25 pixels falls by
    20/25, and matches ``reference_depth`` on the new side (fx 200 px, d 0.1 m, margin 0.25)."""
    z = torch.tensor([reference_depth(np.ones((2, 2), bool), None, 0.1, 20.0, 200.0, 0.25)])
    assert math.isclose(float(z), 200 * 0.1 * 1.5 / 20, rel_tol=1e-6)                     # 1.5 m
    out = follow_box(z, torch.tensor([20.0]), torch.tensor([25.0]))
    assert math.isclose(float(out), 1.2, rel_tol=1e-6)
    assert math.isclose(float(out), reference_depth(np.ones((2, 2), bool), None, 0.1, 25.0, 200.0, 0.25), rel_tol=1e-6)


def test_resampling_the_cached_crop_equals_cropping_the_jittered_box():
    """The object phase's jitter (``data.crop_shift`` / ``crop_scale``): the cached crop resampled
    to the moved, resized box is the frame's crop of that box (a linear image: bilinear sampling is
    exact, so they agree to rounding where the new box lies inside the cached one), rolled too:
    the roll of the frame's crop of the new box; the pose moves by the new box's ray only."""
    H, W = 96, 128
    v, u = np.mgrid[0:H, 0:W]
    img = torch.from_numpy((0.3 * u + 0.7 * v).astype(np.float32))[None, None]
    box = torch.tensor([[60.0, 50.0, 48.0]])
    new = jitter_boxes(box, 0.2, 0.25, torch.tensor([[0.7, 0.4, 0.1]]))          # inside `box`
    assert float((new[0, 2] / 2 + (new[0, :2] - box[0, :2]).abs().max()) - box[0, 2] / 2) < 0
    zoom = torch.cat([2 * (new[:, :2] - box[:, :2]) / box[:, 2:], new[:, 2:] / box[:, 2:]], 1)
    K = torch.tensor([[[150.0, 0, 63.5], [0, 150.0, 47.5], [0, 0, 1]]])
    R, t = torch.eye(3)[None], torch.tensor([[0.0, 0.0, 0.5]])
    R_ray = ray_rotation(new[:, :2], K)
    for th in (0.0, 0.6):
        x2, Rr, tr = roll_about_ray(crop_maps(img, torch.tensor([0]), box, 32), R_ray, R, t, torch.tensor([th]), zoom)
        direct, *_ = roll_about_ray(crop_maps(img, torch.tensor([0]), new, 32), R_ray, R, t, torch.tensor([th]))
        yy, xx = torch.meshgrid(torch.arange(32) - 15.5, torch.arange(32) - 15.5, indexing="ij")
        inner = (xx ** 2 + yy ** 2) < 14 ** 2        # away from the rolled corners' zeros
        assert float((x2 - direct)[0, 0][inner].abs().max()) < 1e-3
        if th == 0.0:
            assert torch.allclose(Rr, R, atol=1e-6) and torch.allclose(tr, t, atol=1e-6)


class _Net(torch.nn.Module):
    """Top-level modules named as PoseNet's: two object branches, the segmentation, the graph."""

    has_object_phase = True

    def __init__(self):
        super().__init__()
        self.zoom, self.rot_head = torch.nn.Linear(2, 2), torch.nn.Linear(2, 3)
        self.seg, self.gcn = torch.nn.Linear(2, 4), torch.nn.Linear(2, 5)


def _groups(**train):
    cfg = load_config("mini", overrides=[f"train.{k}={v}" for k, v in train.items()])
    net = _Net()
    opt = torch.optim.AdamW(param_groups(net, cfg), lr=cfg.train.lr)
    return net, cfg, opt


def test_object_branches_get_the_scaled_rate_through_the_schedule():
    net, cfg, opt = _groups(object_lr_scale=0.1)
    rest, obj = opt.param_groups
    ids = lambda g: {id(p) for p in g["params"]}  # noqa: E731
    assert ids(obj) == {id(p) for m in (net.zoom, net.rot_head) for p in m.parameters()}
    assert ids(rest) == {id(p) for m in (net.seg, net.gcn) for p in m.parameters()}
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, 100, 10))
    for _ in range(30):
        opt.step()
        sched.step()
    f = lr_factor(30, 100, 10)
    assert math.isclose(rest["lr"], cfg.train.lr * f, rel_tol=1e-9)
    assert math.isclose(obj["lr"], 0.1 * cfg.train.lr * f, rel_tol=1e-9)


def test_one_group_without_a_scale_or_without_an_object_phase():
    for train in (dict(object_lr_scale=1.0), dict(object_lr_scale=0.1, object_steps=0)):
        net, _, opt = _groups(**train)
        assert len(opt.param_groups) == 1 and len(opt.param_groups[0]["params"]) == 8


def test_the_phase_trains_the_object_branches_at_the_scaled_rate_and_the_segmentation_at_lr():
    cfg = load_config("mini", overrides=["train.object_phase_lr_scale=2.5"])
    net = _Net()
    opt = torch.optim.AdamW(phase_param_groups(net, cfg, ("seg",)), lr=cfg.train.lr)
    obj, seg = opt.param_groups
    ids = lambda g: {id(p) for p in g["params"]}  # noqa: E731
    assert ids(obj) == {id(p) for m in (net.zoom, net.rot_head) for p in m.parameters()}
    assert ids(seg) == {id(p) for p in net.seg.parameters()}       # the graph is not in the phase
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, 100, 5, "cosine"))
    for _ in range(40):
        opt.step()
        sched.step()
    f = lr_factor(40, 100, 5, "cosine")
    assert math.isclose(obj["lr"], 2.5 * cfg.train.lr * f, rel_tol=1e-9)
    assert math.isclose(seg["lr"], cfg.train.lr * f, rel_tol=1e-9)
    # without the segmentation frames: the object branches alone
    assert len(phase_param_groups(net, cfg)) == 1


def test_the_phase_keeps_one_group_in_model_order_at_scale_one():
    cfg = load_config("paper", overrides=["train.object_phase_lr_scale=1"])
    net = _Net()
    (g,) = phase_param_groups(net, cfg, ("seg",))
    expect = [p for n, p in net.named_parameters() if n.split(".")[0] in ("zoom", "rot_head", "seg")]
    assert [id(p) for p in g["params"]] == [id(p) for p in expect] and "lr" not in g
