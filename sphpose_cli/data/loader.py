"""Torch dataset over BOP splits: full frames, class maps, instances, augmentations (issue #7).

One item is one frame (the network segments whole images). ``PoseDataset[i]`` or
``PoseDataset[(i, aug_seed)]`` returns a dict; :func:`collate` stacks a list of them into the
batch of the contract (docs/architecture.md, "Batch format"):

    rgb (B, 3, H, W) float32 [0, 1]; depth (B, 1, H, W) float32 metres (0 = invalid);
    K (B, 3, 3) float32 pixels; label (B, H, W) int64 (0 background, c = index in meta.obj_ids + 1);
    instances: per image a list of {obj_id, cls, mask (H, W) bool, R_m2c (3, 3), t_m2c (3,) metres,
    visib_fract}; frame: per image (split, scene_id, im_id).

Determinism: augmentations draw from ``np.random.default_rng([aug_seed, index])`` where the
sampler (:class:`EpochSampler`) passes ``aug_seed = seed * 1_000_003 + epoch``. The sample an index
gets depends only on (seed, epoch, index) — not on the worker that loads it, nor on how many
steps ran before — which is what makes ``sphpose train --resume`` bit-for-bit.
"""

from __future__ import annotations

import math
import os
import random
from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np
import torch

from sphpose_cli.data.bop import BopDataset
from sphpose_cli.data.images import read_mask, read_rgb
from sphpose_cli.data.inplane import roll_frame
from sphpose_cli.errors import InputError, SphposeError

Frame = tuple[str, int, int]  # (split, scene_id, im_id)


@dataclass(frozen=True)
class AugmentParams:
    """Training-time augmentations.

    color_jitter: strength s in [0, 1): brightness and contrast factors in [1 - s, 1 + s],
        saturation in [1 - s, 1 + s], per-channel gain in [1 - s/4, 1 + s/4].
    depth_noise_m: std of additive Gaussian noise on valid depth pixels, metres.
    inplane_rot_deg: the camera is rolled about its optical axis by an angle uniform in
        ``±inplane_rot_deg`` degrees (:mod:`sphpose_cli.data.inplane`; 0 = off).
    min_visib_fract: instances less visible than this are dropped from ``instances``.
    min_visib_px: instances with fewer visible pixels are dropped from ``instances``.
    """

    color_jitter: float = 0.0
    depth_noise_m: float = 0.0
    inplane_rot_deg: float = 0.0
    min_visib_fract: float = 0.1
    min_visib_px: int = 20


def augment_params(cfg) -> AugmentParams:
    """Read :class:`AugmentParams` from ``cfg.data`` (``cfg.data.augment`` sub-config if present)."""
    data = cfg.data
    aug = getattr(data, "augment", data)

    def get(name, default):
        for src in (aug, data):
            if hasattr(src, name):
                return getattr(src, name)
        return default

    return AugmentParams(float(get("color_jitter", 0.0)), float(get("depth_noise_m", 0.0)),
                         float(get("inplane_rot_deg", 0.0)), float(get("min_visib_fract", 0.1)),
                         int(get("min_visib_px", 20)))


# --------------------------------------------------------------------------- augmentations (pure)


def jitter_colour(rgb: np.ndarray, strength: float, rng: np.random.Generator) -> np.ndarray:
    """Colour jitter of an image.

    Args:
        rgb: (H, W, 3) float32 in [0, 1].
        strength: s >= 0; 0 returns the input unchanged.
        rng: the sample's generator.
    Returns:
        (H, W, 3) float32 in [0, 1]: ``clip(((rgb * b) - m) * c + m)`` with brightness b and
        contrast c in [1 - s, 1 + s], m the mean grey, then saturation blend and channel gains.
    """
    if strength <= 0:
        return rgb
    b, c, s = rng.uniform(1 - strength, 1 + strength, size=3)
    gains = rng.uniform(1 - strength / 4, 1 + strength / 4, size=3).astype(np.float32)
    out = rgb * np.float32(b)
    grey = out @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    out = (out - grey.mean()) * np.float32(c) + grey.mean()
    out = grey[..., None] + (out - grey[..., None]) * np.float32(s)
    return np.clip(out * gains, 0.0, 1.0).astype(np.float32)


