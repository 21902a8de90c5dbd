"""Segmentation branch: a dilated ResNet-18-style encoder, PSP pooling, an upsampling decoder.

Template: PVN3D's ``Modified_PSPNet`` on ResNet-18 (``../shared/specs/model.md`` §3): a dilated
ResNet (layer3 dilation 2, layer4 dilation 4, output stride 8), a pyramid-pooling module with
bins (1, 2, 3, 6), three ×2 upsampling stages and two 1×1 heads: ``final_seg`` (N + 1 class
logits) and ``final`` (per-pixel features). Multi-scale feature taps at strides 8, 4, 2 and 1.
Ours beyond the template (``SegConfig.skip``): each upsampling stage concatenates the encoder
map of the same stride (layer1 at 1/4, the stem at 1/2), which sharpens the masks on small data;
with ``SegConfig.centre_offsets`` a third head votes each pixel's object centre in the image.

Parameter names of the encoder follow torchvision's ``resnet18`` (``conv1``, ``bn1``,
``layer1.0.conv1`` …, ``layer2.0.downsample.0``), so :func:`load_backbone_weights` loads a
torchvision ResNet-18 state dict when the widths are the paper's (64, 128, 256, 512).
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn as nn
import torch.nn.functional as F

from sphpose_cli.config import SegConfig
from sphpose_cli.errors import InputError, SphposeError

# ImageNet statistics (torchvision's normalisation) applied inside the network to RGB in [0, 1].
_MEAN = (0.485, 0.456, 0.406)
_STD = (0.229, 0.224, 0.225)


class BasicBlock(nn.Module):
    """torchvision's ResNet BasicBlock (same parameter names), with an optional dilation."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1, dilation: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, padding=dilation, dilation=dilation, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, padding=dilation, dilation=dilation, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.downsample = None
        if stride != 1 or c_in != c_out:
            self.downsample = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False),
                                            nn.BatchNorm2d(c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        idt = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + idt)


def _layer(c_in: int, c_out: int, blocks: int, stride: int, dilation: int) -> nn.Sequential:
    layers = [BasicBlock(c_in, c_out, stride, dilation)]
    layers += [BasicBlock(c_out, c_out, 1, dilation) for _ in range(blocks - 1)]
    return nn.Sequential(*layers)


