"""Building the config tree: profiles, files and dotted overrides; dicts, hashes, inference keys.

``load_config(profile, config_file, overrides)`` resolves, in order: the profile's defaults
(``mini`` | ``small`` | ``paper``; ``paper`` is the paper's configuration), a YAML/JSON file
(a nested mapping, any subset of keys), then ``--set`` overrides ``"train.lr=3e-4"``. Values are
parsed by the field's type and checked by the section (``config: train.lr must be > 0, got -1``);
an unknown key is a :class:`SphposeError` naming it. Every setting has one key: nothing is
mirrored or derived inside the tree.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import types
import typing
from pathlib import Path
from typing import Any

from sphpose_cli.config.profiles import PROFILES
from sphpose_cli.config.tree import SECTIONS, Config, profile_config
from sphpose_cli.errors import InputError, SphposeError

# Keys a run's config.json carries beside the tree (written by the engine); ignored on load.
RUN_KEYS = ("world_size", "config_hash", "sphpose_version")
# Fields that do not change results: left out of :func:`config_hash`.
HASH_EXCLUDE = ("data.workers", "train.log_every")
# Keys of older config files (run folders, ablation caches, runs/demo) that are no longer fields:
# mirrors of another field (old name -> the field it mirrored, whose value it takes), or fields
# that were derived or never read (-> None: dropped). Accepted only when reading a file or a
# dict; ``--set`` with an old name is an unknown key that names the new one.
LEGACY_KEYS: dict[str, str | None] = {
    "model.rotation_head": "sphere.head",     # mirror of sphere.head (the field the head reads)
    "model.matching": "graph.matching",       # mirror of graph.matching
    "graph.use_icp": "model.icp",             # mirror of model.icp (graph.use_icp was never read)
    "data.batch_size": "train.batch_size",    # mirror of train.batch_size
    "graph.param_head": None,                 # derived from model.regression/target
    "sphere.in_channels": None,               # never read (the network passes the crop width)
    "sphere.point_size": None,                # never read
}

# Fields added after runs were first written (issue #13) whose profile values differ from their
# defaults: a resolved config that lacks one was trained with its default (the paper's
# behaviour), not with what the profile sets today (``config_from_dict``).
SINCE_KEYS = ("data.inplane_rot_deg", "sphere.norm", "model.crop_input", "model.zoom_size", "model.zoom_widths",
              "model.kp_anchor", "model.max_graph_instances", "train.seg_frames", "train.object_steps",
              "train.object_seg_frames", "loss.sym_target", "loss.sym_steps", "loss.sph_soft_sigma_deg",
              "seg.in_depth", "loss.seg_dice", "loss.w_trans", "model.base_spatial", "train.val_minutes",
              "model.centre_field", "loss.w_field", "model.graph_frame",
              "model.crop_classify", "model.class_seg_weight", "loss.w_cls", "train.object_lr_scale",
              "train.object_phase_lr_scale", "data.crop_shift", "data.crop_scale", "sphere.act_grid_beta",
              "seg.centre_offsets", "loss.w_offset", "model.mask_refiner", "loss.w_mask", "loss.mask_from_seg",
              "loss.seg_topk",
              # inference keys, but an older run infers as it did (its predictions reproduce)
              "model.hypothesis_twins", "model.hypothesis_colour", "model.base_centre",
              "graph.icp_visible", "graph.icp_start_corr_m", "model.t_align", "model.hypothesis_flips",
              "model.hypothesis_free_space", "model.rgb_translation",
              "model.hypothesis_fit_points", "sphere.readout_mean_deg", "seg.merge_centre", "model.twin_check",
              "model.hypothesis_axis_turns", "model.mask_shift", "model.class_challenge", "model.mask_refine_rounds",
              "model.silhouette_raster")
_ALWAYS_WRITTEN = (("model", "crop_size"), ("seg", "widths"), ("train", "epochs"), ("graph", "grid_size"))

#: keys ``sphpose infer --set`` may change on a trained run: read after the weights (masks,
#: graph initialisation, voting, fitting, ICP, the coarse/refined read-out); no parameter's shape
#: or meaning depends on them.
INFERENCE_KEYS = frozenset({
    "model.refine", "model.icp", "model.oracle_masks", "model.use_depth", "model.mask_depth_band",
    "model.min_mask_px", "model.t_from_centre", "model.t_align", "model.rgb_translation", "model.sampler",
    "model.silhouette_raster",
    "model.hypotheses", "model.hypothesis_nms_cells", "model.hypothesis_inlier_m", "model.hypothesis_free_space",
    "model.hypothesis_colour", "model.hypothesis_colour_tol", "model.hypothesis_twins", "model.hypothesis_visible",
    "model.hypothesis_flips", "model.hypothesis_fit_points", "model.class_seg_weight", "model.twin_check",
    "model.hypothesis_axis_turns", "model.mask_shift", "model.class_challenge", "model.mask_refine_rounds",
    "graph.icp_max_corr_m", "graph.icp_max_iter", "graph.icp_start_corr_m", "graph.icp_visible",
    "graph.vote_bandwidth_m",
    "graph.vote_cap", "graph.vote_seeds", "graph.vote_max_iter", "graph.fit_inlier_m",
    "graph.pnp_reproj_px", "graph.pnp_max_depth_ratio", "graph.mean_depth_m", "graph.eval_seed",
    "graph.num_samples", "graph.poisson_candidates", "sphere.readout_grid", "sphere.readout_mean_deg",
    "seg.merge_centre"})


# --------------------------------------------------------------------------- dict round trip


def config_to_dict(cfg) -> dict:
    """The tree (or one section) as plain JSON-able data (tuples become lists)."""
    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        return v

    return plain(cfg)


def _coerce(value, tp, key: str):
    """Check/convert a parsed value (from YAML/JSON or a --set string) to the field type ``tp``."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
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
            raise SphposeError(f"config: {key} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], key) for v in value)
        if args and len(value) != len(args):
            raise SphposeError(f"config: {key} must have {len(args)} values, got {len(value)}")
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
        raise SphposeError(f"config: {key} must be true or false, got {value!r}")
    if tp is int:
        if isinstance(value, bool):
            raise SphposeError(f"config: {key} must be an integer, got {value!r}")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        try:
            return int(str(value))
        except ValueError:
            raise SphposeError(f"config: {key} must be an integer, got {value!r}") from None
    if tp is float:
        if isinstance(value, bool):
            raise SphposeError(f"config: {key} must be a number, got {value!r}")
        try:
            return float(value)
        except (TypeError, ValueError):
            raise SphposeError(f"config: {key} must be a number, got {value!r}") from None
    if tp is str:
        if not isinstance(value, (str, int, float)) or isinstance(value, bool):
            raise SphposeError(f"config: {key} must be a string, got {value!r}")
        return str(value)
    return value


def _build(template, d: dict, prefix: str):
    """A dataclass like ``template`` (same class) with the fields of ``d`` coerced and applied."""
    cls = type(template)
    hints = typing.get_type_hints(cls)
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
                raise SphposeError(f"config: {key} must be a mapping, got {v!r}")
            kwargs[k] = _build(cur, v, key + ".")
        else:
            kwargs[k] = _coerce(v, hints[k], key)
    try:
        return dataclasses.replace(template, **kwargs)   # the section checks its values
    except (TypeError, ValueError) as exc:
        raise SphposeError(f"config: {prefix.rstrip('.') or 'config'}: {exc}") from None


def _set(d: dict, dotted: str, value) -> None:
    parts = dotted.split(".")
    for p in parts[:-1]:
        d = d.setdefault(p, {})
    d[parts[-1]] = value


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(a[k], v) if isinstance(v, dict) and isinstance(a.get(k), dict) else v
    return out


def _drop_legacy(d: dict) -> dict:
    """A copy of the nested dict ``d`` with the :data:`LEGACY_KEYS` of older files mapped or dropped.

    Raises:
        SphposeError: an old name and its field both given, with different values.
    """
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in d.items()}
    for old, new in LEGACY_KEYS.items():
        sect, name = old.split(".")
        if not isinstance(out.get(sect), dict) or name not in out[sect]:
            continue
        value = out[sect].pop(name)
        if new is None:
            continue
        nsect, nname = new.split(".")
        target = out.setdefault(nsect, {})
        if not isinstance(target, dict):
            continue   # _build names the malformed section
        if nname in target and target[nname] != value:
            raise SphposeError(f"config: {old} (the old name of {new}) is {value!r} but {new} is "
                               f"{target[nname]!r}; keep {new} only")
        target[nname] = value
    return out


