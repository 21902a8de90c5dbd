"""The root of the pose network's config tree, its variant switches and optimisation; and the
rotated-MNIST experiment's config.

``Config`` holds one section per stage (:mod:`sphpose_cli.config.sections`) plus ``model``
(the assembly's switches: every ablation row is one value of ``model``, ``sphere.head``,
``sphere.grid`` or ``graph.matching``), ``loss`` and ``train``. Every setting has one field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sphpose_cli.config import checks as check
from sphpose_cli.config.loss_config import LossConfig
from sphpose_cli.config.profiles import PROFILES, profile_fields
from sphpose_cli.config.sections import (SAMPLERS, T_ALIGN, DataConfig, GraphConfig, SegConfig, Section,
                                         SphereConfig)


@dataclass
class ModelConfig(Section):
    """Variant switches and the assembly's knobs.

    use_sphere: spherical learning on (the head is ``sphere.head``); off → the baseline head's
        rotation is the coarse one.
    regression: ``graph`` (GCN with unpooling) | ``cnn`` (per-sample MLP on the same CNN features).
    target: ``keypoints`` (offsets → voting → fit) | ``parameter`` (direct 6D rotation + t; with
        ``regression=graph`` the graph decoder gets its pooled parameter head).
    use_depth: depth-initialised graph and Kabsch fit; off → plane at the mean depth, PnP.
    refine: off → pose = coarse rotation + the baseline head's translation (no graph stage).
    icp: ICP against depth after the fit (paper: off; ``graph.icp_*``); oracle_masks: GT masks at inference.
    crop_size: side of the rotation head's square feature crop, cells (≥ 4); crop_margin: its margin.
    coarse_feature: give every vertex the coarse rotation (6D, detached) as extra features.
    kp_clamp: offsets are predicted in object diameters, targets clamped to ±kp_clamp. kp_relative:
        the head predicts each keypoint relative to the vertices' centroid (the vertex's own offset
        subtracted analytically; votes and loss unchanged); off: it predicts keypoint − vertex.
    global_feature: width of a PointNet-style descriptor (max-pooled MLP of the level-0 vertices) per vertex (0 = off).
    t_from_centre: with depth, t puts the model's centre keypoint on the voted centre; off: the fit's t.
    t_align: with depth at inference, the fit's translation re-centred on the masked depth under its
        rotation (ours; ``poses.centroid_translation``): ``none`` | ``centroid`` (3 axes) | ``ray`` (along
        the ray) | ``surface`` (fitted to it, the rotation held: ``poses.surface_translation``) |
        ``ray_surface`` (``ray``, then ``surface``); before ICP ``*surface`` = ``ray``.
    rgb_translation: without depth, ``none`` | ``silhouette``: the translation refitted so the model's
        silhouette under the pose's rotation covers the mask (``model/silhouette.py``; ours).
    silhouette_raster: how that silhouette (and ``mask_shift``'s, and the mask's verification of
        hypotheses) is drawn: ``points`` (the model's surface points' pixels, closed) | ``mesh`` (the
        mesh's triangles by the pixel-centre rule, the renderers' own; ``silhouette.rasterise_mesh``).
    mask_depth_band: with depth at inference, predicted-mask pixels farther than this many object
        diameters from the mask's median depth are dropped (0 = off; never for oracle masks).
    chamfer_points: camera-facing GT points per instance for the Chamfer loss; loss_points: model
        points per object for the parameter (ADD-style) loss.
    min_mask_px: predicted masks with fewer pixels are not detections.
    max_train_instances: at most this many instances per batch enter the per-object losses (a
        seeded random subset; 0 = all). max_graph_instances: of those, the graph stage (and its
        losses) trains on the first this many only (0 = all; ours): many cheap crops, a few graphs.
    sampler: ``poisson`` (scipy Poisson-disc, the paper's) | ``stratified`` (vectorised
        jittered-grid stand-in, ~100× faster; ``model/graph/sampling.py``).
    hypotheses: K ≥ 1 rotation hypotheses verified at inference (ours, issue #13; ``model/hypotheses.py``):
        the spherical head's top-K distinct grid cells, each ICP-fitted to the masked depth (without
        depth, with ``rgb_translation=silhouette``: to the mask, by its silhouette) and scored with the
        pipeline's pose; 1 = the paper's pipeline (no verification). Needs ``sphere.head=sphere``, else as 1.
    hypothesis_nms_cells: hypotheses are > this many grid steps (2π / ``sphere.grid``) apart (> 0).
    hypothesis_inlier_m: a depth point is explained within this distance of the posed model, metres.
    hypothesis_free_space: weight (≥ 0) of the free-space violation in a hypothesis' score: the
        fraction of its posed model points that would hide depth observed more than
        ``hypothesis_inlier_m`` behind them (``model/hypotheses.py``); 0 = fitness alone.
    hypothesis_visible: a candidate's depth fitness counts only its camera-facing model points.
    hypothesis_flips: the n best candidates' half turns about the model axes are fitted too (0 = off);
        hypothesis_fit_points: candidates are fitted on at most this many depth points (0 = all).
    hypothesis_axis_turns: n ≥ 2: in the depth verification (``hypotheses`` > 1 or ``twin_check``), for
        an object round but for a part (a mug's body; found from its surface, ``model/axis_turns.py``)
        the best candidate's turns by ``k · 2π / n`` about that axis are fitted too (ours, issue #13;
        0 = off).
    mask_shift: with depth, the final pose moved in the image plane by the shift, up to this fraction of
        the mask box's side, that best fits its silhouette to the mask, then ICP-fitted again with
        ``icp`` (``poses.mask_shifted_pose``; ours, issue #13; 0 = off).
    class_challenge: with ``crop_classify``, a class held by a candidate the class head is unsure of (< 0.9)
        goes to an unassigned one it is sure of, of at least half the holder's pixels
        (``instances.challenge_classes``; ours, issue #13; off = the assignment as it is).
    hypothesis_twins: also verify each candidate's geometric twins, the turns about the model's
        box axes that map its surface onto itself (a box's flips; ``model/colour.py``).
    hypothesis_colour: weight (≥ 0) of the colour term that picks among a candidate's twins: the
        fraction of observed points explained within ``hypothesis_inlier_m`` and within
        ``hypothesis_colour_tol`` (> 0) of the model's chromaticity (``rgb / (r + g + b)``) there.
    twin_check: with depth and ``hypotheses = 1``, the pipeline's pose alone goes through the
        verification: its geometric twins (``hypothesis_twins``) picked among by colour, its half
        turns (``hypothesis_flips``) ranked by depth; a chosen twin or flip is ICP-fitted (ours,
        issue #13; off = the paper's pipeline).
    crop_input: what the per-object stage reads (ours, issue #13): ``features`` (a
        ``crop_size``² crop of the segmentation CNN's per-pixel features, the paper's) |
        ``image`` (a ``zoom_size``² zoom-in crop of RGB + mask + depth through a small object
        CNN, ``model/zoom.py``: the rotation head reads its stride-4 map, the graph its stride-4
        and stride-2 maps).
    zoom_size: side of the zoom-in crop, pixels (a multiple of 8). zoom_widths: the object CNN's
        channels at strides 2, 4 and 8.
    kp_anchor: keypoints anchored on the coarse pose (issue #13 item 4): every vertex's keypoint
        offsets are the graph's residual plus the offsets to ``R_coarse · kp_model + t_coarse``
        (``t_coarse`` from the baseline head, which is then built); the graph learns
        corrections of the coarse pose. Off: the head predicts the keypoints on its own.
    base_spatial: the baseline head also reads its map flattened at 8×8 (ours, issue #13), not
        only its global mean and max (pooled features cannot say where the centre lies).
    base_centre: ``regress`` (the MLP's (du, dv)) | ``softargmax``: plus the expectation of a
        heatmap over the crop (``model/heads.py``) | ``softargmax_detached``: its gradient stops at the crop.
    centre_field: with depth and ``crop_input=image``, every masked depth pixel of the zoom-in
        crop votes the object's centre through a per-pixel 3D offset field (``model/centre_field.py``;
        ours, issue #13 item 7); the median vote replaces the baseline head's translation as the
        keypoints' anchor (``kp_anchor``). Off (or without depth): the baseline's.
    graph_frame: what the graph sees of its anchor (ours, issue #13 item 4; needs ``kp_anchor``):
        ``camera`` (the vertex coordinates about their centroid, camera frame, and the coarse
        rotation as 6D: the anchor's translation is not an input, so its error cannot be
        seen) | ``coarse`` (also each level-0 vertex in the coarse pose's object frame,
        ``R_coarseᵀ (x − t_coarse)``, and its offset to the nearest camera-facing model
        surface point there, with the signed point-to-plane distance, all in diameters: the
        misfit between the observed surface and the coarse-posed model, read per vertex and
        by the global descriptor; the keypoint residuals are predicted in that frame and
        turned by ``R_coarse``; ``model/graph/anchor_frame.py``).
    crop_classify: the object CNN also says which object its crop shows (ours, issue #13;
        ignored with ``crop_input=features``; ``model/instances.py``): a class head trained with
        ``loss.w_cls``, and at inference every connected component of the segmentation is a
        candidate, assigned to at most one class by the head's and the segmentation's
        probabilities together.
        Off: each class's largest component, labelled by the segmentation alone (the paper's).
    class_seg_weight: with ``crop_classify``, the weight (≥ 0) of the segmentation's log
        probability beside the class head's in that assignment (0: the head alone decides).
    mask_refiner: with ``crop_classify`` (and ``crop_input=image``), a small U-Net of its own completes
        each candidate's mask in a zoom-in crop around it (``model/mask_refine.py``; ours, issue #13):
        trained with ``loss.w_mask`` on cut ground-truth masks (with ``loss.mask_from_seg``, also on the
        segmentation's own candidates). mask_refine_rounds: with a trained refiner, how many times inference
        replaces each candidate by its completion before the candidates that are one object are joined
        (0 = the refiner unused).
    """

    SECTION = "model"

    use_sphere: bool = True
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
    t_align: str = "none"
    rgb_translation: str = "none"
    silhouette_raster: str = "points"
    mask_depth_band: float = 0.0
    chamfer_points: int = 1000
    loss_points: int = 500
    min_mask_px: int = 20
    max_train_instances: int = 0
    max_graph_instances: int = 0
    sampler: str = "poisson"
    hypotheses: int = 1
    hypothesis_nms_cells: float = 2.0
    hypothesis_inlier_m: float = 0.01
    hypothesis_free_space: float = 0.0
    hypothesis_colour: float = 0.0
    hypothesis_colour_tol: float = 0.1
    hypothesis_twins: bool = False
    hypothesis_visible: bool = False
    hypothesis_flips: int = 0
    hypothesis_fit_points: int = 0
    hypothesis_axis_turns: int = 0
    mask_shift: float = 0.0
    class_challenge: bool = False
    twin_check: bool = False
    crop_input: str = "features"
    zoom_size: int = 64
    zoom_widths: tuple[int, int, int] = (16, 48, 64)
    kp_anchor: bool = False
    base_spatial: bool = False
    base_centre: str = "regress"
    centre_field: bool = False
    graph_frame: str = "camera"
    crop_classify: bool = False
    class_seg_weight: float = 1.0
    mask_refiner: bool = False
    mask_refine_rounds: int = 2

    def __post_init__(self) -> None:
        k = self.key
        for name, allowed in (("regression", ("graph", "cnn")), ("target", ("keypoints", "parameter")),
                              ("sampler", SAMPLERS), ("crop_input", ("features", "image")),
                              ("graph_frame", ("camera", "coarse")), ("t_align", T_ALIGN),
                              ("rgb_translation", ("none", "silhouette")),
                              ("silhouette_raster", ("points", "mesh")),
                              ("base_centre", ("regress", "softargmax", "softargmax_detached"))):
            check.one_of(k(name), getattr(self, name), allowed)
        for name in ("use_sphere", "use_depth", "refine", "icp", "oracle_masks", "coarse_feature",
                     "kp_relative", "t_from_centre", "kp_anchor", "base_spatial", "centre_field", "crop_classify",
                     "hypothesis_twins", "hypothesis_visible", "twin_check", "class_challenge"):
            check.flag(k(name), getattr(self, name))
        check.at_least(k("crop_size"), self.crop_size, 4)
        check.at_least(k("hypotheses"), self.hypotheses, 1)
        for name in ("global_feature", "min_mask_px", "max_train_instances", "max_graph_instances", "hypothesis_flips",
                     "hypothesis_fit_points", "hypothesis_axis_turns", "mask_refine_rounds"):
            check.at_least(k(name), getattr(self, name), 0)
        for name in ("chamfer_points", "loss_points"):
            check.positive(k(name), getattr(self, name), integer=True)
        for name in ("kp_clamp", "hypothesis_nms_cells", "hypothesis_inlier_m", "hypothesis_colour_tol"):
            check.positive(k(name), getattr(self, name))
        for name in ("crop_margin", "mask_depth_band", "hypothesis_free_space", "hypothesis_colour",
                     "class_seg_weight", "mask_shift"):
            check.at_least(k(name), getattr(self, name), 0, integer=False)
        if isinstance(self.zoom_widths, list):
            self.zoom_widths = tuple(self.zoom_widths)
        if check.number(k("zoom_size"), self.zoom_size, integer=True) < 16 or self.zoom_size % 8:
            raise check.bad(k("zoom_size"), "must be a multiple of 8, >= 16 (pixels)", self.zoom_size)
        check.sizes(k("zoom_widths"), self.zoom_widths, 3)


@dataclass
class TrainConfig(Section):
    """Optimisation. lr/weight_decay for AdamW; batch_size: images per step and process;
    scheduler ``cosine`` | ``constant`` with ``warmup_steps`` linear warm-up (0: 5 % of the
    steps); grad_clip: max global grad norm (0 = off); val_every: validate every this many
    epochs (0 = only after the last); log_every: a metrics line every this many steps.
    max_steps: a step budget (0 = off): training ends after min(max_steps, epochs × steps per epoch) optimiser
    steps, the last epoch cut short, the LR schedule spanning that total (the ablation suites' budgets).
    seg_frames: with ``model.crop_input=image``, the segmentation CNN runs (and its loss is taken) on
    only the first this many frames of each batch (0 = all; ours, issue #13): the object stage reads
    every frame's objects from the images, so a large batch feeds many objects to the pose branches
    at the segmentation cost of a few frames (ignored with ``crop_input=features``).
    object_steps: before the epochs, this many steps train the object CNN, the rotation and baseline heads
    alone on cached zoom-in crops of the training instances (GT masks, rolled about their rays by
    ``±data.inplane_rot_deg``), ``max_train_instances`` a step (``engine/object_phase.py``; ours, issue
    #13; 0 = off; needs ``model.crop_input=image``). object_seg_frames: each of those steps also trains
    the segmentation on this many augmented frames (0 = it waits for the epochs). object_lr_scale: the
    epochs train the object phase's branches at ``lr ×`` this (1 = as the rest; ours, issue #13).
    object_phase_lr_scale: the object phase trains those branches at ``lr ×`` this, the segmentation
    at ``lr`` (1 = one rate; ours, issue #13, session 20).
    val_minutes: also validate when the training clock (wall minutes, validation excluded) first
    passes each of these marks, during the object phase too (ours, issue #13: a learning curve
    against time, e.g. ``5,15,30,60,120``; empty = by epochs only, ``val_every``)."""

    SECTION = "train"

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
    seg_frames: int = 0
    object_steps: int = 0
    object_seg_frames: int = 0
    object_lr_scale: float = 1.0
    object_phase_lr_scale: float = 1.0
    val_minutes: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        k = self.key
        check.at_least(k("epochs"), self.epochs, 1)
        check.positive(k("lr"), self.lr)
        check.at_least(k("weight_decay"), self.weight_decay, 0, integer=False)
        check.at_least(k("batch_size"), self.batch_size, 1)
        check.flag(k("amp"), self.amp)
        check.at_least(k("log_every"), self.log_every, 1)
        for name in ("seed", "val_every", "warmup_steps", "max_steps", "seg_frames", "object_steps",
                     "object_seg_frames"):
            check.at_least(k(name), getattr(self, name), 0)
        check.at_least(k("grad_clip"), self.grad_clip, 0, integer=False)
        check.one_of(k("scheduler"), self.scheduler, ("cosine", "constant"))
        check.positive(k("object_lr_scale"), self.object_lr_scale)
        check.positive(k("object_phase_lr_scale"), self.object_phase_lr_scale)
        for v in self.val_minutes:
            check.positive(k("val_minutes"), v)
        if list(self.val_minutes) != sorted(set(self.val_minutes)):
            raise check.bad(k("val_minutes"), "must be increasing", self.val_minutes)


@dataclass
class Config:
    """The whole tree. Build it with :func:`load_config` / :func:`profile_config`; ``Config()``
    is the paper's configuration (``profile_config("paper")``)."""

    profile: str = "paper"
    data: DataConfig = field(default_factory=DataConfig)
    seg: SegConfig = field(default_factory=SegConfig)
    sphere: SphereConfig = field(default_factory=SphereConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def __post_init__(self) -> None:
        check.one_of("profile", self.profile, PROFILES)
        if self.model.centre_field and self.model.crop_input != "image":
            raise check.bad("model.centre_field", "needs model.crop_input=image (the field votes over zoom-in "
                            "crops)", self.model.centre_field)
        if self.model.graph_frame == "coarse" and not self.model.kp_anchor:
            raise check.bad("model.graph_frame", "coarse needs model.kp_anchor=true (the frame is the anchor's)",
                            self.model.graph_frame)
        if self.train.object_steps and self.model.crop_input != "image":
            raise check.bad("train.object_steps", "needs model.crop_input=image (the object phase trains on "
                            "zoom-in crops)", self.train.object_steps)


#: the sections of :class:`Config`, in its order
SECTIONS: dict[str, type[Section]] = {"data": DataConfig, "seg": SegConfig, "sphere": SphereConfig,
                                      "graph": GraphConfig, "model": ModelConfig, "loss": LossConfig,
                                      "train": TrainConfig}


def profile_config(profile: str) -> Config:
    """The defaults of a profile (``mini`` | ``small`` | ``paper``; docs/network.md for the numbers).

    Raises:
        SphposeError: an unknown profile.
    """
    profile_fields(profile, "train")   # names the profile when it is unknown
    return Config(profile=profile, **{name: cls.for_profile(profile) for name, cls in SECTIONS.items()})


@dataclass
class MnistConfig(Section):
    """The rotated-MNIST experiment (paper Table "MNIST"); :meth:`for_profile` gives mini / small /
    paper, the defaults are the paper's.

    lmax: bandwidth L of the spherical model (< coeff_bandwidth: the DH quadrature is exact below
    the grid's bandwidth). sphere_epochs / flat_epochs: epochs of each model. n_train / n_test:
    digits used (0: all). batch: images per step. sphere_lr / flat_lr: Adam learning rates.
    s2_channels / so3_channels: widths of the S2 and SO(3) correlations. act_grid: SO(3) grid of the
    ReLU (0: 3 lmax); pool_grid: SO(3) grid of the max-pool (0: the ReLU's grid).
    coeff_bandwidth: DH b of the fine grid the coefficients are computed on. flat_bandwidth: the
    flat CNN sees the (2b x 2b) equirectangular grid (b ≥ 2: it pools twice by 2).
    sphere_norm: an equivariant batch norm (``SO3Norm``) after each spherical correlation;
    sphere_schedule: the spherical model's lr schedule, ``constant`` or ``onecycle`` (both ours,
    the mini/small profiles'; measured in docs/spherical.md).
    """

    SECTION = "mnist"

    profile: str = "paper"
    lmax: int = 8
    sphere_epochs: int = 15
    flat_epochs: int = 15
    n_train: int = 0  # 0: all
    n_test: int = 0
    batch: int = 32
    sphere_lr: float = 3e-3
    flat_lr: float = 1e-3
    s2_channels: int = 16
    so3_channels: int = 32
    act_grid: int = 0  # SO(3) grid of the ReLU (0: 3 lmax)
    pool_grid: int = 0  # SO(3) grid of the max-pool (0: the ReLU's grid)
    coeff_bandwidth: int = 32  # DH b of the fine grid the coefficients are computed on
    flat_bandwidth: int = 16  # the flat CNN sees the (2b x 2b) equirectangular grid
    sphere_norm: bool = False  # SO3Norm after each correlation (ours; the paper names none)
    sphere_schedule: str = "constant"  # constant | onecycle (warm-up, cosine to ~0; ours)
    seed: int = 0

    def __post_init__(self) -> None:
        k = self.key
        check.one_of(k("profile"), self.profile, PROFILES)
        check.one_of(k("sphere_schedule"), self.sphere_schedule, ("constant", "onecycle"))
        check.at_least(k("lmax"), self.lmax, 1)
        for name in ("sphere_epochs", "flat_epochs", "batch", "s2_channels", "so3_channels", "coeff_bandwidth"):
            check.at_least(k(name), getattr(self, name), 1)
        for name in ("n_train", "n_test", "act_grid", "pool_grid", "seed"):
            check.at_least(k(name), getattr(self, name), 0)
        check.positive(k("sphere_lr"), self.sphere_lr)
        check.positive(k("flat_lr"), self.flat_lr)
        check.at_least(k("flat_bandwidth"), self.flat_bandwidth, 2)
        if self.lmax >= self.coeff_bandwidth:
            raise check.bad(k("lmax"), f"must be < mnist.coeff_bandwidth ({self.coeff_bandwidth})", self.lmax)

    @classmethod
    def for_profile(cls, profile: str, **fields) -> "MnistConfig":
        """The experiment of ``profile`` with ``fields`` on top (None values are ignored: unset
        command-line options)."""
        given = {k: v for k, v in fields.items() if v is not None}
        return cls(**{**profile_fields(profile, cls.SECTION), "profile": profile, **given})
