"""PoseNet: forward+backward reaches every used parameter, every variant trains and predicts,
determinism; the batched graph adapter equals the graph package's per-object decoder."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sphpose_cli.geometry.rotations import is_rotation
from sphpose_cli.model.batched_graph import decode_batched, graph_input
from sphpose_cli.model.network import STAGES, build_model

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
    depth = None if name == "plane" else batch["depth"]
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
    assert _modules(["model.regression=cnn"]) == {"rot_head", "point_head"}
    assert _modules(["model.regression=cnn", "model.target=parameter"]) == {"rot_head", "baseline"}
    net = build_model(tiny.config("model.target=parameter"), tiny.meta())
    assert net.decoder.param_head is not None
    assert build_model(tiny.config(), tiny.meta()).decoder.param_head is None


def _used_modules(tiny, extra):
    net = build_model(tiny.config(*extra), tiny.meta())
    return {n for n in ("rot_head", "baseline", "decoder", "point_head") if getattr(net, n) is not None}


def test_losses_match_the_weights(tiny):
    _, _, out = _train_step(tiny, ["loss.w_seg=0.5", "loss.w_sph=0", "loss.w_cd=2", "loss.w_kp=3"])
    expect = 0.5 * out["loss_seg"] + 2 * out["loss_cd"] + 3 * out["loss_kp"]
    assert torch.allclose(out["loss"], expect, rtol=1e-5)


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

    def fake(rgb):
        out = orig(rgb)
        out["logits"] = 10.0 * torch.nn.functional.one_hot(batch["label"], 3).permute(0, 3, 1, 2).float()
        return out

    net.seg.forward = fake
    dets = net.predict(batch["rgb"], batch["depth"], batch["K"])
    assert sorted(d.obj_id for d in dets[0]) == [1, 5]
    m = [d for d in dets[0] if d.obj_id == 1][0].mask
    assert np.array_equal(m, batch["instances"][0][0]["mask"].numpy())


def test_batched_decoder_equals_per_object_decoder(tiny):
    torch.manual_seed(0)
    net = build_model(tiny.config("model.target=parameter"), tiny.meta())
    batch = tiny.batch()
    seg = net.seg.eval()(batch["rgb"])
    rng = np.random.default_rng(0)
    objs = [(b, inst["mask"].numpy()) for b in range(2) for inst in batch["instances"][b]]
    graphs = [graph_input(mk, batch["K"][b].double().numpy(), batch["depth"][b, 0].numpy(), 0.5,
                          net.cfg.graph, rng, "stratified") for b, mk in objs]
    sph = torch.randn(len(objs), net.cfg.graph.num_vertices, net.c_sph)
    idx = torch.tensor([b for b, _ in objs])
    out = decode_batched(net.decoder, seg["taps"], idx, (48, 64), graphs, sph)
    for i, (b, _) in enumerate(objs):
        ref = net.decoder([t[b:b + 1] for t in seg["taps"]], (48, 64), graphs[i], sph[i])
        for k in ("vertices", "kp_offsets", "uv", "centre", "params"):
            assert torch.allclose(out[k][i], ref[k], atol=1e-5), k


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
