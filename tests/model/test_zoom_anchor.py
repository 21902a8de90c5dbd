"""Zoom-in crops (``model.crop_input=image``), per-object crop maps sampled at image pixels, and
keypoints anchored on the coarse pose (``model.kp_anchor``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sphpose_cli.experiments.ablation.suites import VARIANTS, variant_overrides
from sphpose_cli.model.crops import crop_maps, mask_boxes
from sphpose_cli.model.graph.sampling import sample_feature_maps
from sphpose_cli.model.instances import as_bool_mask
from sphpose_cli.model.network import build_model
from sphpose_cli.model.poses import refined_pose
from sphpose_cli.model.zoom import ZOOM_CHANNELS, ZoomCNN, zoom_inputs

ZOOM = ["model.crop_input=image", "model.zoom_size=16", "model.zoom_widths=4,6,8"]


def _objects(batch):
    return [dict(b=b, cls=int(i["cls"]), mask=as_bool_mask(i["mask"])) for b, lst in enumerate(batch["instances"])
            for i in lst]


def test_zoom_inputs_channels(tiny):
    """RGB is the image's crop; the mask channel is 1 inside the (rectangular) mask; the tiny
    objects have constant depth, so the relative depth is 0 where valid and validity is 1
    exactly on the mask's interior and 0 off it."""
    batch = tiny.batch()
    objs = _objects(batch)
    boxes = torch.tensor(mask_boxes([o["mask"] for o in objs], 0.15), dtype=torch.float32)
    b_idx = torch.tensor([o["b"] for o in objs])
    masks = torch.from_numpy(np.stack([o["mask"] for o in objs])).float()[:, None]
    z_ref = torch.tensor([float(batch["depth"][o["b"], 0][torch.from_numpy(o["mask"])].median()) for o in objs])
    x = zoom_inputs(batch["rgb"], batch["depth"], masks, b_idx, boxes, 16, z_ref, torch.full((4,), 0.1))
    assert x.shape == (4, ZOOM_CHANNELS, 16, 16)
    torch.testing.assert_close(x[:, :3], crop_maps(batch["rgb"], b_idx, boxes, 16))
    inside = x[:, 3] > 0.999
    assert inside[:, 8, 8].all() and not inside[:, 0, 0].any()
    valid = x[:, 5] > 0
    assert torch.equal(valid & inside, inside) and not valid[:, 0, 0].any()
    assert x[:, 4][valid].abs().max() < 1e-5
    no_depth = zoom_inputs(batch["rgb"], None, masks, b_idx, boxes, 16, z_ref, torch.full((4,), 0.1))
    assert torch.equal(no_depth[:, 4:], torch.zeros_like(no_depth[:, 4:]))
    f4, f2 = ZoomCNN((4, 6, 8))(x)
    assert f4.shape == (4, 6, 4, 4) and f2.shape == (4, 4, 8, 8)


def test_crop_maps_sampled_at_image_pixels_equal_the_image_maps():
    """A map linear in (u, v) is reproduced exactly by bilinear crops and look-ups, so sampling the
    per-object crops at image pixels (``boxes``) equals sampling the image map there."""
    H, W = 40, 50
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64), indexing="ij")
    maps = torch.stack([0.3 * u - 0.1 * v + 2, 0.05 * v]).expand(2, 2, H, W).clone()
    maps[1] *= -1.5
    boxes = torch.tensor([[20.0, 15.0, 16.0], [30.0, 22.0, 11.0], [25.0, 20.0, 24.0]], dtype=torch.float64)
    b_idx = torch.tensor([0, 1, 1])
    crops = crop_maps(maps, b_idx, boxes, 12)
    rng = np.random.default_rng(0)
    # points well inside each box (the crop's outer half-cells are extrapolated by 'border')
    uv = boxes[:, None, :2] + torch.from_numpy(rng.uniform(-0.35, 0.35, (3, 20, 2))) * boxes[:, None, 2:3]
    direct = sample_feature_maps([maps], b_idx, uv, (H, W))
    via_crops = sample_feature_maps([crops], torch.arange(3), uv, (H, W), boxes)
    torch.testing.assert_close(via_crops, direct, rtol=0, atol=1e-9)


