"""The ablation suites: every variant as config overrides of one base config (issue #8).

This module is data only. Each suite reproduces one ablation table of the paper
(``/work/shared/seed/000_b2e7e797ce678136.txt`` §"Ablation Study"); each variant is a set of
logical switches over the base config of the profile. :data:`KEYS` maps a logical switch to the
dotted config key of ``sphpose_cli.config`` (a renamed key is a one-line fix there), and
:data:`VARIANTS` holds every variant's switches in one table.

A switch is *training-time* (it changes the trained network: a new run) or *inference-time*
(listed in :data:`INFER_KEYS`: applied with ``sphpose infer --set`` on an existing run, when the
engine supports it; otherwise it is folded into the training overrides and trained separately).

Metrics are percent. ``kind="auc"`` is the YCB-Video VOCap AUC up to 0.1 m, pooled over the
instances of ``subset``; ``kind="acc01d"`` is the LINEMOD accuracy at 0.1 × diameter (strict).
``distance``: ``adds`` (ADD-S), ``add`` (ADD) or ``add_or_s`` (ADD-S for the symmetric objects,
ADD otherwise). Paper values are the paper's reported numbers, with the dataset they belong to.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# --------------------------------------------------------------------------- config keys

#: logical switch -> dotted key of ``sphpose_cli.config`` (contract of issue #7).
KEYS: dict[str, str] = {
    "rotation_head": "sphere.head",          # "sphere" | "mlp"
    "grid": "sphere.grid",                   # G: samples per Euler angle (10, 20, 60, 120)
    "use_sphere": "model.use_sphere",        # spherical learning branch on/off
    "regression": "model.regression",        # "graph" | "cnn"
    "target": "model.target",                # "keypoints" | "parameter"
    "matching": "graph.matching",            # "bipartite" | "closest"
    "use_depth": "model.use_depth",          # graph initialised from depth, else the plane
    "refine": "model.refine",                # refined pose, else the coarse rotation
}

#: switches applied at inference time (no retraining) when ``sphpose infer --set`` exists.
INFER_KEYS: frozenset[str] = frozenset({"refine"})

#: variant name -> logical switches over the base config. ``{}`` is the base config itself.
VARIANTS: dict[str, dict[str, object]] = {
    # grid: the rotation head
    "mlp": {"rotation_head": "mlp"},
    "g10": {"grid": 10},
    "g20": {},
    "g60": {"grid": 60},
    "g120": {"grid": 120},
    # sl: direct regression / keypoints without spherical learning / with it
    "direct": {"use_sphere": False, "regression": "cnn", "target": "parameter"},
    "without_sl": {"use_sphere": False},
    "with_sl": {},
    # coarse: coarse rotation only / refined
    "coarse": {"refine": False},
    "refined": {},
    # regression: CNN vs graph x parameter vs keypoints
    "cnn_parameter": {"regression": "cnn", "target": "parameter"},
    "cnn_keypoints": {"regression": "cnn"},
    "graph_parameter": {"target": "parameter"},
    "graph_keypoints": {},
    # matching
    "closest": {"matching": "closest"},
    "bipartite": {},
    # depth: graph initialised from depth / from the mean-depth plane (RGB only)
    "depth": {},
    "plane": {"use_depth": False},
}


def format_value(value: object) -> str:
    """A switch value as ``--set`` text: booleans lower-case, the rest ``str``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def variant_overrides(name: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Dotted overrides of variant ``name``: ``(training_overrides, inference_overrides)``.

    Each is a sorted tuple of ``"key=value"`` strings, e.g. ``("sphere.grid=60",)``.
    """
    switches = VARIANTS[name]
    train = sorted(f"{KEYS[k]}={format_value(v)}" for k, v in switches.items() if k not in INFER_KEYS)
    infer = sorted(f"{KEYS[k]}={format_value(v)}" for k, v in switches.items() if k in INFER_KEYS)
    return tuple(train), tuple(infer)


# --------------------------------------------------------------------------- metrics and suites


@dataclass(frozen=True)
class Metric:
    """One metric column of a suite table (percent).

    column: CSV column name; kind: "auc" | "acc01d"; distance: "adds" | "add" | "add_or_s";
    subset: "all" | "symmetric" (instances of the dataset's symmetric objects only).
    """

    column: str
    kind: str
    distance: str
    subset: str = "all"
    label: str = ""


@dataclass(frozen=True)
class Suite:
    """One ablation table.

    variants: the ``variant`` column values, in order; metrics: the metric columns;
    paper: {variant: {column: reported value, percent}} for the row comparable to ours;
    paper_dataset: which dataset those values are from; paper_extra: other reported rows
    ({row label: {variant: value}}) shown in the Markdown only; eval_tables: which
    ``sphpose eval --table`` outputs to keep per run (per-object tables).
    """

    name: str
    title: str
    paper_table: str
    variants: tuple[str, ...]
    metrics: tuple[Metric, ...]
    paper: dict[str, dict[str, float]]
    paper_dataset: str
    paper_note: str = ""
    paper_extra: dict[str, dict[str, float]] = field(default_factory=dict)
    eval_tables: tuple[str, ...] = ("ycb",)


ADDS_ALL = Metric("auc_adds", "auc", "adds", "all", "ADD-S AUC")
ADDORS_ALL = Metric("auc_add_or_s", "auc", "add_or_s", "all", "ADD(-S) AUC")
ADDS_SYM = Metric("auc_adds_sym", "auc", "adds", "symmetric", "ADD-S AUC, symmetric objects")
ACC_ADDORS = Metric("acc_add_or_s_01d", "acc01d", "add_or_s", "all", "ADD(-S) accuracy < 0.1 d")

#: The paper's Table "Spherical learning ablation": ADD-S AUC per symmetric YCB-Video object.
PAPER_GRID_PER_OBJECT: dict[str, dict[str, float]] = {
    "024_bowl": {"mlp": 90.5, "g10": 85.4, "g20": 94.3, "g60": 93.5, "g120": 92.1},
    "036_wood_block": {"mlp": 89.0, "g10": 83.5, "g20": 94.1, "g60": 93.9, "g120": 90.5},
    "051_large_clamp": {"mlp": 92.7, "g10": 89.1, "g20": 95.6, "g60": 95.9, "g120": 94.6},
    "052_extra_large_clamp": {"mlp": 86.5, "g10": 90.3, "g20": 91.1, "g60": 90.5, "g120": 89.1},
    "061_foam_brick": {"mlp": 95.1, "g10": 93.7, "g20": 98.3, "g60": 97.7, "g120": 97.5},
}


def _mean_over_objects(table: dict[str, dict[str, float]], variant: str) -> float:
    vals = [row[variant] for row in table.values()]
    return round(sum(vals) / len(vals), 2)


SUITES: dict[str, Suite] = {
    "grid": Suite(
        name="grid", title="Spherical learning head: MLP vs rotation grids",
        paper_table='Table "Spherical learning ablation" (Tab:Ablation_YCB)',
        variants=("mlp", "g10", "g20", "g60", "g120"), metrics=(ADDS_SYM,),
        paper={v: {"auc_adds_sym": _mean_over_objects(PAPER_GRID_PER_OBJECT, v)}
               for v in ("mlp", "g10", "g20", "g60", "g120")},
        paper_dataset="YCB-Video, 5 symmetric objects",
        paper_note="The paper reports ADD-S AUC per symmetric object; its column here is the "
                   "mean of the five objects. Ours is pooled over every instance of the "
                   "dataset's symmetric objects.",
        paper_extra={k: dict(v) for k, v in PAPER_GRID_PER_OBJECT.items()}),
    "sl": Suite(
        name="sl", title="Spherical learning with the pose refinement: direct / w/o sl / w/ sl",
        paper_table='Table "ablation_study"',
        variants=("direct", "without_sl", "with_sl"), metrics=(ADDS_ALL,),
        paper={"direct": {"auc_adds": 81.9}, "without_sl": {"auc_adds": 87.1},
               "with_sl": {"auc_adds": 93.9}},
        paper_dataset="YCB-Video, with depth, all objects",
        paper_extra={"LINEMOD (no depth)": {"direct": 70.2, "without_sl": 77.6, "with_sl": 85.1}}),
    "coarse": Suite(
        name="coarse", title="Coarse rotation (spherical argmax) vs refined pose",
        paper_table='Table "coarse"',
        variants=("coarse", "refined"), metrics=(ADDS_ALL, ADDORS_ALL),
        paper={"coarse": {"auc_adds": 91.1, "auc_add_or_s": 79.5},
               "refined": {"auc_adds": 96.3, "auc_add_or_s": 92.7}},
        paper_dataset="YCB-Video, with depth, all objects",
        paper_note="The paper's \"ADD\" row equals its main table's ADD(-S) average (92.7)."),
    "regression": Suite(
        name="regression", title="Regression: CNN vs graph, pose parameters vs keypoints",
        paper_table='Table "ablation_regression"',
        variants=("cnn_parameter", "cnn_keypoints", "graph_parameter", "graph_keypoints"),
        metrics=(ADDS_ALL,),
        paper={"cnn_parameter": {"auc_adds": 85.9}, "cnn_keypoints": {"auc_adds": 93.6},
               "graph_parameter": {"auc_adds": 88.3}, "graph_keypoints": {"auc_adds": 96.3}},
        paper_dataset="YCB-Video, with depth, all objects",
        paper_extra={"LINEMOD (no depth)": {"cnn_parameter": 71.1, "cnn_keypoints": 85.9,
                                            "graph_parameter": 83.2, "graph_keypoints": 90.3}}),
    "matching": Suite(
        name="matching", title="Graph matching: closest vs bipartite",
        paper_table='Table "graph_matching"',
        variants=("closest", "bipartite"), metrics=(ADDS_ALL,),
        paper={"closest": {"auc_adds": 93.0}, "bipartite": {"auc_adds": 96.6}},
        paper_dataset="YCB-Video, with depth, all objects",
        paper_extra={"LINEMOD (no depth)": {"closest": 89.5, "bipartite": 90.3}}),
    "depth": Suite(
        name="depth", title="Graph initialisation: depth points vs mean-depth plane (RGB only)",
        paper_table='Table "LINEMOD_res", columns Ours(depth) and Ours(plane)',
        variants=("depth", "plane"), metrics=(ACC_ADDORS, ADDS_ALL),
        paper={"depth": {"acc_add_or_s_01d": 99.4}, "plane": {"acc_add_or_s_01d": 90.3}},
        paper_dataset="LINEMOD, 13 objects, mean of objects",
        paper_note="The paper's values are means over the 13 LINEMOD objects (RGB column for "
                   "the plane, RGBD column for depth); ours are pooled over the test instances.",
        eval_tables=("ycb", "linemod")),
}

#: every suite name ``sphpose ablate --suite`` takes, in run order ("all" runs them all).
SUITE_NAMES: tuple[str, ...] = (*SUITES, "mnist")

# --------------------------------------------------------------------------- budgets

#: training epochs of an ablation run as a fraction of the profile's default epochs
#: (``cfg.train.epochs``: mini 7, small 13). mini: 1.0, the demo's own training (the 1,000-step
#: object phase, then 7 epochs of 24 steps; issue #13, session 12: the only CPU recipe that learns
#: rotations in minutes; ~17 min a training on one thread of ``--jobs 2``, 12 trainings in ~2 h);
#: small: one epoch, cut by :data:`ABLATION_MAX_STEPS`. ``--epochs`` overrides.
EPOCH_SCALE: dict[str, float] = {"mini": 1.0, "small": 1 / 30, "paper": 1.0}


#: step budget of one ablation training per profile (``train.max_steps``; the LR schedule spans
#: it). small: 200 steps of its 186-step epochs (2 epochs, the second cut), after the object
#: phase of :data:`ABLATION_SETTINGS`; None: whole epochs. ``--max-steps`` overrides.
ABLATION_MAX_STEPS: dict[str, int | None] = {"mini": None, "small": 200, "paper": None}

#: training overrides every ablation run of a profile gets before its variant's (part of the
#: config hash, hence of the cache key). small (issue #13): the object phase cut from the
#: profile's 2,000 steps to 240 and no validation by the clock. Sized from the step times of the
#: small profile's own training (~1.0 s an object step, ~1.4 s an epoch step on 2 threads; about
#: 1.7x that on the one thread of a ``--jobs 2`` job): ~8 min of object phase + ~9 min of epochs
#: + inference per training, 12 trainings on 2 jobs in ~2 h. Estimated, not yet run as a suite.
ABLATION_SETTINGS: dict[str, tuple[str, ...]] = {"small": ("train.object_steps=240", "train.val_minutes=")}


def ablation_settings(profile: str) -> tuple[str, ...]:
    """The training overrides every ablation run of ``profile`` starts from (may be empty)."""
    return ABLATION_SETTINGS.get(profile, ())


def ablation_max_steps(profile: str) -> int | None:
    """The step budget of one ablation training under ``profile`` (None: whole epochs)."""
    return ABLATION_MAX_STEPS.get(profile)


def ablation_epochs(profile: str, default_epochs: int) -> int:
    """Epochs for one ablation training under ``profile`` (at least 1)."""
    return max(1, round(default_epochs * EPOCH_SCALE.get(profile, 1.0)))


def resolve_suites(name: str) -> list[str]:
    """``"all"`` -> every suite; a known name -> ``[name]``; otherwise ValueError naming them."""
    if name == "all":
        return list(SUITE_NAMES)
    names = [n.strip() for n in name.split(",") if n.strip()]
    bad = [n for n in names if n not in SUITE_NAMES]
    if bad or not names:
        raise ValueError(f"unknown suite {name!r}; choose from: all, {', '.join(SUITE_NAMES)}")
    return names
