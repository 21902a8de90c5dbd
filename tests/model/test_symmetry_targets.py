"""Symmetry-aware rotation targets (issue #13 item 3): canonical members, the orbit CE, soft
targets; ``loss.sym_target=none`` with one-hot CE is the paper's loss, unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from sphpose_cli.config import load_config
from sphpose_cli.errors import SphposeError
from sphpose_cli.geometry.rotations import random_rotations
from sphpose_cli.model.graph import keypoint_offset_targets
from sphpose_cli.model.meta import DatasetMeta
from sphpose_cli.model.network import build_model
from sphpose_cli.model.sphere.head import MLPHead, SphericalHead
from sphpose_cli.model.sphere.so3grid import R_to_index, index_to_R, orbit_cell_mask, soft_targets
from sphpose_cli.model.symmetry import (SymmetryGroup, axis_rotation, canonical_transforms, group_members,
                                        symmetric_targets)
from tests.toy_bop import SOLIDS, make_toy_bop

Z = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
RZ180 = np.diag([-1.0, -1.0, 1.0, 1.0])


def _rz(phi):
    return axis_rotation(Z, torch.tensor(phi, dtype=torch.float64))


def _rand(n, seed):
    return torch.as_tensor(random_rotations(n, np.random.default_rng(seed)), dtype=torch.float64)


def _two_fold(offset=(0.0, 0.0, 0.0)):
    """180° about the z line through ``offset``: x ↦ Rz(π)(x − o) + o."""
    S = RZ180.copy()
    o = np.asarray(offset)
    S[:3, 3] = o - S[:3, :3] @ o
    return SymmetryGroup.from_bop(S[None], [])


def test_rodrigues_is_the_rotation_about_the_axis():
    assert torch.allclose(_rz(math.pi / 2), torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=torch.float64),
                          atol=1e-15)
    a = torch.tensor([1.0, 2.0, 2.0], dtype=torch.float64) / 3
    R = axis_rotation(a, torch.tensor(0.7, dtype=torch.float64))
    assert torch.allclose(R @ a, a) and torch.allclose(R.trace(), 1 + 2 * torch.cos(torch.tensor(0.7, dtype=torch.float64)))


def test_canonical_member_is_the_one_closest_to_identity():
    A = _rand(6, 0)
    g = _two_fold()
    Rk, tk = canonical_transforms(A, g)
    Rz = torch.as_tensor(RZ180[:3, :3])
    want = torch.stack([torch.eye(3, dtype=torch.float64) if a.trace() >= (a @ Rz).trace() else Rz for a in A])
    assert torch.equal(Rk, want) and torch.equal(tk, torch.zeros(6, 3, dtype=torch.float64))


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.01, -0.02, 0.005)])
def test_two_fold_poses_that_differ_by_the_symmetry_get_identical_targets(offset):
    g = _two_fold(offset)
    S = torch.as_tensor(RZ180[:3, :3])
    s_t = g.disc_t[1]
    R_ray, R_a = _rand(4, 1), _rand(4, 2)
    t_a = torch.tensor([[0.05, -0.02, 0.6]] * 4, dtype=torch.float64)
    R_b, t_b = R_a @ S, (R_a @ s_t) + t_a                                  # the same image
    ci = torch.zeros(4, dtype=torch.long)
    Rc_a, tc_a, _ = symmetric_targets(R_ray, R_a, t_a, ci, [g])
    Rc_b, tc_b, _ = symmetric_targets(R_ray, R_b, t_b, ci, [g])
    assert torch.allclose(Rc_a, Rc_b, atol=1e-12) and torch.allclose(tc_a, tc_b, atol=1e-12)
    # as given, the two poses are 180° apart: different cells, different keypoint targets
    G = 20
    assert not torch.equal(R_to_index(R_ray.transpose(1, 2) @ R_a, G), R_to_index(R_ray.transpose(1, 2) @ R_b, G))
    assert torch.equal(R_to_index(R_ray.transpose(1, 2) @ Rc_a, G), R_to_index(R_ray.transpose(1, 2) @ Rc_b, G))
    kp = torch.tensor([[0.03, 0.01, 0.0], [0.0, 0.02, 0.01], [-0.01, 0.0, 0.02]], dtype=torch.float64)
    verts = torch.zeros(4, 5, 3, dtype=torch.float64)
    kt_a = keypoint_offset_targets(verts, kp @ Rc_a.transpose(1, 2) + tc_a[:, None])
    kt_b = keypoint_offset_targets(verts, kp @ Rc_b.transpose(1, 2) + tc_b[:, None])
    assert torch.allclose(kt_a, kt_b, atol=1e-12)
    assert not torch.allclose(kp @ R_a.transpose(1, 2) + t_a[:, None], kp @ R_b.transpose(1, 2) + t_b[:, None])


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.0, 0.01, 0.02)])
def test_cylinder_any_rotation_about_its_axis_gives_the_same_canonical_target(offset):
    o = torch.tensor(offset, dtype=torch.float64)
    g = SymmetryGroup.from_bop(np.zeros((0, 4, 4)), [{"axis": np.array([0.0, 0.0, 2.0]), "offset": np.array(offset)}])
    R_ray, R_gt = _rand(1, 3), _rand(1, 4)
    t_gt = torch.tensor([[0.0, 0.1, 0.8]], dtype=torch.float64)
    ci = torch.zeros(1, dtype=torch.long)
    R0, t0, _ = symmetric_targets(R_ray, R_gt, t_gt, ci, [g])
    A0 = R_ray.transpose(1, 2) @ R0
    for phi in (0.3, 1.0, 2.5, -2.0, math.pi):
        Rz = _rz(phi)
        R_phi, t_phi = R_gt @ Rz, R_gt @ (o - Rz @ o) + t_gt                # x ↦ Rz (x − o) + o first
        Rc, tc, _ = symmetric_targets(R_ray, R_phi, t_phi, ci, [g])
        assert torch.allclose(Rc, R0, atol=1e-10) and torch.allclose(tc, t0, atol=1e-10)
    # the canonical allocentric rotation is the closest to identity over the whole circle
    best = max(float((A0[0] @ _rz(2 * math.pi * i / 3600).T).trace()) for i in range(3600))
    assert float(A0[0].trace()) >= best - 1e-12


def test_group_members_of_a_cylinder_with_a_flip():
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    g = SymmetryGroup.from_bop(flip[None], [{"axis": [0, 0, 1], "offset": [0, 0, 0]}])
    R, t = group_members(g, 4)
    assert R.shape == (8, 3, 3) and torch.equal(R[0], torch.eye(3, dtype=torch.float64))
    assert torch.allclose(R[2], _rz(math.pi)) and torch.allclose(R[4], torch.as_tensor(flip[:3, :3]))
    assert torch.allclose(R[5], _rz(math.pi / 2) @ torch.as_tensor(flip[:3, :3]))
    assert torch.equal(t, torch.zeros(8, 3, dtype=torch.float64))


def _head(G=10):
    cfg = load_config("mini", overrides=[f"sphere.grid={G}", "sphere.lmax=2", "sphere.proj_bandwidth=4",
                                         "sphere.proj_channels=4", "sphere.s2_channels=4", "sphere.so3_channels=4,1"])
    return SphericalHead(cfg.sphere, 3)


def test_orbit_loss_is_minus_log_of_the_orbit_mass():
    head, G = _head(10), 10
    a, b = 17, 603
    logits = torch.zeros(1, G ** 3)
    logits[0, a], logits[0, b], logits[0, 5] = 2.0, 1.0, 3.0
    orbit = index_to_R(torch.tensor([[a, b, a]]), G).float()                # a repeated member counts once
    out = {"coeffs": torch.zeros(1, 10), "logits": logits}
    want = -math.log((math.e ** 2 + math.e) / (math.e ** 2 + math.e + math.e ** 3 + G ** 3 - 3))
    got = head.loss(out, orbit[:, 0], orbit)
    assert math.isclose(float(got), want, rel_tol=1e-5)
    mask = orbit_cell_mask(orbit, G)
    assert mask.sum() == 2 and mask[0, a] and mask[0, b]
    # an orbit of one member is the paper's one-hot CE
    one = head.loss(out, orbit[:, 0], orbit[:, :1])
    assert math.isclose(float(one), float(F.cross_entropy(logits, torch.tensor([a]))), rel_tol=1e-6)


def test_soft_targets_sum_to_one_peak_at_the_nearest_cell_and_tend_to_one_hot():
    G = 10
    R = _rand(3, 5)[:, None]
    near = R_to_index(R[:, 0], G)
    q = soft_targets(R, G, math.radians(15))
    assert torch.allclose(q.sum(1), torch.ones(3, dtype=torch.float64))
    assert torch.equal(q.argmax(1), near)
    q0 = soft_targets(R, G, math.radians(1e-3))
    assert torch.equal(q0, F.one_hot(near, G ** 3).double())


def test_soft_target_ratio_of_two_neighbouring_cells_is_the_gaussian():
    """Target on cell i; cell i+1 differs by one gamma step, a rotation of 2π/G about one axis."""
    G, i, sigma = 10, 234, math.radians(20)
    q = soft_targets(index_to_R(torch.tensor([[i]]), G), G, sigma)[0]
    d = 2 * math.pi / G
    assert math.isclose(float(q[i] / q[i + 1]), math.exp(d * d / (2 * sigma * sigma)), rel_tol=1e-9)


def test_soft_orbit_target_takes_the_nearest_member():
    G, sigma = 10, math.radians(20)
    R = _rand(2, 6)
    q2 = soft_targets(R[None], G, sigma)[0]
    w = torch.exp(-torch.stack([_cell_dist(R[k], G) for k in range(2)]).amin(0) ** 2 / (2 * sigma ** 2))
    assert torch.allclose(q2, w / w.sum(), atol=1e-12)


def _cell_dist(R, G):
    cells = index_to_R(torch.arange(G ** 3), G)
    return torch.acos((((cells * R).sum((1, 2)) - 1) / 2).clamp(-1, 1))


@pytest.mark.parametrize("sigma, orbit_members", [(0.0, 2), (15.0, 1), (15.0, 3)])
def test_streamed_loss_equals_the_dense_loss(sigma, orbit_members):
    torch.manual_seed(0)
    head = _head(10)
    out = head(torch.randn(2, 3, 8, 8))
    R = _rand(2 * orbit_members, 7).float().reshape(2, orbit_members, 3, 3)
    orbit = R if orbit_members > 1 else None
    dense = head.loss(out, R[:, 0], orbit, sigma)
    head.cfg.max_dense_logits = 100
    streamed = head.loss({k: v for k, v in out.items() if k != "logits"}, R[:, 0], orbit, sigma)
    assert torch.allclose(dense, streamed, rtol=1e-5)
    q = soft_targets(R, 10, math.radians(sigma)) if sigma else None
    if q is not None:
        assert torch.allclose(dense, -(q.float() * out["logits"].log_softmax(1)).sum(1).mean(), rtol=1e-6)


def test_mlp_orbit_loss_is_the_min_over_members():
    R = _rand(3, 8).float()
    head = MLPHead.__new__(MLPHead)
    out = {"R": R[:1]}
    want = min(float(((R[0] - R[k]) ** 2).sum()) for k in range(3))
    assert float(MLPHead.loss(head, out, R[:1], R[None])) == want == 0.0
    assert float(MLPHead.loss(head, out, R[1:2], R[None, 1:])) > 0


# ---------------------------------------------------------------- the network and the meta
def _sym_meta(tiny):
    m = tiny.meta()
    m.symmetries_discrete = {1: np.zeros((0, 4, 4)), 5: RZ180[None]}
    m.symmetries_continuous = {1: [], 5: [{"axis": np.array([0.0, 0.0, 1.0]), "offset": np.zeros(3)}]}
    return m


def _losses(tiny, meta, *extra):
    torch.manual_seed(3)
    net = build_model(tiny.config(*extra), meta)
    out = net(tiny.batch())
    out["loss"].backward()
    return out


def test_none_is_the_papers_one_hot_loss(tiny, monkeypatch):
    """Default: loss_sph is eq. 9 at the cell of R_rayᵀ R_gt and the keypoints use R_gt as given,
    whatever symmetries the meta carries; canonical on objects without symmetries changes nothing."""
    seen = {}
    torch.manual_seed(3)
    net = build_model(tiny.config(), _sym_meta(tiny))
    orig = net._object_losses
    monkeypatch.setattr(net, "_object_losses", lambda out, objs, K, rng: seen.update(out=out, objs=objs) or
                        orig(out, objs, K, rng))
    res = net(tiny.batch())
    out, objs = seen["out"], seen["objs"]
    R_gt = torch.stack([torch.as_tensor(o["R"]) for o in objs])
    want = F.cross_entropy(out["rot_out"]["logits"], R_to_index(out["R_ray"].transpose(1, 2) @ R_gt, net.rot_head.G))
    assert torch.equal(res["loss_sph"], want)
    base = _losses(tiny, tiny.meta())
    for k in base:
        assert torch.equal(res[k], base[k]), k
    plain = _losses(tiny, tiny.meta(), "loss.sym_target=canonical")
    for k in base:
        assert torch.equal(plain[k], base[k]), k


@pytest.mark.parametrize("extra", [["loss.sym_target=canonical"], ["loss.sym_target=orbit"],
                                   ["loss.sym_target=orbit", "loss.sph_soft_sigma_deg=15"],
                                   ["loss.sph_soft_sigma_deg=15"], ["loss.sym_target=orbit", "sphere.head=mlp"]])
def test_symmetric_targets_train(tiny, extra):
    base = _losses(tiny, _sym_meta(tiny))
    out = _losses(tiny, _sym_meta(tiny), *extra)
    assert torch.isfinite(out["loss"]) and torch.equal(out["loss_seg"], base["loss_seg"])
    changed = not torch.equal(out["loss_sph"], base["loss_sph"])
    assert changed  # object 5 is symmetric (or the targets are soft): the rotation loss moves


def test_orbit_loss_of_the_network_is_at_most_the_canonical_one(tiny):
    """The orbit's mass includes the canonical cell: -log(mass) ≤ -log p(canonical cell)."""
    can = _losses(tiny, _sym_meta(tiny), "loss.sym_target=canonical")
    orb = _losses(tiny, _sym_meta(tiny), "loss.sym_target=orbit")
    assert orb["loss_sph"] < can["loss_sph"] and torch.equal(orb["loss_kp"], can["loss_kp"])