def test_zoom_network_trains_and_equals_per_object(tiny):
    """The zoom path reaches its parameters, and (eval mode) N objects = each object alone."""
    torch.manual_seed(0)
    net = build_model(tiny.config(*ZOOM, "sphere.norm=true"), tiny.meta())
    batch = tiny.batch()
    net(batch)["loss"].backward()
    missing = [n for n, p in net.named_parameters() if p.requires_grad and p.grad is None]
    assert not missing, missing[:5]
    assert all(float(p.grad.abs().sum()) > 0 for n, p in net.named_parameters() if n.startswith("zoom."))
    assert net.seg.final is None   # the segmentation CNN only segments
    assert any(n.startswith("rot_head.stack.norms.") for n, _ in net.named_parameters())
    net.eval()
    objs = _objects(batch)
    depth = batch["depth"][:, 0].numpy()
    with torch.no_grad():
        seg = net.seg(batch["rgb"])
        all_ = net._objects(seg, objs, batch["K"], depth, np.random.default_rng(0), rgb=batch["rgb"])
        for i, o in enumerate(objs):
            one = net._objects(seg, [o], batch["K"], depth, np.random.default_rng(0), rgb=batch["rgb"])
            torch.testing.assert_close(all_["rot_out"]["coeffs"][i], one["rot_out"]["coeffs"][0], rtol=0, atol=1e-5)


def test_anchored_keypoints_with_zero_residual_give_the_coarse_pose(tiny):
    """With the graph's output layer zeroed (no residual, no deformation), every vertex votes the
    anchor keypoints R_coarse · kp + t_coarse, so the fitted pose is (R_coarse, t_coarse)."""
    torch.manual_seed(0)
    cfg = tiny.config(*ZOOM, "model.kp_anchor=true")
    net = build_model(cfg, tiny.meta()).eval()
    assert net.baseline is not None
    batch = tiny.batch()
    assert_zero_residual_gives_the_coarse_pose(net, cfg, batch)


def assert_zero_residual_gives_the_coarse_pose(net, cfg, batch):
    """With the decoder's output layer zeroed, the fitted pose of every object of ``batch`` is
    (R_coarse, t_coarse) (eval mode; ``net`` has ``model.kp_anchor`` and a baseline head): the
    keypoint fit, before the translation's depth alignment (``model.t_align``)."""
    from sphpose_cli.config import with_inference_overrides

    cfg = with_inference_overrides(cfg, ["model.t_align=none"])
    net.eval()
    for p in net.decoder.groups[-1][-1].parameters():
        p.data.zero_()
    objs = _objects(batch)
    depth = batch["depth"][:, 0].numpy()
    with torch.no_grad():
        out = net._objects(net.seg(batch["rgb"]), objs, batch["K"], depth, np.random.default_rng(0), rgb=batch["rgb"])
    for i, o in enumerate(objs):
        ci = o["cls"] - 1
        R, t = refined_pose(out, i, o["mask"], batch["K"][o["b"]].double().numpy(), depth[o["b"]],
                            net.kp_model[ci].double().numpy(), float(net.diam[ci]),
                            net.meta.model_points[net.meta.obj_of(o["cls"])], cfg)
        np.testing.assert_allclose(R, out["R_coarse"][i].double().numpy(), atol=1e-4)
        np.testing.assert_allclose(t, out["base_t"][i].double().numpy(), atol=1e-5)


def test_translation_loss_is_the_baselines_centre_l1_in_diameters(tiny):
    """``loss.w_trans`` > 0 adds ``loss_trans`` = mean (|dx| + |dy| + |dz|) / diameter of the
    baseline head's translation; at 0 the term is absent (the paper's losses)."""
    from sphpose_cli.model.object_losses import object_losses

    torch.manual_seed(0)
    batch = tiny.batch()
    objs = [dict(b=b, cls=int(i["cls"]), obj_id=int(i["obj_id"]), mask=as_bool_mask(i["mask"]), R=i["R_m2c"], t=i["t_m2c"])
            for b, lst in enumerate(batch["instances"]) for i in lst]
    for w, present in ((0.0, False), (0.5, True)):
        net = build_model(tiny.config(*ZOOM, "model.kp_anchor=true", f"loss.w_trans={w}"), tiny.meta())
        out = net._objects(net.seg(batch["rgb"]), objs, batch["K"], batch["depth"][:, 0].numpy(),
                           np.random.default_rng(0), rgb=batch["rgb"])
        res = object_losses(net, out, objs, np.random.default_rng(0))
        assert ("loss_trans" in res) is present
    t_gt = torch.stack([o["t"] for o in objs]).double()
    diam = net.diam[out["cls"] - 1].double()
    expect = ((out["base_t"].double() - t_gt).abs().sum(-1) / diam).mean()
    torch.testing.assert_close(res["loss_trans"].double(), expect, rtol=1e-5, atol=1e-7)
    full = net(batch)
    assert "loss_trans" in full and torch.isfinite(full["loss"])