class ResNetEncoder(nn.Module):
    """ResNet-18 layout, output stride 8 when ``dilated`` (layer3/4 dilation 2/4, stride 1).

    forward(x (B, 3, H, W)) → dict ``stem`` (B, w0, H/2, W/2), ``layer1`` (B, w0, H/4, W/4),
    ``layer2`` (B, w1, H/8, W/8), ``layer4`` (B, w3, H/8, W/8) (sizes rounded up).
    """

    def __init__(self, widths: tuple[int, int, int, int], dilated: bool = True, in_channels: int = 3):
        super().__init__()
        w0, w1, w2, w3 = widths
        self.conv1 = nn.Conv2d(in_channels, w0, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(w0)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = _layer(w0, w0, 2, 1, 1)
        self.layer2 = _layer(w0, w1, 2, 2, 1)
        s3, d3, s4, d4 = (1, 2, 1, 4) if dilated else (2, 1, 2, 1)
        self.layer3 = _layer(w1, w2, 2, s3, d3)
        self.layer4 = _layer(w2, w3, 2, s4, d4)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        stem = self.relu(self.bn1(self.conv1(x)))
        l1 = self.layer1(self.maxpool(stem))
        l2 = self.layer2(l1)
        l4 = self.layer4(self.layer3(l2))
        return {"stem": stem, "layer1": l1, "layer2": l2, "layer4": l4}


class PSPModule(nn.Module):
    """Pyramid pooling: adaptive average pools at ``bins``, 1×1 conv each, upsampled, fused."""

    def __init__(self, c_in: int, c_out: int, bins: tuple[int, ...]):
        super().__init__()
        c_b = max(c_in // len(bins), 8)
        self.stages = nn.ModuleList(
            nn.Sequential(nn.AdaptiveAvgPool2d(b), nn.Conv2d(c_in, c_b, 1, bias=False), nn.ReLU(inplace=True))
            for b in bins)
        self.bottleneck = nn.Sequential(nn.Conv2d(c_in + c_b * len(bins), c_out, 1, bias=False),
                                        nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        pyr = [F.interpolate(s(x), size=(h, w), mode="bilinear", align_corners=False) for s in self.stages]
        return self.bottleneck(torch.cat([x] + pyr, dim=1))


class UpStage(nn.Module):
    """PSPUpsample: bilinear up to ``size``, [⊕ skip], conv3×3, BN, PReLU."""

    def __init__(self, c_in: int, c_out: int, c_skip: int = 0):
        super().__init__()
        self.conv = nn.Sequential(nn.Conv2d(c_in + c_skip, c_out, 3, padding=1, bias=False),
                                  nn.BatchNorm2d(c_out), nn.PReLU())

    def forward(self, x: torch.Tensor, size: tuple[int, int], skip: torch.Tensor | None = None):
        x = F.interpolate(x, size=size, mode="bilinear", align_corners=False)
        if skip is not None:
            x = torch.cat([x, skip], dim=1)
        return self.conv(x)


class SegmentationNet(nn.Module):
    """Encoder–decoder with N + 1 output channels and multi-scale feature taps.

    Args:
        cfg: widths (encoder), ``psp_channels``, ``up_channels`` (3 stages), ``feat_channels``
            (the ``final`` feature head), ``taps`` (strides of the maps returned in ``taps``).
        num_classes: N + 1 (background is class 0).
        features: build the ``final`` feature head and the taps (off when the object stage reads
            zoom-in crops of the image, ``model.crop_input=image``: ``feat`` is then None and
            ``taps`` empty, and the network only segments).

    forward(rgb (B, 3, H, W) float in [0, 1], depth (B, 1, H, W) metres, only with
    ``cfg.in_depth``) → dict:
        ``logits`` (B, N+1, H, W); ``feat`` (B, feat_channels, H/h, W/h) with h = ``head_stride``,
        the ``final`` features; with ``cfg.centre_offsets`` ``offsets`` (B, 2, H, W), each pixel's
        (du, dv) to its object's projected centre in image widths (:mod:`~sphpose_cli.model.seg_loss`);
        ``taps`` list of (B, C_s, ⌈H/s⌉, ⌈W/s⌉) for s in ``cfg.taps``
        (8: PSP output, 4, 2: the upsampling stages, 1: ``feat``, at 1/h); ``tap_channels`` is the
        matching list of C_s. Every map covers the whole image: sample them with coordinates
        normalised by the image size (H, W), never by the map's own size.
    """

    def __init__(self, cfg: SegConfig, num_classes: int, features: bool = True):
        super().__init__()
        if cfg.backbone != "resnet18":
            raise SphposeError(f"seg.backbone must be 'resnet18', got {cfg.backbone!r}")
        self.cfg = cfg
        w = tuple(cfg.widths)
        self.encoder = ResNetEncoder(w, cfg.dilated, 5 if cfg.in_depth else 3)
        self.psp = PSPModule(w[3], cfg.psp_channels, tuple(cfg.psp_bins))
        u1, u2, u3 = cfg.up_channels
        self.up1 = UpStage(cfg.psp_channels, u1, w[0] if cfg.skip else 0)   # → 1/4
        self.up2 = UpStage(u1, u2, w[0] if cfg.skip else 0)                 # → 1/2
        # → 1/1 (head_stride 2: no third stage, the heads read the 1/2 map)
        self.up3 = UpStage(u2, u3) if cfg.head_stride == 1 else None
        c_head = u3 if self.up3 is not None else u2
        self.drop = nn.Dropout2d(cfg.dropout)
        self.final = nn.Sequential(nn.Conv2d(c_head, cfg.feat_channels, 1), nn.ReLU(inplace=True)) \
            if features else None
        self.final_seg = nn.Conv2d(c_head, num_classes, 1)
        self.final_off = nn.Conv2d(c_head, 2, 1) if cfg.centre_offsets else None
        by_stride = {8: cfg.psp_channels, 4: u1, 2: u2, 1: cfg.feat_channels}
        for s in cfg.taps:
            if s not in by_stride:
                raise SphposeError(f"seg.taps entries must be among 8, 4, 2, 1, got {s}")
        self.tap_channels = [by_stride[s] for s in cfg.taps] if features else []
        self.register_buffer("mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor | None = None) -> dict:
        if rgb.dim() != 4 or rgb.shape[1] != 3:
            raise SphposeError(f"rgb must be (B, 3, H, W), got {tuple(rgb.shape)}")
        H, W = rgb.shape[-2:]
        x = (rgb - self.mean) / self.std
        if self.cfg.in_depth:
            if depth is None or tuple(depth.shape) != (rgb.shape[0], 1, H, W):
                raise SphposeError(f"seg.in_depth needs depth (B, 1, H, W) beside rgb {tuple(rgb.shape)}, got "
                                   f"{None if depth is None else tuple(depth.shape)}")
            x = torch.cat([x, depth_channels(depth)], dim=1)
        enc = self.encoder(x)
        p8 = self.drop(self.psp(enc["layer4"]))
        skip = self.cfg.skip
        p4 = self.drop(self.up1(p8, enc["layer1"].shape[-2:], enc["layer1"] if skip else None))
        p2 = self.drop(self.up2(p4, enc["stem"].shape[-2:], enc["stem"] if skip else None))
        p1 = self.up3(p2, (H, W)) if self.up3 is not None else p2
        feat = self.final(p1) if self.final is not None else None
        logits = self.final_seg(p1)
        off = self.final_off(p1) if self.final_off is not None else None
        if logits.shape[-2:] != (H, W):
            logits = F.interpolate(logits, size=(H, W), mode="bilinear", align_corners=False)
            off = F.interpolate(off, size=(H, W), mode="bilinear", align_corners=False) if off is not None else None
        maps = {8: p8, 4: p4, 2: p2, 1: feat}
        out = {"logits": logits, "feat": feat, "taps": [maps[s] for s in self.cfg.taps] if feat is not None else [],
               "tap_channels": list(self.tap_channels)}
        if off is not None:
            out["offsets"] = off
        return out


#: depth channels of ``seg.in_depth``: relative depth in units of this many metres, clipped to ±DEPTH_CLIP
DEPTH_UNIT_M = 0.1
DEPTH_CLIP = 3.0


def depth_channels(depth: torch.Tensor) -> torch.Tensor:
    """The two depth input channels of ``seg.in_depth``.

    Args:
        depth: (B, 1, H, W) float, metres, 0 = invalid.
    Returns:
        (B, 2, H, W) float32: (depth − the image's median valid depth) / ``DEPTH_UNIT_M`` clipped
        to ±``DEPTH_CLIP`` (0 where invalid), and validity (1 valid, 0 not). An image without valid
        depth gives zeros in both.
    """
    valid = depth > 0
    B = depth.shape[0]
    flat = torch.where(valid, depth, torch.full_like(depth, float("nan"))).reshape(B, -1)
    med = torch.nanmedian(flat, dim=1).values.nan_to_num(0.0).view(B, 1, 1, 1)
    rel = ((depth - med) / DEPTH_UNIT_M).clamp(-DEPTH_CLIP, DEPTH_CLIP)
    v = valid.to(depth.dtype)
    return torch.cat([rel * v, v], dim=1).float()


def load_backbone_weights(model: nn.Module, path: str | Path) -> list[str]:
    """Load a torchvision-style ResNet-18 state dict into the encoder (``--backbone-weights``).

    Keys ``conv1.*``, ``bn1.*``, ``layer1..4.*`` are loaded (``fc.*`` and the rest are ignored);
    a key prefix ``module.`` (DataParallel) or ``backbone.`` is stripped.

    Args:
        model: a :class:`SegmentationNet`, or any module with a ``seg`` attribute that is one.
        path: a ``.pt``/``.pth`` file holding the state dict (or ``{"state_dict": ...}``).
    Returns:
        the loaded encoder keys.
    Raises:
        InputError: unreadable file, no ResNet keys, missing encoder keys or shape mismatch (e.g.
            a ``mini`` profile's narrow widths against ResNet-18's 64…512).
    """
    seg = model.seg if hasattr(model, "seg") else model
    if not isinstance(seg, SegmentationNet):
        raise SphposeError("load_backbone_weights needs a SegmentationNet (or a model with .seg)")
    path = Path(path)
    try:
        sd = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise InputError(path, "backbone weights file not found") from None
    except Exception as exc:  # torch raises many types for a bad file
        raise InputError(path, f"cannot read a torch state dict ({type(exc).__name__})") from None
    if isinstance(sd, dict) and "state_dict" in sd and isinstance(sd["state_dict"], dict):
        sd = sd["state_dict"]
    if not isinstance(sd, dict):
        raise InputError(path, "expected a state dict (a mapping of parameter names to tensors)")
    clean = {}
    for k, v in sd.items():
        for pre in ("module.", "backbone."):
            if k.startswith(pre):
                k = k[len(pre):]
        if k.split(".")[0] in ("conv1", "bn1", "layer1", "layer2", "layer3", "layer4"):
            clean[k] = v
    own = seg.encoder.state_dict()
    if not clean:
        raise InputError(path, "no ResNet keys (conv1, bn1, layer1..4) in the state dict")
    # torchvision's hub files predate BatchNorm's ``num_batches_tracked``: keep ours for those.
    missing = [k for k in own if k not in clean and not k.endswith("num_batches_tracked")]
    if missing:
        raise InputError(path, f"missing {len(missing)} encoder keys, e.g. {missing[0]}")
    for k in own:
        clean.setdefault(k, own[k])
    w1, own1 = clean["conv1.weight"], own["conv1.weight"]
    if w1.dim() == 4 and w1.shape[1] == 3 and own1.shape[1] > 3 and w1.shape[0] == own1.shape[0]:
        # seg.in_depth: RGB filters from the file, the depth channels' filters start at zero
        clean["conv1.weight"] = torch.cat([w1, torch.zeros_like(own1[:, 3:])], dim=1)
    for k, v in own.items():
        if tuple(clean[k].shape) != tuple(v.shape):
            raise InputError(path, f"{k}: shape {tuple(clean[k].shape)} does not fit the encoder's "
                                   f"{tuple(v.shape)} (seg.widths={tuple(seg.cfg.widths)}; ResNet-18 "
                                   "weights need seg.widths=64,128,256,512)")
    seg.encoder.load_state_dict({k: clean[k] for k in own}, strict=True)
    return list(own)
