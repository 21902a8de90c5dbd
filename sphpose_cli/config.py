"""The typed config tree: one dataclass per stage, profiles, files and dotted overrides.

``load_config(profile, config_file, overrides)`` resolves, in order: the profile's defaults
(``mini`` | ``small`` | ``paper``; ``paper`` is the paper's configuration), a YAML/JSON file
(a nested mapping, any subset of keys), then ``--set`` overrides ``"train.lr=3e-4"``. Values are
parsed by the field's type; an unknown key is a :class:`SphposeError` naming it.

Variant switches live in :class:`ModelConfig` and are mirrored into the stage configs that use
them (``model.rotation_head → sphere.head``, ``model.matching → graph.matching``,
``model.icp → graph.use_icp``, ``train.batch_size → data.batch_size``): setting either side
works; when both are set, the ``model``/``train`` side wins. ``graph.param_head`` is derived
(built only for ``regression=graph, target=parameter``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sphpose_cli.errors import InputError, SphposeError

PROFILES = ("mini", "small", "paper")
# Keys a resolved config.json may carry beside the tree (written by the engine); ignored on load.
META_KEYS = ("world_size", "config_hash", "sphpose_version")
# Fields that do not change results: left out of :func:`config_hash`.
HASH_EXCLUDE = ("data.workers", "train.log_every")
# (variant switch, mirrored stage field)
LINKS = (("model.rotation_head", "sphere.head"), ("model.matching", "graph.matching"),
         ("model.icp", "graph.use_icp"), ("train.batch_size", "data.batch_size"))


def _sphere_config_cls():
    from sphpose_cli.model.sphere.config import SphereConfig

    return SphereConfig


def _graph_config_cls():
    from sphpose_cli.model.graph.config import GraphConfig

    return GraphConfig


@dataclass
class DataConfig:
    """Data loading and augmentation.

    image_size: (W, H) pixels; derived from the dataset (``DatasetMeta.image_size``), None until
        known. color_jitter: brightness/contrast/saturation jitter amplitude (0 = off).
    depth_noise_m: std of Gaussian depth noise, metres. min_visib_fract / min_visib_px: instances
        below either are dropped from ``instances`` (kept in ``label``).
    """

    image_size: tuple[int, int] | None = None
    color_jitter: float = 0.2
    depth_noise_m: float = 0.002
    workers: int = 2
    batch_size: int = 8
    min_visib_fract: float = 0.1
    min_visib_px: int = 20


@dataclass
class SegConfig:
    """Segmentation CNN (PVN3D Modified_PSPNet template; paper widths by default).

    widths: encoder channels of layer1..4 (ResNet-18: 64, 128, 256, 512). dilated: output stride 8.
    psp_channels / psp_bins: pyramid pooling output width and bins. up_channels: the three ×2
    upsampling stages (1/4, 1/2, 1/1). feat_channels: the ``final`` per-pixel feature head.
    taps: strides of the feature maps sampled for the graph (8, 4, 2, 1). skip: concatenate the
    encoder map of the same stride in the decoder (ours). dropout: Dropout2d after PSP/up stages.
    head_stride: resolution of the two 1×1 heads: 1 (the template's, full resolution after the
    third upsampling stage) or 2 (ours, for CPU profiles: the third stage is dropped, the heads run
    at 1/2 and the class logits are bilinearly upsampled to full resolution; tap 1 is then the
    ``final`` features at 1/2).
    """

    backbone: str = "resnet18"
    widths: tuple[int, int, int, int] = (64, 128, 256, 512)
    dilated: bool = True
    psp_channels: int = 1024
    psp_bins: tuple[int, ...] = (1, 2, 3, 6)
    up_channels: tuple[int, int, int] = (256, 64, 64)
    feat_channels: int = 128
    taps: tuple[int, ...] = (8, 4, 2, 1)
    skip: bool = True
    dropout: float = 0.15
    head_stride: int = 1

    def __post_init__(self) -> None:
        if self.head_stride not in (1, 2):
            raise SphposeError(f"seg.head_stride must be 1 or 2, got {self.head_stride!r}")


@dataclass
class ModelConfig:
    """Variant switches (every ablation row is one value here) and the assembly's knobs.

    rotation_head: ``sphere`` (spherical learning, grid G in ``sphere``) | ``mlp``.
    use_sphere: spherical learning on; off → the baseline head's rotation is the coarse one.
    matching: ``bipartite`` | ``closest`` (vertex ↔ sample assignment).
    regression: ``graph`` (GCN with unpooling) | ``cnn`` (per-sample MLP on the same CNN features).
    target: ``keypoints`` (offsets → voting → fit) | ``parameter`` (direct 6D rotation + t).
    use_depth: depth-initialised graph and Kabsch fit; off → plane at the mean depth, PnP.
    refine: off → pose = coarse rotation + the baseline head's translation (no graph stage).
    icp: ICP refinement against depth after the fit (paper: off).
    oracle_masks: GT masks at inference when ground truth is given.
    crop_size: side of the square per-object feature crop fed to the rotation head, cells.
    crop_margin: relative margin added around the mask's bounding box for the crop.
    coarse_feature: give every vertex the coarse rotation (6D, detached) as extra features.
    kp_clamp: keypoint/deformation offsets are predicted in object diameters, targets clamped
        to ±kp_clamp. kp_relative: the head predicts each keypoint relative to the vertices'
        centroid (the vertex's own offset from it is subtracted analytically); the votes and the
        loss (keypoint − vertex) are unchanged; off: the head predicts keypoint − vertex.
    global_feature: width of a PointNet-style object descriptor (max-pooled MLP of the level-0
        vertex features and coordinates) appended to every vertex's input (ours; 0 = off).
    t_from_centre: with depth, the translation puts the model's centre keypoint on the voted
        centre (the rotation still comes from the robust keypoint fit); off: the fit's own t.
    mask_depth_band: with depth at inference, predicted-mask pixels farther than this many object
        diameters from the mask's median depth are dropped (0 = off; never for oracle masks). chamfer_points: camera-facing GT points per instance for the Chamfer loss.
    loss_points: model points per object for the parameter (ADD-style) loss.
    min_mask_px: predicted masks with fewer pixels are not detections.
    max_train_instances: at most this many instances per batch enter the per-object losses
        (a seeded random subset; 0 = all).
    sampler: ``poisson`` (scipy Poisson-disc, the paper's) | ``stratified`` (vectorised
        jittered-grid stand-in, ~100× faster; ``model/batched_graph.py``).
    """

    rotation_head: str = "sphere"
    use_sphere: bool = True
    matching: str = "bipartite"
    regression: str = "graph"
    target: str = "keypoints"
    use_depth: bool = True
    refine: bool = True
    icp: bool = False
    oracle_masks: bool = False
    crop_size: int = 32
    crop_margin: float = 0.15
    coarse_feature: bool = True
    kp_clamp: float = 3.0
    kp_relative: bool = True
    global_feature: int = 0
    t_from_centre: bool = True
    mask_depth_band: float = 0.0
    chamfer_points: int = 1000
    loss_points: int = 500
    min_mask_px: int = 20
    max_train_instances: int = 0
    sampler: str = "poisson"

    def __post_init__(self) -> None:
        for name, allowed in (("rotation_head", ("sphere", "mlp")), ("matching", ("bipartite", "closest")),
                              ("regression", ("graph", "cnn")), ("target", ("keypoints", "parameter")),
                              ("sampler", ("poisson", "stratified"))):
            if getattr(self, name) not in allowed:
                raise SphposeError(f"model.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.crop_size < 4 or self.kp_clamp <= 0:
            raise SphposeError("model.crop_size must be ≥ 4 and model.kp_clamp > 0")


@dataclass
class LossConfig:
    """Loss weights (PVN3D: seg 2, keypoints 1). Chamfer, keypoint and parameter losses are in
    object diameters, the spherical loss is a cross-entropy (nats)."""

    w_seg: float = 2.0
    w_sph: float = 1.0
    w_cd: float = 1.0
    w_kp: float = 1.0
    w_param: float = 1.0


@dataclass
class TrainConfig:
    """Optimisation. lr/weight_decay for AdamW; scheduler ``cosine`` | ``constant`` with
    ``warmup_steps`` linear warm-up; grad_clip: max global grad norm (0 = off).
    max_steps: a step budget (0 = off): training ends after min(max_steps, epochs × steps per
    epoch) optimiser steps, the last epoch cut short, and the LR schedule spans that total (used
    by the ablation suites to fit a time budget; the paper trains whole epochs)."""

    epochs: int = 50
    lr: float = 1e-3
    weight_decay: float = 1e-4
    batch_size: int = 8
    amp: bool = False
    seed: int = 0
    val_every: int = 1
    log_every: int = 10
    grad_clip: float = 5.0
    scheduler: str = "cosine"
    warmup_steps: int = 50
    max_steps: int = 0


@dataclass
class Config:
    """The whole tree. Build it with :func:`load_config` / :func:`profile_config`."""

    profile: str = "paper"
    data: DataConfig = field(default_factory=DataConfig)
    seg: SegConfig = field(default_factory=SegConfig)
    sphere: Any = field(default_factory=lambda: _sphere_config_cls()())
    graph: Any = field(default_factory=lambda: _graph_config_cls()())
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)


def profile_config(profile: str) -> Config:
    """The defaults of a profile (see docs/network.md for the numbers)."""
    if profile not in PROFILES:
        raise SphposeError(f"unknown profile {profile!r}; expected one of {', '.join(PROFILES)}")
    sph = _sphere_config_cls().for_profile(profile)
    gra = _graph_config_cls().for_profile(profile)
    if profile == "paper":
        return Config(profile="paper", sphere=sph, graph=gra)
    if profile == "small":
        return Config(
            profile="small", sphere=sph, graph=gra,
            seg=SegConfig(widths=(16, 32, 64, 96), psp_channels=96, psp_bins=(1, 2, 4),
                          up_channels=(48, 24, 16), feat_channels=32, taps=(4, 2, 1), dropout=0.1,
                          head_stride=2),
            model=ModelConfig(crop_size=24, chamfer_points=500, loss_points=300, sampler="stratified",
                              max_train_instances=8, global_feature=32, mask_depth_band=1.0),
            train=TrainConfig(epochs=30, lr=1e-3, batch_size=8))
    # mini: tuned for `make demo` on 2 CPU cores (docs/network.md, "Profiles"): thin full- and
    # half-resolution decoder stages (they dominated the step time), a global object descriptor,
    # a light spherical loss (its 8,000-way CE cannot generalise in a few hundred steps and its
    # gradient is noise for the shared encoder), lr 4e-3, 14 epochs ≈ 660 steps.
    return Config(
        profile="mini", sphere=sph, graph=gra,
        data=DataConfig(workers=1, batch_size=8),
        seg=SegConfig(widths=(16, 32, 64, 96), psp_channels=96, psp_bins=(1, 2, 4),
                      up_channels=(48, 24, 16), feat_channels=32, taps=(4, 2, 1), dropout=0.0),
        model=ModelConfig(crop_size=16, chamfer_points=200, loss_points=200, sampler="stratified",
                          max_train_instances=16, global_feature=32, mask_depth_band=1.0),
        loss=LossConfig(w_sph=0.2),
        train=TrainConfig(epochs=14, lr=4e-3, batch_size=8, warmup_steps=20, val_every=7))


# --------------------------------------------------------------------------- dict round trip


def config_to_dict(cfg: Config) -> dict:
    """The tree as plain JSON-able data (tuples become lists)."""
    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        return v

    return plain(cfg)


def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _coerce(value, tp, key: str):
    """Check/convert a parsed value (from YAML/JSON or a --set string) to the field type ``tp``."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            if type(None) in args:
                return None
        errs = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, key)
            except SphposeError as exc:
                errs.append(str(exc))
        raise SphposeError(errs[0] if errs else f"{key}: bad value {value!r}")
    if origin is tuple:
        if isinstance(value, str):
            s = value.strip().strip("[]()")
            value = [x.strip() for x in s.split(",") if x.strip()] if s else []
        if not isinstance(value, (list, tuple)):
            raise SphposeError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], key) for v in value)
        if args and len(value) != len(args):
            raise SphposeError(f"{key}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, key) for v, a in zip(value, args or [Any] * len(value)))
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "0", "no", "off"):
            return False
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise SphposeError(f"{key}: expected true/false, got {value!r}")
    if tp is int:
        if isinstance(value, bool):
            raise SphposeError(f"{key}: expected an integer, got {value!r}")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        try:
            return int(str(value))
        except ValueError:
            raise SphposeError(f"{key}: expected an integer, got {value!r}") from None
    if tp is float:
        if isinstance(value, bool):
            raise SphposeError(f"{key}: expected a number, got {value!r}")
        try:
            return float(value)
        except (TypeError, ValueError):
            raise SphposeError(f"{key}: expected a number, got {value!r}") from None
    if tp is str:
        if not isinstance(value, (str, int, float)) or isinstance(value, bool):
            raise SphposeError(f"{key}: expected a string, got {value!r}")
        return str(value)
    return value


