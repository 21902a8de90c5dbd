"""Segmentation CNN: shapes of logits and taps; torchvision-style backbone weights."""

from __future__ import annotations

import pytest
import torch

from sphpose_cli.config import SegConfig
from sphpose_cli.errors import InputError
from sphpose_cli.model.segmentation import SegmentationNet, load_backbone_weights

SMALL = SegConfig(widths=(8, 8, 16, 16), psp_channels=16, psp_bins=(1, 2), up_channels=(12, 10, 6),
                  feat_channels=5, taps=(8, 4, 2, 1))


@pytest.mark.parametrize("H, W", [(48, 64), (47, 61)])
def test_shapes_and_taps(H, W):
    net = SegmentationNet(SMALL, num_classes=4).eval()
    out = net(torch.rand(2, 3, H, W))
    assert out["logits"].shape == (2, 4, H, W)
    assert out["feat"].shape == (2, 5, H, W)
    assert out["tap_channels"] == [16, 12, 10, 5]
    sizes = [t.shape[-2:] for t in out["taps"]]
    ceil = lambda n, s: -(-n // s)  # noqa: E731
    assert sizes[0] == (ceil(H, 8), ceil(W, 8)) and sizes[1] == (ceil(H, 4), ceil(W, 4))
    assert sizes[2] == (ceil(H, 2), ceil(W, 2)) and sizes[3] == (H, W)
    assert [t.shape[1] for t in out["taps"]] == [16, 12, 10, 5]


def test_head_stride_2_heads_at_half_resolution_logits_full():
    cfg = SegConfig(widths=(8, 8, 16, 16), psp_channels=16, psp_bins=(1, 2), up_channels=(12, 10, 6),
                    feat_channels=5, taps=(4, 2, 1), head_stride=2)
    net = SegmentationNet(cfg, num_classes=4).eval()
    assert net.up3 is None
    out = net(torch.rand(2, 3, 47, 61))
    assert out["logits"].shape == (2, 4, 47, 61)
    assert out["feat"].shape == (2, 5, 24, 31)
    assert [tuple(t.shape[1:]) for t in out["taps"]] == [(12, 12, 16), (10, 24, 31), (5, 24, 31)]
    with pytest.raises(Exception, match="head_stride"):
        SegConfig(head_stride=4)


def test_tap_subset_and_no_skip():
    cfg = SegConfig(widths=(8, 8, 16, 16), psp_channels=16, up_channels=(8, 8, 8), feat_channels=4,
                    taps=(4, 1), skip=False)
    out = SegmentationNet(cfg, 3)(torch.rand(1, 3, 32, 32))
    assert [t.shape[1] for t in out["taps"]] == [8, 4]


def torchvision_resnet18_state_dict(g: torch.Generator) -> dict:
    """Keys and shapes of torchvision's ``resnet18().state_dict()``, written out by hand (as the
    hub file has them: without ``num_batches_tracked``), random values, plus the ``fc`` head."""
    sd = {"conv1.weight": (64, 3, 7, 7)}
    bn = lambda p, c: {f"{p}.weight": (c,), f"{p}.bias": (c,), f"{p}.running_mean": (c,), f"{p}.running_var": (c,)}  # noqa: E731
    sd.update(bn("bn1", 64))
    c_in = 64
    for li, c in enumerate((64, 128, 256, 512), start=1):
        for blk in range(2):
            p = f"layer{li}.{blk}"
            cin = c_in if blk == 0 else c
            sd[f"{p}.conv1.weight"] = (c, cin, 3, 3)
            sd.update(bn(f"{p}.bn1", c))
            sd[f"{p}.conv2.weight"] = (c, c, 3, 3)
            sd.update(bn(f"{p}.bn2", c))
            if blk == 0 and li > 1:
                sd[f"{p}.downsample.0.weight"] = (c, cin, 1, 1)
                sd.update(bn(f"{p}.downsample.1", c))
        c_in = c
    sd["fc.weight"], sd["fc.bias"] = (1000, 512), (1000,)
    return {k: torch.rand(s, generator=g) + (0.5 if k.endswith("running_var") else 0.0) for k, s in sd.items()}


def test_load_torchvision_resnet18(tmp_path):
    sd = torchvision_resnet18_state_dict(torch.Generator().manual_seed(0))
    path = tmp_path / "resnet18.pth"
    torch.save({"module." + k: v for k, v in sd.items()}, path)
    net = SegmentationNet(SegConfig(), num_classes=3)
    loaded = load_backbone_weights(net, path)
    own = net.encoder.state_dict()
    assert len(loaded) == len(own)
    for k, v in sd.items():
        if not k.startswith("fc."):
            assert torch.equal(own[k], v), k


def test_backbone_weights_errors(tmp_path):
    net = SegmentationNet(SMALL, num_classes=3)
    with pytest.raises(InputError, match="not found"):
        load_backbone_weights(net, tmp_path / "none.pth")
    sd = torchvision_resnet18_state_dict(torch.Generator().manual_seed(0))
    torch.save(sd, tmp_path / "r18.pth")
    with pytest.raises(InputError, match="seg.widths"):
        load_backbone_weights(net, tmp_path / "r18.pth")
    torch.save({"fc.weight": torch.zeros(2, 2)}, tmp_path / "fc.pth")
    with pytest.raises(InputError, match="no ResNet keys"):
        load_backbone_weights(net, tmp_path / "fc.pth")
    (tmp_path / "junk.pth").write_bytes(b"not a torch file")
    with pytest.raises(InputError, match="cannot read"):
        load_backbone_weights(net, tmp_path / "junk.pth")


def test_depth_channels_hand_values():
    from sphpose_cli.model.segmentation import depth_channels

    d = torch.tensor([[0.0, 1.0, 1.1], [1.2, 2.5, 0.9]]).view(1, 1, 2, 3)  # median of valid: 1.1
    ch = depth_channels(d)
    assert ch.shape == (1, 2, 2, 3)
    rel = torch.tensor([[0.0, -1.0, 0.0], [1.0, 3.0, -2.0]])  # (d - 1.1) / 0.1, clipped to ±3, 0 invalid
    assert torch.allclose(ch[0, 0], rel, atol=1e-5)
    assert torch.equal(ch[0, 1], torch.tensor([[0.0, 1, 1], [1, 1, 1]]))
    assert torch.equal(depth_channels(torch.zeros(2, 1, 4, 4)), torch.zeros(2, 2, 4, 4))


def test_in_depth_encoder_reads_depth():
    cfg = SegConfig(widths=(8, 8, 16, 16), psp_channels=16, psp_bins=(1, 2), up_channels=(12, 10, 6),
                    feat_channels=5, taps=(8,), in_depth=True)
    net = SegmentationNet(cfg, num_classes=3).eval()
    assert net.encoder.conv1.in_channels == 5
    rgb = torch.rand(2, 3, 32, 40)
    d1 = 0.8 + 0.05 * torch.rand(2, 1, 32, 40)
    a = net(rgb, d1)["logits"]
    b = net(rgb, d1.flip(-1))["logits"]
    assert a.shape == (2, 3, 32, 40) and not torch.allclose(a, b)  # the depth reaches the logits
    with pytest.raises(Exception, match="in_depth needs depth"):
        net(rgb)


def test_in_depth_backbone_weights_pad_depth_filters_with_zeros(tmp_path):
    sd = torchvision_resnet18_state_dict(torch.Generator().manual_seed(0))
    torch.save(sd, tmp_path / "r18.pth")
    net = SegmentationNet(SegConfig(in_depth=True), num_classes=3)
    load_backbone_weights(net, tmp_path / "r18.pth")
    w = net.encoder.conv1.weight
    assert torch.equal(w[:, :3], sd["conv1.weight"]) and torch.equal(w[:, 3:], torch.zeros_like(w[:, 3:]))


@pytest.mark.parametrize("head_stride", [1, 2])
def test_centre_offsets_head_full_resolution_and_off_by_default(head_stride):
    cfg = SegConfig(**{**SMALL.__dict__, "centre_offsets": True, "head_stride": head_stride})
    out = SegmentationNet(cfg, num_classes=4).eval()(torch.rand(2, 3, 47, 61))
    assert out["offsets"].shape == (2, 2, 47, 61) and out["logits"].shape == (2, 4, 47, 61)
    assert "offsets" not in SegmentationNet(SMALL, num_classes=4).eval()(torch.rand(1, 3, 48, 64))