def test_segmentation_reading_depth_with_dice_trains_and_predicts(tiny):
    """``seg.in_depth`` + ``loss.seg_dice``: the training loss back-propagates into the depth
    filters of the encoder, and inference runs on the same inputs."""
    torch.manual_seed(0)
    net = build_model(tiny.config(*ZOOM, "seg.in_depth=true", "loss.seg_dice=1"), tiny.meta())
    assert net.seg.encoder.conv1.in_channels == 5
    batch = tiny.batch()
    out = net(batch)
    out["loss"].backward()
    g = net.seg.encoder.conv1.weight.grad
    assert g is not None and float(g[:, 3:].abs().sum()) > 0
    dets = net.predict(batch["rgb"], batch["depth"], batch["K"])
    assert len(dets) == batch["rgb"].shape[0]
    rgb_only = build_model(tiny.config(*ZOOM, "seg.in_depth=true", "model.use_depth=false"), tiny.meta())
    assert rgb_only.seg.encoder.conv1.in_channels == 3
    assert rgb_only.segment(batch["rgb"], batch["depth"])["logits"].shape[1] == tiny.meta().num_classes


def test_spatial_baseline_head_sees_where_the_object_lies():
    """Pooled features are blind to position: a blob shifted inside the crop gives the same
    pooled output (up to border effects), while ``model.base_spatial`` makes (du, dv) depend on it."""
    from sphpose_cli.model.heads import BaselineHead

    torch.manual_seed(0)
    x = torch.zeros(2, 4, 16, 16)
    x[0, :, 4:8, 4:8] = 1.0
    x[1, :, 8:12, 8:12] = 1.0                      # the same blob, 4 pixels right and down
    pooled, spatial = BaselineHead(4, 32), BaselineHead(4, 32, spatial=True)
    for head in (pooled, spatial):
        torch.nn.init.normal_(head.mlp[-1].weight)
    with torch.no_grad():
        a, b = pooled(x), spatial(x)
    assert torch.allclose(a[0], a[1], atol=1e-5)
    assert not torch.allclose(b[0, 6:8], b[1, 6:8], atol=1e-3)
    assert b.shape == (2, 9)


def test_soft_argmax_is_the_expected_cell_centre():
    from sphpose_cli.model.heads import soft_argmax

    peak = torch.full((1, 4, 4), -1e9)
    peak[0, 1, 3] = 0.0                                  # row 1, column 3
    assert torch.allclose(soft_argmax(peak), torch.tensor([[(2 * 3 + 1) / 4 - 1, (2 * 1 + 1) / 4 - 1]]))
    two = torch.full((1, 2, 2), math.log(1.0))           # uniform over the four cells: the crop's centre
    assert torch.allclose(soft_argmax(two), torch.zeros(1, 2), atol=1e-7)
    w = torch.tensor([[[0.0, math.log(3.0)], [-1e9, -1e9]]])       # 1 : 3 on the top row
    assert torch.allclose(soft_argmax(w), torch.tensor([[0.25 * -0.5 + 0.75 * 0.5, -0.5]]))


def test_softargmax_centre_starts_at_the_box_centre_and_follows_the_object():
    """``model.base_centre=softargmax``: with its zero-initialised heatmap the head's (du, dv) is the
    regression's alone; once the heatmap peaks on a blob, (du, dv) moves with the blob by the
    blob's shift in half-sides of the crop."""
    from sphpose_cli.model.heads import BaselineHead

    torch.manual_seed(0)
    x = torch.zeros(2, 4, 16, 16)
    x[0, :, 4:8, 4:8] = 1.0
    x[1, :, 8:12, 8:12] = 1.0
    plain, soft = BaselineHead(4, 32), BaselineHead(4, 32, centre="softargmax")
    soft.load_state_dict({**plain.state_dict(), **{k: v for k, v in soft.state_dict().items() if k.startswith("heat")}})
    with torch.no_grad():
        assert torch.allclose(plain(x), soft(x))
        soft.heat.weight.fill_(5.0)                      # a heatmap peaked on the blob
        d = soft(x)[1, 6:8] - soft(x)[0, 6:8]
    assert torch.allclose(d, torch.tensor([0.5, 0.5]), atol=0.05)   # 4 of 16 cells = half a half-side
    det = BaselineHead(4, 32, centre="softargmax_detached")
    det.load_state_dict(soft.state_dict())

    def crop_grad(head):
        xi = x.clone().requires_grad_(True)
        head(xi)[:, 6:8].sum().backward()
        return xi.grad

    g_plain, g_soft, g_det = crop_grad(plain), crop_grad(soft), crop_grad(det)
    assert torch.equal(g_det, g_plain)                   # detached: only the regression's gradient reaches the crop
    assert not torch.allclose(g_soft, g_plain)           # the heatmap's too