def noisy_depth(depth_m: np.ndarray, std_m: float, rng: np.random.Generator) -> np.ndarray:
    """Additive Gaussian noise on valid depth; invalid pixels (0) stay 0, results stay >= 0.

    Args:
        depth_m: (H, W) float32 metres, 0 = invalid.
    Returns:
        (H, W) float32 metres.
    """
    if std_m <= 0:
        return depth_m
    valid = depth_m > 0
    noise = rng.normal(0.0, std_m, size=depth_m.shape).astype(np.float32)
    return np.where(valid, np.maximum(depth_m + noise, 1e-4), 0.0).astype(np.float32)


# --------------------------------------------------------------------------- the dataset


def split_frames(ds: BopDataset, splits: Sequence[str]) -> list[Frame]:
    """Every frame of the given split folders, in (split, scene, image) order."""
    return [(s, sc, im) for s in splits for sc, im in ds.frames(s)]


class PoseDataset(torch.utils.data.Dataset):
    """Frames of BOP splits as network inputs with ground truth.

    Args:
        ds: the dataset.
        splits: BOP split folders (e.g. ``ds.split_role("train")``).
        meta: :class:`sphpose_cli.model.meta.DatasetMeta` (``obj_ids`` fixes the class indices,
            ``image_size`` (W, H) the expected frame size).
        cfg: the resolved :class:`sphpose_cli.config.Config` (augmentations from ``cfg.data``).
        train: apply augmentations (validation/test items are never augmented); a missing
            ``mask_visib`` file is then an error (else an empty mask).
        frames: optional explicit frame list (overrides ``splits``).
    Raises:
        SphposeError: the splits hold no frame. Loading raises :class:`InputError` naming the
        file for an unreadable/truncated image, a missing depth (unless ``model.use_depth`` is
        false), a missing training mask or a frame missing from ``scene_camera.json``.
    """

    def __init__(self, ds: BopDataset, splits: Sequence[str], meta, cfg, train: bool,
                 frames: Sequence[Frame] | None = None):
        self.ds = ds
        self.frames: list[Frame] = list(frames) if frames is not None else split_frames(ds, splits)
        if not self.frames:
            raise SphposeError(f"{ds.root}: split(s) {', '.join(splits) or '(none)'} hold no frames")
        self.cls_of = {int(o): i + 1 for i, o in enumerate(meta.obj_ids)}
        self.image_size = tuple(int(x) for x in meta.image_size) if getattr(meta, "image_size", None) else None
        self.aug = augment_params(cfg)
        self.train = train
        self.use_depth = bool(getattr(getattr(cfg, "model", None), "use_depth", True))

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, key) -> dict:
        index, aug_seed = key if isinstance(key, tuple) else (key, 0)
        return self.load(int(index), np.random.default_rng([int(aug_seed), int(index)]))

    def load(self, index: int, rng: np.random.Generator) -> dict:
        """Frame ``index`` as an item dict (see module docstring); ``rng`` drives augmentation."""
        split, scene, im = self.frames[index]
        ds = self.ds
        rgb_path = ds.rgb_path(split, scene, im)
        rgb = read_rgb(rgb_path).astype(np.float32) / 255.0
        H, W = rgb.shape[:2]
        if self.image_size is not None and (W, H) != self.image_size:
            raise InputError(rgb_path, f"image is {W}x{H} but the model expects "
                                       f"{self.image_size[0]}x{self.image_size[1]} (W x H)")
        dpath = ds.depth_path(split, scene, im)
        if not self.use_depth:  # model.use_depth = false: the RGB-only path never reads depth
            depth = np.zeros((H, W), np.float32)
        elif dpath.is_file():
            depth = ds.read_depth_m(split, scene, im)
        else:
            raise InputError(dpath, missing_what(dpath, "depth image"))
        if depth.shape != (H, W):
            raise InputError(dpath, f"depth is {depth.shape[1]}x{depth.shape[0]}, rgb is {W}x{H}")
        if self.train:
            rgb = jitter_colour(rgb, self.aug.color_jitter, rng)
            depth = noisy_depth(depth, self.aug.depth_noise_m, rng)
        K = ds.camera(split, scene, im).K
        label, instances = self._ground_truth(split, scene, im, (H, W))
        if self.train and self.aug.inplane_rot_deg > 0:
            theta = math.radians(float(rng.uniform(-self.aug.inplane_rot_deg, self.aug.inplane_rot_deg)))
            rgb, depth, label, instances = self._rolled(rgb, depth, label, instances, K, theta)
        return {"rgb": torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1))),
                "depth": torch.from_numpy(depth[None].astype(np.float32)),
                "K": torch.from_numpy(K.astype(np.float32)),
                "label": torch.from_numpy(label), "instances": instances, "frame": (split, scene, im)}

    def _rolled(self, rgb, depth, label, instances, K, theta):
        """The frame seen by the camera rolled by ``theta`` radians (:func:`roll_frame`);
        instances that leave the frame below ``min_visib_px`` are dropped."""
        masks = [inst["mask"].numpy() for inst in instances]
        poses = [(inst["R_m2c"].numpy(), inst["t_m2c"].numpy()) for inst in instances]
        rgb, depth, label, masks, poses = roll_frame(rgb, depth, label, masks, poses, K, theta)
        kept = []
        for inst, mask, (R, t) in zip(instances, masks, poses):
            if int(mask.sum()) >= max(self.aug.min_visib_px, 1):
                kept.append({**inst, "mask": torch.from_numpy(mask), "R_m2c": torch.from_numpy(R.astype(np.float32)),
                             "t_m2c": torch.from_numpy(t.astype(np.float32))})
        return rgb, depth, label, kept

    def _ground_truth(self, split: str, scene: int, im: int, hw: tuple[int, int]):
        """Class map (H, W) int64 and the kept instances of one frame (later masks win)."""
        ds = self.ds
        gts = ds.scene_gt(split, scene).get(im, [])
        infos = ds.scene_gt_info(split, scene).get(im, [])
        label = np.zeros(hw, dtype=np.int64)
        instances = []
        for gt_id, g in enumerate(gts):
            cls = self.cls_of.get(g.obj_id)
            if cls is None:
                continue
            mpath = ds.mask_path(split, scene, im, gt_id, visib=True)
            if mpath.is_file():
                mask = read_mask(mpath)
            elif self.train:  # training on empty masks would teach "background everywhere"
                raise InputError(mpath, missing_what(mpath, "visible mask of gt " + str(gt_id)))
            else:  # inference and scoring splits need no masks (GT masks only with --oracle-masks)
                mask = np.zeros(hw, dtype=bool)
            if mask.shape != hw:
                raise InputError(mpath, f"mask is {mask.shape[1]}x{mask.shape[0]}, rgb is {hw[1]}x{hw[0]}")
            label[mask] = cls
            n_vis = int(mask.sum())
            vf = float(infos[gt_id]["visib_fract"]) if gt_id < len(infos) and "visib_fract" in infos[gt_id] \
                else (1.0 if n_vis else 0.0)
            instances.append({"obj_id": int(g.obj_id), "cls": cls, "mask": mask, "R_m2c": g.R_m2c,
                              "t_m2c": g.t_m2c, "visib_fract": vf})
        kept = []
        for inst in instances:  # visible masks are final only once every later instance is drawn
            mask = inst["mask"] & (label == inst["cls"])
            if inst["visib_fract"] < self.aug.min_visib_fract or int(mask.sum()) < self.aug.min_visib_px:
                continue
            kept.append({"obj_id": inst["obj_id"], "cls": inst["cls"], "mask": torch.from_numpy(mask),
                         "R_m2c": torch.from_numpy(np.asarray(inst["R_m2c"], np.float32)),
                         "t_m2c": torch.from_numpy(np.asarray(inst["t_m2c"], np.float32)),
                         "visib_fract": inst["visib_fract"]})
        return label, kept