def test_config_checks_the_new_keys(tiny):
    for bad in ("loss.sym_target=all", "loss.sym_steps=0", "loss.sph_soft_sigma_deg=-1"):
        with pytest.raises(SphposeError, match=bad.split("=")[0]):
            tiny.config(bad)
    c = load_config("paper")   # the paper's loss; the CPU profiles' recipe uses canonical targets
    assert (c.loss.sym_target, c.loss.sym_steps, c.loss.sph_soft_sigma_deg) == ("none", 36, 0.0)
    assert load_config("mini").loss.sym_target == "canonical"


def test_meta_carries_the_symmetries(tmp_path, tiny):
    from sphpose_cli.data.bop import BopDataset

    root = make_toy_bop(tmp_path / "solids", obj_ids=(1, 2), objects=SOLIDS, render=False,
                        train_scenes=1, train_images=1, test_scenes=1, test_images=1)
    m = DatasetMeta.from_dataset(BopDataset(root), num_keypoints=4, num_points=50)
    disc, cont = m.symmetries(2)
    assert np.array_equal(disc, np.diag([1.0, -1.0, -1.0, 1.0])[None])
    assert np.array_equal(cont[0]["axis"], [0, 0, 1]) and np.array_equal(cont[0]["offset"], [0, 0, 0])
    assert m.symmetries(1)[0].shape == (0, 4, 4) and m.symmetries(1)[1] == []
    back = DatasetMeta.from_dict(m.to_dict())
    assert np.array_equal(back.symmetries(2)[0], disc) and np.array_equal(back.symmetries(2)[1][0]["axis"], [0, 0, 1])
    old = m.to_dict()
    del old["symmetries_discrete"], old["symmetries_continuous"]               # a checkpoint before #13
    prev = DatasetMeta.from_dict(old)
    assert prev.symmetries_discrete is None and prev.symmetries(2)[0].shape == (0, 4, 4)