def _recipe_config(tiny, *extra):
    """The tiny sizes with the mini profile's training recipe kept (TINY without its resets)."""
    from sphpose_cli.config import load_config

    from tests.model.conftest import TINY
    sizes = TINY[:TINY.index("model.crop_input=features")]
    return load_config("mini", overrides=sizes + ["model.zoom_size=16", "model.zoom_widths=4,6,8"] + list(extra))


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_every_ablation_variant_trains_on_the_recipe(tiny, variant):
    """Each ablation row (``experiments/ablation/suites.py``) on the mini recipe: the network's
    losses and the object phase's back-propagate, and inference runs."""
    from sphpose_cli.engine.object_phase import build_crop_cache, object_phase_losses

    train, _ = variant_overrides(variant)
    torch.manual_seed(0)
    cfg = _recipe_config(tiny, *train)
    net = build_model(cfg, tiny.meta())
    batch = tiny.batch()
    out = net(batch)
    out["loss"].backward()
    assert torch.isfinite(out["loss"])
    frames = [{"rgb": batch["rgb"][i], "depth": batch["depth"][i], "K": batch["K"][i],
               "instances": batch["instances"][i]} for i in range(batch["rgb"].shape[0])]
    cache = build_crop_cache(net, frames)
    res = object_phase_losses(net, cache, torch.arange(len(cache)), torch.zeros(len(cache)))
    res["loss"].backward()
    assert torch.isfinite(res["loss"])
    dets = net.predict(batch["rgb"], batch["depth"] if cfg.model.use_depth else None, batch["K"])
    assert len(dets) == batch["rgb"].shape[0]


def test_training_crops_jitter_their_boxes_and_inference_crops_do_not(tiny):
    """``data.crop_shift`` / ``crop_scale`` in the epochs (``PoseNet._objects``): in training every
    box moves by at most ``shift · side`` per axis and its side changes by at most ``scale``, and
    some do; in eval mode the boxes are the masks' own (``crops.mask_boxes``)."""
    torch.manual_seed(0)
    net = build_model(tiny.config(*ZOOM, "data.crop_shift=0.1", "data.crop_scale=0.2"), tiny.meta())
    batch = tiny.batch()
    objs = _objects(batch)
    depth = batch["depth"][:, 0].numpy()
    own = torch.tensor(mask_boxes([o["mask"] for o in objs], net.cfg.model.crop_margin), dtype=torch.float32)
    with torch.no_grad():
        seg = net.seg(batch["rgb"])
        net.eval()
        plain = net._objects(seg, objs, batch["K"], depth, np.random.default_rng(0), rgb=batch["rgb"])["boxes"]
        net.train()
        moved = net._objects(seg, objs, batch["K"], depth, np.random.default_rng(0), rgb=batch["rgb"])["boxes"]
    torch.testing.assert_close(plain, own)
    side = own[:, 2]
    assert bool(((moved[:, :2] - own[:, :2]).abs() <= 0.1 * side[:, None] + 1e-4).all())
    assert bool(((moved[:, 2] / side - 1).abs() <= 0.2 + 1e-6).all())
    assert float((moved - own).abs().max()) > 0.1


def _spy_coarse_stage(net) -> list:
    """Record ``(boxes, K, cls, z_ref)`` of every call of ``net.coarse_stage`` (which still runs)."""
    seen, coarse = [], net.coarse_stage

    def spy(crop, boxes, K, cls, z_ref):
        seen.append((boxes, K, cls, z_ref))
        return coarse(crop, boxes, K, cls, z_ref)

    net.coarse_stage = spy
    return seen