def _build(template, d: dict, prefix: str):
    """A dataclass like ``template`` (same class) with the fields of ``d`` coerced and applied."""
    cls = type(template)
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if k not in names:
            raise SphposeError(f"unknown config key {key!r} (known in {prefix.rstrip('.') or 'the top level'}: "
                               f"{', '.join(sorted(names))})")
        cur = getattr(template, k)
        if dataclasses.is_dataclass(cur):
            if not isinstance(v, dict):
                raise SphposeError(f"{key}: expected a mapping, got {v!r}")
            kwargs[k] = _build(cur, v, key + ".")
        else:
            kwargs[k] = _coerce(v, hints[k], key)
    try:
        return dataclasses.replace(template, **kwargs)
    except (TypeError, ValueError) as exc:   # stage configs validate in __post_init__
        raise SphposeError(f"{prefix.rstrip('.') or 'config'}: {exc}") from None


def _get(d: dict, dotted: str):
    for p in dotted.split("."):
        d = d[p]
    return d


def _set(d: dict, dotted: str, value) -> None:
    parts = dotted.split(".")
    for p in parts[:-1]:
        d = d.setdefault(p, {})
    d[parts[-1]] = value


def _touched(d: dict, dotted: str) -> bool:
    try:
        _get(d, dotted)
        return True
    except (KeyError, TypeError):
        return False


