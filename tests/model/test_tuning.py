"""The CPU-speed and learning changes of the mini/small profiles: one-call per-image sampling,
centre-relative keypoint votes, the global object descriptor, batched MeanShift, and the
noiseless plumbing check (GT keypoint offsets through voting and fitting give the GT pose)."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from sphpose_cli.model.crops import grid_sample_per_image
from sphpose_cli.model.graph import meanshift_mode
from sphpose_cli.model.graph.voting import meanshift_modes
from sphpose_cli.model.heads import GlobalContext
from sphpose_cli.model.instances import as_bool_mask
from sphpose_cli.model.network import build_model
from sphpose_cli.model.poses import final_pose


def test_grid_sample_per_image_equals_per_image_calls():
    g = torch.Generator().manual_seed(0)
    maps = torch.randn(3, 5, 7, 9, generator=g)
    idx = torch.tensor([2, 0, 2, 2, 1, 0])
    grid = torch.rand(6, 4, 3, 2, generator=g) * 2.4 - 1.2            # some points off the map
    for mode in ("zeros", "border"):
        got = grid_sample_per_image(maps, idx, grid, mode)
        want = torch.cat([F.grid_sample(maps[b:b + 1], grid[i:i + 1], padding_mode=mode, align_corners=False)
                          for i, b in enumerate(idx.tolist())])
        torch.testing.assert_close(got, want, rtol=0, atol=1e-6)
    assert grid_sample_per_image(maps, idx[:0], grid[:0]).shape == (0, 5, 4, 3)


def test_grid_sample_per_image_gradient_reaches_only_sampled_images():
    maps = torch.zeros(3, 2, 4, 4, requires_grad=True)
    grid = torch.zeros(2, 1, 1, 2)                                     # the map centre
    grid_sample_per_image(maps, torch.tensor([1, 1]), grid).sum().backward()
    per_image = maps.grad.abs().sum(dim=(1, 2, 3))
    assert per_image[0] == 0 and per_image[2] == 0
    # two look-ups at the centre of a 4×4 map: weight 1/4 on each of the 4 middle cells, ×2 objects
    torch.testing.assert_close(maps.grad[1, 0, 1:3, 1:3], torch.full((2, 2), 0.5))


def test_global_context_ignores_invalid_vertices_and_order():
    torch.manual_seed(0)
    ctx = GlobalContext(4, 8, 3)
    h = torch.randn(2, 6, 4)
    valid = torch.tensor([[1, 1, 0, 1, 0, 0], [0, 0, 0, 0, 0, 0]], dtype=torch.bool)
    out = ctx(h, valid)
    h2 = h.clone()
    h2[0, ~valid[0]] = 1e3                                              # invalid rows cannot matter
    perm = torch.randperm(6)
    torch.testing.assert_close(ctx(h2, valid), out)
    torch.testing.assert_close(ctx(h[:, perm], valid[:, perm]), out)
    torch.testing.assert_close(out[1], ctx.net(h[1]).amax(dim=0))        # no valid vertex: all of them


def test_kp_relative_votes_are_centre_plus_the_raw_output(tiny):
    """With ``kp_relative`` every vertex votes the centroid + (raw head output) · diameter, so
    a vertex's own position no longer enters its vote. The raw output is the same network's
    with ``kp_relative=false`` (same seed, same graphs): a vote there is vertex + output · d."""
    batch = tiny.batch()
    heads = {}
    for rel in (True, False):
        torch.manual_seed(0)
        net = build_model(tiny.config(f"model.kp_relative={rel}"), tiny.meta()).eval()
        objs = [dict(b=b, cls=int(i["cls"]), mask=as_bool_mask(i["mask"])) for b, lst in enumerate(batch["instances"])
                for i in lst]
        with torch.no_grad():
            out = net._objects(net.seg(batch["rgb"]), objs, batch["K"], batch["depth"][:, 0].numpy(),
                               np.random.default_rng(0))
        heads[rel] = out["heads"]
    raw, d = heads[False], net.diam[out["cls"] - 1][:, None, None, None]
    votes = heads[True]["vertices"][:, :, None] + heads[True]["kp_offsets"] * d
    torch.testing.assert_close(votes, raw["centre"][:, None, None] + raw["kp_offsets"] * d, atol=1e-6, rtol=0)
    torch.testing.assert_close(heads[True]["vertices"], raw["vertices"])   # the deformation is untouched
    # the off mode: votes differ from vertex to vertex by the vertex positions themselves
    off_votes = raw["vertices"][:, :, None] + raw["kp_offsets"] * d
    assert not torch.allclose(off_votes, votes, atol=1e-4)


def _gt_pose_through_fit(tiny, extra):
    """Feed exact keypoint offsets through voting + fitting; return the worst pose error."""
    torch.manual_seed(0)
    net = build_model(tiny.config(*extra, "model.t_align=none", "model.rgb_translation=none"),
                      tiny.meta()).eval()                                          # the fit alone
    batch = tiny.batch(seed=3)
    objs = [dict(b=b, cls=int(i["cls"]), obj_id=int(i["obj_id"]), mask=as_bool_mask(i["mask"]), R=i["R_m2c"],
                 t=i["t_m2c"]) for b, lst in enumerate(batch["instances"]) for i in lst]
    depth_np = batch["depth"][:, 0].numpy()
    with torch.no_grad():
        out = net._objects(net.seg(batch["rgb"]), objs, batch["K"], depth_np, np.random.default_rng(0))
    h = out["heads"]
    ci = out["cls"] - 1
    d = net.diam[ci][:, None, None, None]
    R_gt = torch.stack([o["R"] for o in objs])
    t_gt = torch.stack([o["t"] for o in objs])
    kp_cam = net.kp_model[ci] @ R_gt.transpose(1, 2) + t_gt[:, None]
    h["kp_offsets"] = (kp_cam[:, None] - h["vertices"][:, :, None]) / d          # exact offsets, diameters
    err = 0.0
    for j, o in enumerate(objs):
        R, t = final_pose(out, j, o["mask"], batch["K"][o["b"]].double().numpy(),
                          depth_np[o["b"]] if net.cfg.model.use_depth else None,   # PnP without
                          net.kp_model[ci[j]].double().numpy(), float(net.diam[ci[j]]),
                          net.meta.model_points[o["obj_id"]], net.cfg)
        err = max(err, np.abs(R - o["R"].double().numpy()).max(), np.abs(t - o["t"].double().numpy()).max())
    return err


def test_gt_offsets_through_voting_and_fitting_give_the_gt_pose(tiny):
    assert _gt_pose_through_fit(tiny, []) < 1e-5                                  # depth, Kabsch, centre t
    assert _gt_pose_through_fit(tiny, ["model.t_from_centre=false"]) < 1e-5
    assert _gt_pose_through_fit(tiny, ["model.use_depth=false"]) < 1e-3          # PnP on projections


def test_batched_meanshift_equals_one_set_at_a_time():
    rng = np.random.default_rng(0)
    sets = np.stack([c + rng.normal(0, 0.01, (40, 3)) for c in rng.uniform(-0.2, 0.2, (5, 3))])
    sets[:, :8] = rng.uniform(-0.5, 0.5, (5, 8, 3))                   # outliers
    got = meanshift_modes(sets, 0.03, np.random.default_rng(1), cap=100, n_seeds=100)
    for g, v in zip(got, sets):                                        # no subsampling: no randomness
        np.testing.assert_allclose(g, meanshift_mode(v, 0.03, np.random.default_rng(7), cap=100, n_seeds=100),
                                   atol=1e-12)
    truth = sets[:, 8:].mean(axis=1)
    assert np.abs(got - truth).max() < 0.01