def missing_what(path, what: str) -> str:
    """The message for a missing per-frame file: says when its whole folder is missing."""
    from pathlib import Path

    folder = Path(path).parent
    if not folder.is_dir():
        return f"{what} not found: the scene has no {folder.name}/ folder"
    return f"{what} not found"


class LoadFailure:
    """What a DataLoader worker returns instead of an item when loading raised a
    :class:`SphposeError`: the message travels to the main process, which raises it there."""

    def __init__(self, message: str):
        self.message = message


class _WorkerSafe(torch.utils.data.Dataset):
    """Wraps a dataset for DataLoader workers: a :class:`SphposeError` becomes a :class:`LoadFailure`."""

    def __init__(self, dataset):
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, key):
        try:
            return self.dataset[key]
        except SphposeError as exc:
            return LoadFailure(str(exc))


class CheckedLoader(torch.utils.data.DataLoader):
    """A DataLoader whose iteration raises a worker's :class:`SphposeError` as the same one-line
    error in the main process (not a worker traceback)."""

    def __iter__(self):
        for batch in super().__iter__():
            if isinstance(batch, LoadFailure):
                raise SphposeError(batch.message)
            yield batch


def collate(items: list) -> dict:
    """Stack items into the batch of the contract (tensors stacked, instances/frames as lists).

    A :class:`LoadFailure` among the items is returned as is (the batch failed)."""
    for it in items:
        if isinstance(it, LoadFailure):
            return it
    return {"rgb": torch.stack([it["rgb"] for it in items]),
            "depth": torch.stack([it["depth"] for it in items]),
            "K": torch.stack([it["K"] for it in items]),
            "label": torch.stack([it["label"] for it in items]),
            "instances": [it["instances"] for it in items],
            "frame": [it["frame"] for it in items]}


