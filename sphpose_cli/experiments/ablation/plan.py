"""Turn suites into a deduplicated plan: distinct trainings, each inferred once per switch set.

Two variants whose resolved training configs hash the same share one run
(``runs/ablations/<key>/``); inference-time switches (``suites.INFER_KEYS``) become evaluations of
that run when ``sphpose infer`` takes ``--set``, otherwise they are folded into the training
overrides. The run key hashes the resolved config (``sphpose_cli.config.config_hash``), the seed,
the epochs and a fingerprint of the dataset, so a change to any of them retrains only the runs it
touches.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from sphpose_cli.experiments.ablation.suites import (SUITES, ablation_epochs, ablation_max_steps, ablation_settings,
                                                     variant_overrides)
from sphpose_cli.errors import SphposeError


class ConfigBackend(Protocol):
    """What the plan needs from the config tree (``sphpose_cli.config``)."""

    def config_hash(self, profile: str, overrides: tuple[str, ...]) -> str: ...

    def default_epochs(self, profile: str) -> int: ...


class SphposeConfigBackend:
    """:class:`ConfigBackend` over ``sphpose_cli.config`` (issue #7): ``load_config`` + ``config_hash``.

    Unknown override keys raise the config's own :class:`SphposeError` naming the key.
    """

    def _module(self):
        try:
            from sphpose_cli import config
        except ImportError as exc:
            raise SphposeError(f"sphpose ablate needs sphpose_cli.config (issue #7): {exc}") from None
        return config

    def config_hash(self, profile: str, overrides: tuple[str, ...]) -> str:
        config = self._module()
        return config.config_hash(config.load_config(profile, None, list(overrides)))

    def default_epochs(self, profile: str) -> int:
        return int(self._module().load_config(profile, None, []).train.epochs)


@dataclass(frozen=True)
class EvalSpec:
    """One inference + evaluation of a run.

    slug: folder name under ``RUN_DIR/eval/``; infer_overrides: ``--set`` values for
    ``sphpose infer``; tables: ``sphpose eval --table`` values to write.
    """

    slug: str
    infer_overrides: tuple[str, ...]
    tables: tuple[str, ...]


@dataclass
class RunSpec:
    """One distinct training: ``runs/ablations/<key>/``."""

    key: str
    train_overrides: tuple[str, ...]
    config_hash: str
    evals: dict[str, EvalSpec] = field(default_factory=dict)
    variants: list[tuple[str, str]] = field(default_factory=list)  # (suite, variant)


@dataclass(frozen=True)
class VariantRef:
    """Where a table row comes from: run key and evaluation slug."""

    suite: str
    variant: str
    run_key: str
    eval_slug: str


@dataclass
class Plan:
    """The whole ablation job: distinct runs, row references, and the shared settings."""

    profile: str
    data: Path
    seed: int
    epochs: int
    runs: dict[str, RunSpec]
    refs: dict[tuple[str, str], VariantRef]
    suites: list[str]
    infer_set: bool
    data_fingerprint: str
    max_steps: int | None = None


def eval_slug(infer_overrides: tuple[str, ...]) -> str:
    """Folder name of an evaluation: ``"default"`` or the overrides made filesystem-safe.

    >>> eval_slug(("model.refine=false",))
    'model.refine-false'
    """
    if not infer_overrides:
        return "default"
    return re.sub(r"[^A-Za-z0-9_.]+", "-", "+".join(infer_overrides))


def data_fingerprint(data: Path) -> str:
    """SHA-256 (16 hex) over the dataset's identity: resolved path, ``dataset.json`` and
    ``models/models_info.json`` bytes (a re-rendered or re-converted dataset changes them)."""
    h = hashlib.sha256(str(Path(data).resolve()).encode())
    for rel in ("dataset.json", "models/models_info.json"):
        p = Path(data) / rel
        h.update(rel.encode())
        h.update(p.read_bytes() if p.is_file() else b"<missing>")
    return h.hexdigest()[:16]


def run_key(config_hash: str, seed: int, epochs: int, fingerprint: str, max_steps: int | None = None) -> str:
    """The cache key of a training: 16 hex of SHA-256 over config hash, seed, epochs, dataset
    (and the step budget, when there is one)."""
    d = {"config": config_hash, "seed": seed, "epochs": epochs, "data": fingerprint}
    if max_steps:
        d["max_steps"] = int(max_steps)
    blob = json.dumps(d, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def build_plan(suites: list[str], profile: str, data: Path, seed: int, backend: ConfigBackend,
               infer_set: bool, epochs: int | None = None, fingerprint: str | None = None,
               max_steps: int | None = -1) -> Plan:
    """Deduplicate the variants of ``suites`` into distinct runs.

    Args:
        suites: suite names (``"mnist"`` is skipped here: it is not a pose run).
        profile: config profile; data: prepared dataset folder; seed: training seed.
        backend: config hashing; infer_set: whether ``sphpose infer`` accepts ``--set``.
        epochs: training epochs (default: :func:`suites.ablation_epochs` of the profile).
        fingerprint: dataset fingerprint (default: :func:`data_fingerprint` of ``data``).
        max_steps: step budget per training (-1: :func:`suites.ablation_max_steps` of the
            profile; None or 0: whole epochs).

    Every run's training overrides start with :func:`suites.ablation_settings` of the profile.
    """
    if epochs is None:
        epochs = ablation_epochs(profile, backend.default_epochs(profile))
    if max_steps == -1:
        max_steps = ablation_max_steps(profile)
    max_steps = int(max_steps) if max_steps else None
    fp = fingerprint if fingerprint is not None else data_fingerprint(data)
    runs: dict[str, RunSpec] = {}
    refs: dict[tuple[str, str], VariantRef] = {}
    for sname in suites:
        if sname not in SUITES:
            continue
        suite = SUITES[sname]
        for vname in suite.variants:
            train, infer = variant_overrides(vname)
            train = ablation_settings(profile) + train
            if not infer_set:
                train, infer = tuple(sorted(train + infer)), ()
            chash = backend.config_hash(profile, train)
            key = run_key(chash, seed, epochs, fp, max_steps)
            run = runs.setdefault(key, RunSpec(key, train, chash))
            slug = eval_slug(infer)
            old = run.evals.get(slug)
            tables = tuple(sorted(set(suite.eval_tables) | set(old.tables if old else ())))
            run.evals[slug] = EvalSpec(slug, infer, tables)
            run.variants.append((sname, vname))
            refs[(sname, vname)] = VariantRef(sname, vname, key, slug)
    return Plan(profile, Path(data), seed, epochs, runs, refs, list(suites), infer_set, fp, max_steps)