def test_bop_offsets_in_mm_reach_the_meta_in_metres(tmp_path):
    from sphpose_cli.data.bop import BopDataset

    root = make_toy_bop(tmp_path / "solids", obj_ids=(2,), objects=SOLIDS, render=False,
                        train_scenes=1, train_images=1, test_scenes=1, test_images=1)
    import json

    p = root / "models" / "models_info.json"
    info = json.loads(p.read_text())
    info["2"]["symmetries_continuous"] = [{"axis": [0, 0, 1], "offset": [10, 0, 0]}]
    info["2"]["symmetries_discrete"] = [[-1, 0, 0, 20, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]
    p.write_text(json.dumps(info))
    m = DatasetMeta.from_dataset(BopDataset(root), num_keypoints=4, num_points=50)
    disc, cont = m.symmetries(2)
    assert np.allclose(cont[0]["offset"], [0.01, 0, 0]) and np.isclose(disc[0, 0, 3], 0.02)


def test_symmetric_angle_is_zero_on_the_orbit_and_the_plain_angle_without_symmetry():
    from sphpose_cli.model.symmetry import symmetric_angle

    cyl = SymmetryGroup.from_bop(np.zeros((0, 4, 4)), [{"axis": [0, 0, 1], "offset": [0, 0, 0]}])
    R = _rand(3, 9)
    assert torch.allclose(symmetric_angle(R @ _rz(1.234), R, cyl), torch.zeros(3, dtype=torch.float64), atol=1e-6)
    # 30° about x off the orbit stays 30° whatever the rotation about the axis
    Rx = axis_rotation(torch.tensor([1.0, 0, 0], dtype=torch.float64), torch.tensor(math.radians(30), dtype=torch.float64))
    assert torch.allclose(symmetric_angle(R @ Rx @ _rz(2.0), R, cyl), torch.full((3,), math.radians(30), dtype=torch.float64))
    none = SymmetryGroup.from_bop(np.zeros((0, 4, 4)), [])
    assert torch.allclose(symmetric_angle(R @ _rz(1.0), R, none), torch.ones(3, dtype=torch.float64))
