"""PoseDataset / collate / EpochSampler: the batch contract, determinism, augmentations."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sphpose_cli.config import load_config
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.loader import (EpochSampler, PoseDataset, collate, jitter_colour, make_loader,
                                     noisy_depth)
from sphpose_cli.errors import InputError, SphposeError

from tests.toy_bop import BOXES, K_TOY

from .conftest import ToyMeta

W, H = BOXES.size


@pytest.fixture
def setup(toy_data):
    ds = BopDataset(toy_data)
    # no roll (data.inplane_rot_deg, tested in tests/data/test_inplane.py): pixels stay where they were
    cfg = load_config("mini", None, ["data.color_jitter=0.3", "data.depth_noise_m=0.01", "data.inplane_rot_deg=0"])
    return ds, ToyMeta.from_dataset(ds), cfg


def test_batch_contract(setup):
    ds, meta, cfg = setup
    pd = PoseDataset(ds, ["train"], meta, cfg, train=False)
    assert len(pd) == 10
    b = collate([pd[0], pd[1]])
    assert b["rgb"].shape == (2, 3, H, W) and b["rgb"].dtype == torch.float32
    assert 0.0 <= float(b["rgb"].min()) and float(b["rgb"].max()) <= 1.0
    assert b["depth"].shape == (2, 1, H, W) and b["K"].shape == (2, 3, 3)
    np.testing.assert_allclose(b["K"][0].numpy(), K_TOY, rtol=1e-6)
    assert b["label"].dtype == torch.int64 and b["label"].shape == (2, H, W)
    assert b["frame"] == [("train", 0, 0), ("train", 0, 1)]
    gt = ds.scene_gt("train", 0)[0]
    for inst in b["instances"][0]:
        g = gt[[x.obj_id for x in gt].index(inst["obj_id"])]
        np.testing.assert_allclose(inst["t_m2c"].numpy(), g.t_m2c, atol=1e-6)  # metres
        assert inst["cls"] == meta.obj_ids.index(inst["obj_id"]) + 1
        # the label map holds this class exactly on its visible mask
        assert bool((b["label"][0][inst["mask"]] == inst["cls"]).all())
        # depth inside the mask is the object's z (the toy renderer's flat depth, 0.1 mm units)
        z = b["depth"][0, 0][inst["mask"]]
        assert float((z - g.t_m2c[2]).abs().max()) < 1e-4
    assert int((b["label"][0] > 0).sum()) == int((b["depth"][0, 0] > 0).sum())


def test_drops_barely_visible_instances(setup):
    ds, meta, cfg = setup
    cfg.data.min_visib_px = 10 ** 6
    pd = PoseDataset(ds, ["train"], meta, cfg, train=False)
    item = pd[0]
    assert item["instances"] == [] and int((item["label"] > 0).sum()) > 0  # kept in the label


def test_augmentation_is_a_function_of_seed_and_index(setup):
    ds, meta, cfg = setup
    pd = PoseDataset(ds, ["train"], meta, cfg, train=True)
    a, b, c = pd[(3, 7)], pd[(3, 7)], pd[(3, 8)]
    assert torch.equal(a["rgb"], b["rgb"]) and torch.equal(a["depth"], b["depth"])
    assert not torch.equal(a["rgb"], c["rgb"])
    plain = PoseDataset(ds, ["train"], meta, cfg, train=False)[3]
    assert not torch.equal(a["rgb"], plain["rgb"])
    valid = plain["depth"] > 0
    assert torch.equal(a["depth"] > 0, valid)  # noise never invalidates or creates depth
    assert 0.003 < float((a["depth"] - plain["depth"])[valid].std()) < 0.03


def test_jitter_and_noise_pure():
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 1, (8, 8, 3)).astype(np.float32)
    assert jitter_colour(img, 0.0, rng) is img
    out = jitter_colour(img, 0.5, np.random.default_rng(1))
    assert out.dtype == np.float32 and out.min() >= 0 and out.max() <= 1 and not np.allclose(out, img)
    d = np.array([[0.0, 0.5], [1.0, 0.0]], np.float32)
    nd = noisy_depth(d, 0.01, np.random.default_rng(0))
    assert nd[0, 0] == 0 and nd[1, 1] == 0 and abs(nd[0, 1] - 0.5) < 0.05


def test_sampler_epochs_shards_and_skip():
    s = EpochSampler(10, seed=4, shuffle=True)
    s.set_epoch(0)
    e0 = [i for i, _ in s]
    assert sorted(e0) == list(range(10))
    s.set_epoch(1)
    e1 = [i for i, _ in s]
    assert sorted(e1) == list(range(10)) and e1 != e0
    s.set_epoch(0, skip=4)
    assert [i for i, _ in s] == e0[4:] and len(s) == 6
    # two ranks: disjoint, cover everything (padded by wrapping to 6 + 6 ≥ 11 samples)
    r0, r1 = EpochSampler(11, 4, True, 0, 2), EpochSampler(11, 4, True, 1, 2)
    a, b = r0.order(), r1.order()
    assert len(a) == len(b) == 6 and set(a) | set(b) == set(range(11))
    keys = list(EpochSampler(3, 2, False))
    assert keys == [(0, 2 * 1_000_003), (1, 2 * 1_000_003), (2, 2 * 1_000_003)]


def test_loader_with_workers_matches_main_process(setup):
    ds, meta, cfg = setup
    pd = PoseDataset(ds, ["train"], meta, cfg, train=True)

    def batches(workers):
        s = EpochSampler(len(pd), seed=1)
        s.set_epoch(2)
        return [b["rgb"] for b in make_loader(pd, s, 3, workers)]

    a, b = batches(0), batches(2)
    assert len(a) == 4 and all(torch.equal(x, y) for x, y in zip(a, b))


def test_bad_inputs(setup, tmp_path):
    ds, meta, cfg = setup
    with pytest.raises(SphposeError, match="hold no frames"):
        PoseDataset(ds, [], meta, cfg, train=False)
    meta2 = ToyMeta.from_dataset(ds)
    meta2.image_size = (128, 96)
    with pytest.raises(InputError, match="model expects 128x96"):
        PoseDataset(ds, ["train"], meta2, cfg, train=False)[0]