def config_from_dict(d: dict, profile: str | None = None) -> Config:
    """Rebuild a :class:`Config` from :func:`config_to_dict` output (or any subset of keys).

    Missing keys take the profile's defaults (``d["profile"]``, else ``profile``, else ``mini``).
    Unknown keys raise; :data:`RUN_KEYS` are ignored; :data:`LEGACY_KEYS` are mapped or dropped.
    """
    if not isinstance(d, dict):
        raise SphposeError(f"config must be a mapping, got {type(d).__name__}")
    d = _drop_legacy({k: v for k, v in d.items() if k not in RUN_KEYS})
    prof = d.get("profile") or profile or "mini"
    if prof not in PROFILES:
        raise SphposeError(f"unknown profile {prof!r}; expected one of {', '.join(PROFILES)}")
    base = profile_config(prof)
    merged = _merge(config_to_dict(base), d)
    if _is_resolved(d):
        # a run's resolved config written before these fields existed: it was trained with the
        # behaviour they default to, whatever the profile sets today
        for key in SINCE_KEYS:
            sect, name = key.split(".")
            if name not in d.get(sect, {}):
                merged[sect][name] = _field_default(sect, name)
    merged["profile"] = prof
    return _build(base, merged, "")


def _is_resolved(d: dict) -> bool:
    """Whether ``d`` is a whole resolved config (a run's ``config.json`` or checkpoint) rather
    than a user's partial file: it has the fields every resolved config has always written."""
    return all(isinstance(d.get(sect), dict) and name in d[sect] for sect, name in _ALWAYS_WRITTEN)