def _sync_links(d: dict, given: dict, template: Config) -> None:
    """Mirror variant switches into stage configs (in the nested dict ``d``, in place)."""
    for src, dst in LINKS:
        sect, name = dst.split(".")
        if not any(f.name == name for f in dataclasses.fields(getattr(template, sect))):
            continue   # that stage has no such field: nothing to mirror
        if _touched(given, dst) and not _touched(given, src):
            _set(d, src, _get(d, dst))
        _set(d, dst, _get(d, src))
    m = d["model"]
    _set(d, "graph.param_head", m["regression"] == "graph" and m["target"] == "parameter")


def config_from_dict(d: dict, profile: str | None = None) -> Config:
    """Rebuild a :class:`Config` from :func:`config_to_dict` output (or any subset of keys).

    Missing keys take the profile's defaults (``d["profile"]``, else ``profile``, else ``mini``).
    Unknown keys raise; :data:`META_KEYS` are ignored.
    """
    if not isinstance(d, dict):
        raise SphposeError(f"config must be a mapping, got {type(d).__name__}")
    d = {k: v for k, v in d.items() if k not in META_KEYS}
    prof = d.get("profile") or profile or "mini"
    base = profile_config(prof)
    merged = _merge(config_to_dict(base), d)
    _sync_links(merged, d, base)
    merged["profile"] = prof
    # Validate the variant switches first, so an error names the key the user set.
    merged = {"model": merged.pop("model"), **merged}
    return _build(base, merged, "")


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(a[k], v) if isinstance(v, dict) and isinstance(a.get(k), dict) else v
    return out