@pytest.mark.parametrize("use_depth", [False, True])
def test_without_depth_the_size_prior_follows_the_jittered_box(tiny, use_depth):
    """``crops.follow_box`` in the epochs: without depth the baseline head's reference depth is
    the size prior of the box the crop is taken on, moved or not (``fx · d · (1 + 2 m) / side``,
    as a predicted mask's box gives at inference); with depth it is the mask's median depth, the
    same whatever the box."""
    torch.manual_seed(0)
    net = build_model(tiny.config(*ZOOM, "data.crop_shift=0.1", "data.crop_scale=0.2",
                                  f"model.use_depth={str(use_depth).lower()}"), tiny.meta())
    batch = tiny.batch()
    objs = _objects(batch)
    depth = batch["depth"][:, 0].numpy() if use_depth else None
    seen = _spy_coarse_stage(net)
    with torch.no_grad():
        seg = net.seg(batch["rgb"])
        net.eval()
        net._objects(seg, objs, batch["K"], depth, np.random.default_rng(0), rgb=batch["rgb"])
        net.train()
        net._objects(seg, objs, batch["K"], depth, np.random.default_rng(0), rgb=batch["rgb"])
    (b0, _, _, z0), (b1, K, cls, z1) = seen
    assert float((b1[:, 2] / b0[:, 2] - 1).abs().max()) > 0.05          # the boxes did change size
    if use_depth:
        torch.testing.assert_close(z1, z0)
    else:
        prior = lambda b: K[:, 0, 0] * net.diam[cls - 1] * (1 + 2 * net.cfg.model.crop_margin) / b[:, 2]  # noqa: E731
        torch.testing.assert_close(z0, prior(b0))
        torch.testing.assert_close(z1, prior(b1))


def test_object_phase_size_prior_follows_the_jittered_box(tiny):
    """The object phase's jitter (``object_phase_losses``) moves the size prior with the box too
    when there is no depth: the cached ``z_ref`` times the old side over the new."""
    from sphpose_cli.engine.object_phase import build_crop_cache, object_phase_losses

    torch.manual_seed(0)
    net = build_model(tiny.config(*ZOOM, "data.crop_scale=0.2", "model.use_depth=false"), tiny.meta())
    batch = tiny.batch()
    frames = [{"rgb": batch["rgb"][i], "depth": batch["depth"][i], "K": batch["K"][i],
               "instances": batch["instances"][i]} for i in range(batch["rgb"].shape[0])]
    cache = build_crop_cache(net, frames)
    seen = _spy_coarse_stage(net)
    idx = torch.arange(len(cache))
    object_phase_losses(net, cache, idx, torch.zeros(len(cache)), torch.rand(len(cache), 3))
    boxes, _, _, z_ref = seen[0]
    assert float((boxes[:, 2] / cache.boxes[:, 2] - 1).abs().max()) > 0.05
    torch.testing.assert_close(z_ref, cache.z_ref * cache.boxes[:, 2] / boxes[:, 2])


def test_object_cnn_computes_the_fine_map_of_the_first_crops_only():
    """``n_fine``: the stride-2 map of the graph's objects only (eval mode: the same values as
    the whole batch's first rows); 0 gives the stride-4 map alone and trains nothing of the rest."""
    torch.manual_seed(0)
    cnn = ZoomCNN((4, 6, 8)).eval()
    x = torch.randn(5, ZOOM_CHANNELS, 16, 16)
    full, part, none = cnn(x), cnn(x, 2), cnn(x, 0)
    assert [t.shape[0] for t in full] == [5, 5] and [t.shape[0] for t in part] == [5, 2] and len(none) == 1
    torch.testing.assert_close(part[0], full[0])
    torch.testing.assert_close(part[1], full[1][:2])
    torch.testing.assert_close(none[0], full[0])
    cnn.train()
    cnn(x, 0)[0].sum().backward()
    assert all(p.grad is None for p in cnn.d2.parameters())
    assert all(p.grad is not None for p in cnn.d4.parameters())


def test_conv_weights_are_channels_last_and_their_values_load_into_any_layout(tiny):
    """build_model keeps convolution weights channels-last (oneDNN's faster CPU path); a state
    dict moves between that layout and the default one with the same outputs."""
    torch.manual_seed(0)
    cfg = tiny.config(*ZOOM)
    net = build_model(cfg, tiny.meta()).eval()
    convs = [m.weight for m in net.modules() if isinstance(m, torch.nn.Conv2d)]
    assert convs and all(w.is_contiguous(memory_format=torch.channels_last) for w in convs)
    plain = build_model(cfg, tiny.meta()).to(memory_format=torch.contiguous_format).eval()
    plain.load_state_dict(net.state_dict())
    x = torch.randn(3, ZOOM_CHANNELS, 16, 16)
    with torch.no_grad():
        a, b = net.zoom_stage(x), plain.zoom_stage(x)
        torch.testing.assert_close(a[1], b[1], rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(net.rot_head(a[1])["coeffs"], plain.rot_head(b[1])["coeffs"], rtol=1e-4, atol=1e-4)
