"""PoseNet: forward+backward reaches every used parameter, every variant trains and predicts,
each loss weight scales its own term, determinism, N objects = N single objects."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sphpose_cli.geometry.rotations import is_rotation
from sphpose_cli.model.instances import as_bool_mask
from sphpose_cli.model.network import STAGES, build_model
from sphpose_cli.model.seg_loss import centre_offset_targets

VARIANTS = {
    "paper": [],
    "mlp": ["sphere.head=mlp"],
    "closest": ["graph.matching=closest"],
    "cnn_parameter": ["model.regression=cnn", "model.target=parameter"],
    "cnn_keypoints": ["model.regression=cnn"],
    "graph_parameter": ["model.target=parameter"],
    "without_sl": ["model.use_sphere=false"],
    "coarse": ["model.refine=false"],
    "plane": ["model.use_depth=false"],
    "icp": ["model.icp=true"],
    "poisson": ["model.sampler=poisson"],
    "zoom": ["model.crop_input=image", "model.zoom_size=16", "model.zoom_widths=4,4,8"],
    "anchored": ["model.kp_anchor=true", "sphere.norm=true"],
    "zoom_plane_anchored": ["model.crop_input=image", "model.zoom_size=16", "model.zoom_widths=4,4,8",
                            "model.kp_anchor=true", "model.use_depth=false", "model.rgb_translation=silhouette"],
    "centre_offsets": ["seg.centre_offsets=true", "seg.merge_centre=0.25"],
}


def _train_step(tiny, extra, seed=0):
    torch.manual_seed(seed)
    net = build_model(tiny.config(*extra), tiny.meta())
    batch = tiny.batch()
    out = net(batch)
    out["loss"].backward()
    return net, batch, out


@pytest.mark.parametrize("name", list(VARIANTS))
def test_variant_trains_and_predicts(tiny, name):
    net, batch, out = _train_step(tiny, VARIANTS[name])
    assert all(torch.isfinite(v) and v.dim() == 0 for v in out.values())
    missing = [n for n, p in net.named_parameters() if p.requires_grad and p.grad is None]
    assert not missing, f"no gradient reached {missing[:5]}"
    dead = [n for n, p in net.named_parameters() if p.grad is not None and not torch.isfinite(p.grad).all()]
    assert not dead
    net.cfg.model.oracle_masks = True
    depth = None if "plane" in name else batch["depth"]
    dets = net.predict(batch["rgb"], depth, batch["K"], batch["instances"])
    assert [len(d) for d in dets] == [2, 2]
    for d in dets[0]:
        assert d.obj_id in (1, 5) and is_rotation(d.R_m2c, 1e-5) and is_rotation(d.R_coarse, 1e-5)
        assert d.t_m2c.shape == (3,) and np.isfinite(d.t_m2c).all()
        assert set(d.timings) == set(STAGES) and all(v >= 0 for v in d.timings.values())
        assert d.mask.shape == (48, 64) and d.mask.any()


def test_variant_modules_follow_the_switches(tiny):
    _modules = lambda extra: _used_modules(tiny, extra)  # noqa: E731
    assert _modules([]) == {"rot_head", "decoder"}
    assert _modules(["model.use_sphere=false"]) == {"baseline", "decoder"}
    assert _modules(["model.refine=false"]) == {"rot_head", "baseline"}
    assert _modules(["model.crop_input=image", "model.zoom_size=16"]) == {"zoom", "rot_head", "decoder"}
    assert _modules(["model.kp_anchor=true"]) == {"rot_head", "baseline", "decoder"}
    assert _modules(["model.regression=cnn"]) == {"rot_head", "point_head"}
    assert _modules(["model.regression=cnn", "model.target=parameter"]) == {"rot_head", "baseline"}
    net = build_model(tiny.config("model.target=parameter"), tiny.meta())
    assert net.decoder.param_head is not None
    assert build_model(tiny.config(), tiny.meta()).decoder.param_head is None


def _used_modules(tiny, extra):
    net = build_model(tiny.config(*extra), tiny.meta())
    return {n for n in ("zoom", "rot_head", "baseline", "decoder", "point_head") if getattr(net, n) is not None}


WEIGHTS = {"loss_seg": "w_seg", "loss_sph": "w_sph", "loss_cd": "w_cd", "loss_kp": "w_kp", "loss_param": "w_param"}


@pytest.mark.parametrize("extra", [[], ["model.target=parameter"]])
def test_each_weight_scales_its_own_term_only(tiny, extra):
    """With one weight at 1 and the others at 0 the total is that term (to the bit); every
    term is reported and none is identically zero for a variant that trains it."""
    zeros = [f"loss.{w}=0" for w in WEIGHTS.values()]
    base = _train_step(tiny, extra + zeros)[2]
    assert base["loss"] == 0 and set(base) == {"loss", *WEIGHTS} - ({"loss_param"} if not extra else set())
    for term, w in WEIGHTS.items():
        if term not in base:
            continue
        out = _train_step(tiny, extra + zeros + [f"loss.{w}=1"])[2]
        assert torch.equal(out["loss"], out[term]) and out[term] > 0, term
        assert torch.equal(out[term], base[term]), term                # the weights do not change the terms


def test_deterministic_with_a_fixed_seed(tiny):
    a = _train_step(tiny, [], seed=3)[2]
    b = _train_step(tiny, [], seed=3)[2]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    net1, batch, _ = _train_step(tiny, [], seed=3)
    net1.cfg.model.oracle_masks = True
    p1 = net1.predict(batch["rgb"], batch["depth"], batch["K"], batch["instances"])
    p2 = net1.predict(batch["rgb"], batch["depth"], batch["K"], batch["instances"])
    assert np.array_equal(p1[0][0].R_m2c, p2[0][0].R_m2c) and np.array_equal(p1[1][1].t_m2c, p2[1][1].t_m2c)


def test_predicted_masks_path_runs(tiny):
    torch.manual_seed(0)
    net = build_model(tiny.config("model.min_mask_px=1"), tiny.meta())
    batch = tiny.batch()
    with torch.no_grad():   # make the segmentation output the GT label: class logit = 10·onehot
        net.seg.final_seg.weight.zero_()
        net.seg.final_seg.bias.zero_()
    orig = net.seg.forward

    def fake(rgb, depth=None):
        out = orig(rgb, depth)
        out["logits"] = 10.0 * torch.nn.functional.one_hot(batch["label"], 3).permute(0, 3, 1, 2).float()
        return out

    net.seg.forward = fake
    dets = net.predict(batch["rgb"], batch["depth"], batch["K"])
    assert sorted(d.obj_id for d in dets[0]) == [1, 5]
    m = [d for d in dets[0] if d.obj_id == 1][0].mask
    assert np.array_equal(m, batch["instances"][0][0]["mask"].numpy())


def test_centre_offsets_loss_weight_and_merged_fragments(tiny):
    """``seg.centre_offsets``: ``loss_offset`` is reported and weighted by ``loss.w_offset`` alone; at
    inference a fragment the segmentation gives the other class joins its object (``seg.merge_centre``)."""
    zeros = [f"loss.{w}=0" for w in WEIGHTS.values()]
    out = _train_step(tiny, ["seg.centre_offsets=true", "loss.w_offset=0"] + zeros)[2]
    assert out["loss"] == 0 and out["loss_offset"] > 0
    one = _train_step(tiny, ["seg.centre_offsets=true", "loss.w_offset=1"] + zeros)[2]
    assert torch.equal(one["loss"], one["loss_offset"]) and torch.equal(one["loss_offset"], out["loss_offset"])
    batch = tiny.batch()
    label = batch["label"].clone()
    label[0, 8:26, 20:26] = 2                       # the right 6 columns of object 1 (class 1) called class 2
    target, _ = centre_offset_targets(batch["instances"], batch["K"], 48, 64)

    def dets(merge):
        torch.manual_seed(0)
        net = build_model(tiny.config("model.min_mask_px=1", "seg.centre_offsets=true", f"seg.merge_centre={merge}"),
                          tiny.meta())
        orig = net.seg.forward

        def fake(rgb, depth=None):
            o = orig(rgb, depth)
            o["logits"] = 10.0 * torch.nn.functional.one_hot(label, 3).permute(0, 3, 1, 2).float()
            o["offsets"] = target
            return o

        net.seg.forward = fake
        return {d.obj_id: d.mask for d in net.predict(batch["rgb"], batch["depth"], batch["K"])[0]}

    gt = batch["instances"][0][0]["mask"].numpy()
    merged = dets(0.25)
    assert np.array_equal(merged[1], gt) and np.array_equal(merged[5], batch["instances"][0][1]["mask"].numpy())
    assert dets(0.0)[1].sum() == gt.sum() - 18 * 6


@pytest.mark.parametrize("extra", [[], ["model.regression=cnn"], ["model.target=parameter"],
                                   ["model.use_sphere=false", "model.global_feature=4"]])
def test_object_stage_of_n_objects_equals_each_object_alone(tiny, extra, monkeypatch):
    """What PoseNet runs: its object stage on the batch's 4 objects (2 images) gives each object
    what it gives that object alone (N = 1), the graphs being the same."""
    torch.manual_seed(0)
    net = build_model(tiny.config(*extra), tiny.meta()).eval()
    batch = tiny.batch()
    objs = [dict(b=b, cls=int(i["cls"]), mask=as_bool_mask(i["mask"])) for b, lst in enumerate(batch["instances"])
            for i in lst]
    depth = batch["depth"][:, 0].numpy()
    with torch.no_grad():
        seg = net.seg(batch["rgb"])
        rngs = [np.random.default_rng(10 + i) for i in range(len(objs))]
        one = [net._objects(seg, [o], batch["K"], depth, r) for o, r in zip(objs, rngs)]
        graphs = iter([o["graphs"][0] for o in one])
        monkeypatch.setattr("sphpose_cli.model.network.build_graph_input", lambda *a, **k: next(graphs))
        all_ = net._objects(seg, objs, batch["K"], depth, np.random.default_rng(0))   # the same graphs
    for i, single in enumerate(one):
        for k in ("R_coarse", "R_ray", "boxes"):
            torch.testing.assert_close(all_[k][i], single[k][0], rtol=0, atol=1e-5, msg=k)
        for k, v in all_["heads"].items():
            if v is not None:
                torch.testing.assert_close(v[i], single["heads"][k][0], rtol=0, atol=1e-5, msg=k)


def test_an_inference_readout_grid_reaches_the_rotation_head(tiny):
    """``sphpose infer --set sphere.readout_grid=60`` replaces the network's config after it is
    built; the rotation head reads the new one at the next prediction: the coarse rotations then
    lie on the G60 grid (``R_ray``ᵀ ``R_coarse`` is a G60 cell, in general no G20 one)."""
    from sphpose_cli.config import with_inference_overrides
    from sphpose_cli.model.sphere.so3grid import R_to_index, index_to_R

    torch.manual_seed(0)
    net = build_model(tiny.config(), tiny.meta())
    net.cfg.model.oracle_masks = True
    batch = tiny.batch()
    net.cfg = with_inference_overrides(net.cfg, ["sphere.readout_grid=60"])
    net.predict(batch["rgb"], batch["depth"], batch["K"], batch["instances"])
    assert net.rot_head.cfg.readout_grid == 60
    objs = [dict(b=b, cls=int(i["cls"]), mask=as_bool_mask(i["mask"])) for b, lst in enumerate(batch["instances"])
            for i in lst]
    net.eval()
    with torch.no_grad():
        out = net._objects(net.segment(batch["rgb"], batch["depth"]), objs, batch["K"],
                           batch["depth"][:, 0].numpy(), np.random.default_rng(0), rgb=batch["rgb"])
    R_head = (out["R_ray"].transpose(1, 2) @ out["R_coarse"]).double()
    on60 = index_to_R(R_to_index(R_head, 60), 60)
    on20 = index_to_R(R_to_index(R_head, 20), 20)
    assert torch.allclose(on60, R_head, atol=1e-4) and not torch.allclose(on20, R_head, atol=1e-4)


def test_refine_off_at_inference_keeps_the_refined_centre(tiny):
    """A refined network inferred with ``model.refine=false`` (``sphpose infer --set``): the
    rotation is the coarse one, the model's centre keypoint stays where the refined pose put it."""
    from sphpose_cli.config import with_inference_overrides

    net, batch, _ = _train_step(tiny, [])
    assert net.baseline is None
    net.cfg.model.oracle_masks = True
    refined = net.predict(batch["rgb"], batch["depth"], batch["K"], batch["instances"])
    net.cfg = with_inference_overrides(net.cfg, ["model.refine=false"])
    coarse = net.predict(batch["rgb"], batch["depth"], batch["K"], batch["instances"])
    for dr, dc in zip(refined[0], coarse[0]):
        assert np.allclose(dc.R_m2c, dr.R_coarse) and not np.allclose(dc.R_m2c, dr.R_m2c)
        c = net.kp_model[net.meta.obj_ids.index(dr.obj_id), -1].double().numpy()
        assert np.allclose(dc.R_m2c @ c + dc.t_m2c, dr.R_m2c @ c + dr.t_m2c, atol=1e-9)


def test_inference_overrides_refuse_training_keys(tiny):
    from sphpose_cli.config import with_inference_overrides
    from sphpose_cli.errors import SphposeError

    cfg = tiny.config()
    icp = with_inference_overrides(cfg, ["model.icp=true", "graph.vote_cap=77"])
    assert icp.model.icp and icp.graph.vote_cap == 77 and not cfg.model.icp
    for bad in ("sphere.grid=60", "seg.widths=8,8,8,8", "graph.matching=closest"):
        with pytest.raises(SphposeError, match="not an inference-time key"):
            with_inference_overrides(cfg, [bad])


def test_every_inference_key_is_a_config_field():
    from sphpose_cli.config import INFERENCE_KEYS, config_to_dict, profile_config

    d = config_to_dict(profile_config("paper"))
    for key in INFERENCE_KEYS:
        sect, name = key.split(".")
        assert name in d[sect], key