def parse_override(text: str) -> tuple[str, Any]:
    """``"train.lr=3e-4"`` → ``("train.lr", "3e-4")`` (the value is typed later, by its field)."""
    if "=" not in text:
        raise SphposeError(f"override {text!r} must look like key=value (e.g. train.lr=3e-4)")
    k, v = text.split("=", 1)
    k = k.strip()
    if not k:
        raise SphposeError(f"override {text!r} has an empty key")
    return k, v.strip()


def read_config_file(path: str | Path) -> dict:
    """A nested mapping from a ``.yaml``/``.yml``/``.json`` file (InputError when malformed)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "config file not found") from None
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc})") from None
    if path.suffix.lower() == ".json":
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(path, f"invalid JSON: {exc.msg}", line=exc.lineno) from None
    else:
        import yaml

        try:
            d = yaml.safe_load(text) or {}
        except yaml.YAMLError as exc:
            line = getattr(getattr(exc, "problem_mark", None), "line", None)
            raise InputError(path, "invalid YAML", line=None if line is None else line + 1) from None
    if not isinstance(d, dict):
        raise InputError(path, "expected a mapping of sections (data, seg, model, ...)")
    return d


def load_config(profile: str | None = "mini", config_file: str | Path | None = None,
                overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Profile defaults, then ``config_file``, then dotted ``overrides``; validated.

    Args:
        profile: ``mini`` | ``small`` | ``paper``; None takes the file's ``profile`` (else mini).
            A file naming another profile than a given one is an error.
        config_file: YAML or JSON nested mapping (a resolved ``config.json`` works too).
        overrides: ``["train.lr=3e-4", "model.matching=closest", "sphere.grid=60"]``.
    Raises:
        SphposeError / InputError: unknown key (named), bad value, conflicting profile.
    """
    given: dict = {}
    if config_file is not None:
        given = {k: v for k, v in read_config_file(config_file).items() if k not in META_KEYS}
    fprof = given.get("profile")
    if profile is not None and fprof is not None and fprof != profile:
        raise SphposeError(f"{config_file}: profile {fprof!r} conflicts with --profile {profile}")
    prof = profile or fprof or "mini"
    for text in overrides:
        k, v = parse_override(text)
        if k == "profile":
            raise SphposeError("choose the profile with --profile, not an override")
        _check_path(k)
        _set(given, k, v)
    given["profile"] = prof
    return config_from_dict(given)