def _field_default(section: str, name: str):
    """The dataclass default of ``section.name`` (the paper's value)."""
    f = {f.name: f for f in dataclasses.fields(SECTIONS[section])}[name]
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


# --------------------------------------------------------------------------- files and overrides


def parse_override(text: str) -> tuple[str, Any]:
    """``"train.lr=3e-4"`` → ``("train.lr", "3e-4")`` (the value is typed later, by its field)."""
    if "=" not in text:
        raise SphposeError(f"override {text!r} must look like key=value (e.g. train.lr=3e-4)")
    k, v = text.split("=", 1)
    k = k.strip()
    if not k:
        raise SphposeError(f"override {text!r} has an empty key")
    return k, v.strip()


def _check_path(dotted: str) -> None:
    parts = dotted.split(".")
    if len(parts) != 2 or not all(parts):
        raise SphposeError(f"unknown config key {dotted!r}: keys are section.field, e.g. train.lr")
    if parts[0] not in SECTIONS:
        raise SphposeError(f"unknown config key {dotted!r}: no section {parts[0]!r} "
                           f"(sections: {', '.join(SECTIONS)})")
    if dotted in LEGACY_KEYS:
        new = LEGACY_KEYS[dotted]
        raise SphposeError(f"unknown config key {dotted!r}: "
                           + (f"set {new} instead" if new else "it is no longer a setting"))


def read_config_file(path: str | Path) -> dict:
    """A nested mapping from a ``.yaml``/``.yml``/``.json`` file (InputError when malformed)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "config file not found") from None
    except UnicodeDecodeError:
        raise InputError(path, "not a text file (a config is UTF-8 YAML or JSON)") from None
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc.strerror or exc})") from None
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
        overrides: ``["train.lr=3e-4", "graph.matching=closest", "sphere.grid=60"]``.
    Raises:
        SphposeError / InputError: unknown key (named), bad value (named), conflicting profile.
    """
    given: dict = {}
    if config_file is not None:
        given = {k: v for k, v in read_config_file(config_file).items() if k not in RUN_KEYS}
    fprof = given.get("profile")
    if profile is not None and fprof is not None and fprof != profile:
        raise SphposeError(f"{config_file}: profile {fprof!r} conflicts with --profile {profile}")
    prof = profile or fprof or "mini"
    given = _drop_legacy(given)
    for text in overrides:
        k, v = parse_override(text)
        if k == "profile":
            raise SphposeError("choose the profile with --profile, not an override")
        _check_path(k)
        _set(given, k, v)
    given["profile"] = prof
    return config_from_dict(given)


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
    return config_from_dict(d)


def config_hash(cfg: Config) -> str:
    """Stable 12-hex hash of the resolved tree, without :data:`HASH_EXCLUDE` (ablation caching)."""
    d = config_to_dict(cfg)
    for k in HASH_EXCLUDE:
        sect, name = k.split(".")
        d.get(sect, {}).pop(name, None)
    blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:12]