# --------------------------------------------------------------------------- sampling


class EpochSampler(torch.utils.data.Sampler):
    """Seeded, resumable, shardable sampler yielding ``(index, aug_seed)`` keys.

    The epoch's order is ``torch.randperm(n)`` from a generator seeded with ``seed + epoch``
    (identity when not shuffling), padded by wrapping to a multiple of ``world_size`` (as
    ``DistributedSampler``), and rank r takes positions r, r + world_size, ...; the first
    ``skip`` of this rank's keys are dropped (resuming mid-epoch).
    """

    def __init__(self, n: int, seed: int, shuffle: bool = True, rank: int = 0, world_size: int = 1):
        self.n, self.seed, self.shuffle = int(n), int(seed), bool(shuffle)
        self.rank, self.world_size = int(rank), int(world_size)
        self.epoch, self.skip = 0, 0

    def set_epoch(self, epoch: int, skip: int = 0) -> None:
        self.epoch, self.skip = int(epoch), int(skip)

    def per_rank(self) -> int:
        """Samples per rank and epoch (before ``skip``)."""
        return math.ceil(self.n / self.world_size)

    def order(self) -> list[int]:
        """This rank's indices of the current epoch (before ``skip``)."""
        if self.shuffle:
            g = torch.Generator().manual_seed(self.seed + self.epoch)
            idx = torch.randperm(self.n, generator=g).tolist()
        else:
            idx = list(range(self.n))
        total = self.per_rank() * self.world_size
        idx = (idx * math.ceil(total / max(len(idx), 1)))[:total]
        return idx[self.rank::self.world_size]

    def __iter__(self) -> Iterator[tuple[int, int]]:
        aug_seed = self.seed * 1_000_003 + self.epoch
        return iter([(i, aug_seed) for i in self.order()[self.skip:]])

    def __len__(self) -> int:
        return max(self.per_rank() - self.skip, 0)


def die_with_parent(parent_pid: int) -> None:
    """Linux: ask the kernel to SIGKILL this process when its parent dies (``PR_SET_PDEATHSIG``),
    so a killed ``sphpose train`` leaves no orphan DataLoader worker. Elsewhere a no-op (torch's
    own watchdog ends orphaned workers there, within seconds)."""
    import os
    import signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - no libc prctl
        return
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)


def seed_worker(worker_id: int, parent_pid: int | None = None) -> None:
    """DataLoader ``worker_init_fn``: seed numpy and random from the worker's torch seed, ignore
    Ctrl-C (the main process handles it: finishes the step and saves) and, given the main
    process's ``parent_pid``, die with it."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        die_with_parent(parent_pid)
    s = torch.initial_seed() % 2**32
    np.random.seed(s)
    random.seed(s)


def make_loader(dataset: PoseDataset, sampler: EpochSampler, batch_size: int, workers: int,
                drop_last: bool = False) -> torch.utils.data.DataLoader:
    """A DataLoader over ``dataset`` with deterministic worker seeding.

    Its own generator (seeded from the sampler's seed and epoch) gives the worker base seeds, so
    creating an iterator never draws from the global torch RNG (which the model's training uses).
    A bad file met in a worker ends the iteration with its one-line :class:`SphposeError`.
    """
    import functools

    g = torch.Generator().manual_seed(sampler.seed * 7919 + sampler.epoch)
    return CheckedLoader(_WorkerSafe(dataset) if workers > 0 else dataset, batch_size=batch_size, sampler=sampler,
                         num_workers=workers, collate_fn=collate, generator=g,
                         worker_init_fn=functools.partial(seed_worker, parent_pid=os.getpid()),
                         drop_last=drop_last, persistent_workers=False, pin_memory=False)