#: keys ``sphpose infer --set`` may change on a trained run: read after the weights (masks,
#: graph initialisation, voting, fitting, ICP, the coarse/refined read-out); no parameter's shape
#: or meaning depends on them.
INFERENCE_KEYS = frozenset({
    "model.refine", "model.icp", "model.oracle_masks", "model.use_depth", "model.mask_depth_band",
    "model.min_mask_px", "model.t_from_centre", "model.sampler",
    "graph.use_icp", "graph.icp_max_corr_m", "graph.icp_max_iter", "graph.vote_bandwidth_m",
    "graph.vote_cap", "graph.vote_seeds", "graph.vote_max_iter", "graph.fit_inlier_m",
    "graph.pnp_reproj_px", "graph.pnp_max_depth_ratio", "graph.mean_depth_m", "graph.eval_seed",
    "graph.num_samples", "graph.poisson_candidates"})


def with_inference_overrides(cfg: Config, overrides: list[str] | tuple[str, ...]) -> Config:
    """A copy of a trained run's ``cfg`` with inference-time ``--set`` overrides applied.

    Args:
        cfg: the run's config; overrides: ``["model.icp=true", "graph.vote_cap=2000"]``.
    Raises:
        SphposeError: a malformed override, an unknown key, or a key outside
            :data:`INFERENCE_KEYS` (it would change the trained network: train another run).
    """
    d = config_to_dict(cfg)
    for text in overrides:
        k, v = parse_override(text)
        _check_path(k)
        if k not in INFERENCE_KEYS:
            raise SphposeError(f"--set {k}: not an inference-time key (it changes the trained network; "
                               f"train a run with it instead). Inference-time keys: {', '.join(sorted(INFERENCE_KEYS))}")
        _set(d, k, v)
        for a, b in LINKS:  # both sides of a mirrored switch, so the one set here wins
            if k in (a, b):
                _set(d, b if k == a else a, v)
    return config_from_dict(d)


def _check_path(dotted: str) -> None:
    parts = dotted.split(".")
    if len(parts) != 2 or not all(parts):
        raise SphposeError(f"unknown config key {dotted!r}: keys are section.field, e.g. train.lr")


def config_hash(cfg: Config) -> str:
    """Stable 12-hex hash of the resolved tree, without :data:`HASH_EXCLUDE` (ablation caching)."""
    d = config_to_dict(cfg)
    for k in HASH_EXCLUDE:
        sect, name = k.split(".")
        d.get(sect, {}).pop(name, None)
    blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:12]
