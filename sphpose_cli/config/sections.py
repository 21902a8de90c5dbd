"""The stage sections of the config tree: data, seg (CNN), sphere (rotation head), graph (loss: ``loss_config.py``).

Each is a dataclass whose defaults are the paper's values (ours where the paper gives none,
marked so); ``for_profile(profile, **fields)`` applies the profile table
(:mod:`sphpose_cli.config.profiles`) and ``__post_init__`` checks every value
(:mod:`sphpose_cli.config.checks`), raising :class:`SphposeError` that names the dotted key.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sphpose_cli.config import checks as check
from sphpose_cli.config.profiles import profile_fields

#: G, samples per Euler angle of the SO(3) output grid (G^3 rotations): the paper's ablation values.
SPHERE_GRIDS = (10, 20, 60, 120)
SPHERE_ACTS = ("relu", "softplus", "square", "identity")
MATCHINGS = ("bipartite", "closest")
SAMPLERS = ("poisson", "stratified")
#: ``model.t_align``'s values (docs: :class:`~sphpose_cli.config.tree.ModelConfig`)
T_ALIGN = ("none", "centroid", "ray", "surface", "ray_surface")


class Section:
    """Base of the section dataclasses: ``SECTION`` is the name in the tree (``train`` ...)."""

    SECTION = ""

    @classmethod
    def for_profile(cls, profile: str, **fields):
        """The section of ``profile`` (``mini`` | ``small`` | ``paper``) with ``fields`` on top."""
        return cls(**{**profile_fields(profile, cls.SECTION), **fields})

    def key(self, name: str) -> str:
        """The dotted key of field ``name``: ``train.lr``."""
        return f"{self.SECTION}.{name}"


@dataclass
class DataConfig(Section):
    """Data loading and augmentation.

    image_size: (W, H) pixels; derived from the dataset (``DatasetMeta.image_size``), None until
        known. color_jitter: brightness/contrast/saturation jitter amplitude in [0, 1) (0 = off).
    depth_noise_m: std of Gaussian depth noise, metres. inplane_rot_deg: training frames are
        seen by the camera rolled about its optical axis by an angle uniform in ± this many
        degrees (exact: ``data/inplane.py``; ours, issue #13; 0 = off). crop_shift / crop_scale: in
        training, each object's zoom-in crop box moves by up to this fraction of its side along each
        axis / its side changes by up to this fraction (GDR-Net's dynamic zoom-in, which uses 0.25 /
        0.25; ``model.crops.jitter_boxes``; 0 = off, the paper's). workers: DataLoader worker processes
        (0 = the main process). min_visib_fract / min_visib_px: instances below either are dropped
        from ``instances`` (kept in ``label``).
    """

    SECTION = "data"

    image_size: tuple[int, int] | None = None
    color_jitter: float = 0.2
    depth_noise_m: float = 0.002
    inplane_rot_deg: float = 0.0
    crop_shift: float = 0.0
    crop_scale: float = 0.0
    workers: int = 2
    min_visib_fract: float = 0.1
    min_visib_px: int = 20

    @property
    def jitters_crops(self) -> bool:
        """Whether training moves or resizes the crops' boxes (``crop_shift`` or ``crop_scale`` > 0)."""
        return self.crop_shift > 0 or self.crop_scale > 0

    def __post_init__(self) -> None:
        if self.image_size is not None:
            check.sizes(self.key("image_size"), self.image_size, 2)
        check.fraction(self.key("color_jitter"), self.color_jitter, open_top=True)
        check.at_least(self.key("depth_noise_m"), self.depth_noise_m, 0, integer=False)
        check.at_least(self.key("inplane_rot_deg"), self.inplane_rot_deg, 0, integer=False)
        if self.inplane_rot_deg > 180:
            raise check.bad(self.key("inplane_rot_deg"), "must be <= 180 (degrees)", self.inplane_rot_deg)
        check.fraction(self.key("crop_shift"), self.crop_shift, open_top=True)
        check.fraction(self.key("crop_scale"), self.crop_scale, open_top=True)
        check.at_least(self.key("workers"), self.workers, 0)
        check.fraction(self.key("min_visib_fract"), self.min_visib_fract)
        check.at_least(self.key("min_visib_px"), self.min_visib_px, 0)


@dataclass
class SegConfig(Section):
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
    in_depth: the encoder also reads the depth image (ours, issue #13; off = the paper's RGB
    network): two more input channels, depth relative to the image's median valid depth in
    units of 0.1 m clipped to ±3, and its validity (``segmentation.depth_channels``). Ignored
    with ``model.use_depth=false``.
    centre_offsets: a third 1×1 head (ours, issue #13): every pixel's 2D offset to the projected
        centre of its object, in image widths (Panoptic-DeepLab's / PVN3D's centre votes in the
        image), trained with an L1 loss on the objects' pixels (``loss.w_offset``).
    merge_centre: inference, with ``centre_offsets``: candidate components (``model/masks.py``)
        whose voted centres lie within this fraction of the larger one's box side are one object
        (a mask the segmentation split between classes made whole again); 0 = off.
    """

    SECTION = "seg"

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
    in_depth: bool = False
    centre_offsets: bool = False
    merge_centre: float = 0.0

    def __post_init__(self) -> None:
        check.one_of(self.key("backbone"), self.backbone, ("resnet18",))
        check.sizes(self.key("widths"), self.widths, 4)
        check.flag(self.key("dilated"), self.dilated)
        check.positive(self.key("psp_channels"), self.psp_channels, integer=True)
        check.sizes(self.key("psp_bins"), self.psp_bins)
        check.sizes(self.key("up_channels"), self.up_channels, 3)
        check.positive(self.key("feat_channels"), self.feat_channels, integer=True)
        check.sizes(self.key("taps"), self.taps)
        for s in self.taps:
            check.one_of(self.key("taps"), s, (8, 4, 2, 1))
        check.flag(self.key("skip"), self.skip)
        check.fraction(self.key("dropout"), self.dropout, open_top=True)
        check.one_of(self.key("head_stride"), self.head_stride, (1, 2))
        check.flag(self.key("in_depth"), self.in_depth)
        check.flag(self.key("centre_offsets"), self.centre_offsets)
        check.at_least(self.key("merge_centre"), self.merge_centre, 0, integer=False)
        if self.merge_centre > 0 and not self.centre_offsets:
            raise check.bad(self.key("merge_centre"), "needs seg.centre_offsets=true (the votes it joins by)",
                            self.merge_centre)


@dataclass
class SphereConfig(Section):
    """The rotation head: hemisphere projection, one S2 + four SO(3) correlations, grid readout.

    Paper values: ``grid = 20`` (G20, its default), one S2 and four SO(3) layers. The paper
    gives no bandwidth or channel counts; ``lmax`` and channels follow the CPU timings of
    ``docs/spherical.md`` (L = 6: ~0.2 s fwd+bwd at batch 8 on 2 cores; L = 10 is 20x slower).

    Attributes:
        head: "sphere" (correlation on the SO(3) grid, CE loss) or "mlp" (6D regression; the
            ablation's "MLP" column).
        grid: G, samples per Euler angle; G^3 output rotations (10, 20, 60, 120).
        readout_grid: at inference, the coarse rotation is the argmax of the same band-limited
            output on this finer grid (ours; 0 = ``grid``, the paper's); training, the loss, the
            hypotheses' cells keep ``grid``.
        readout_mean_deg: at inference, the coarse rotation is the probability-weighted chordal
            mean of the output grid's cells within this angle (degrees) of the argmax cell (ours:
            a sub-cell estimate; 0 = the argmax cell, the paper's).
        lmax: bandwidth L of every spherical layer.
        proj_channels: channels after the 1x1 conv, projected onto the hemisphere.
        proj_bandwidth: Driscoll-Healy bandwidth b of the hemisphere grid (2b x 2b sphere grid,
            b x 2b on the hemisphere); finer than lmax to avoid aliasing (b >= lmax + 1).
        proj_radius: radius of the hemisphere's disc in crop-normalised coordinates (1 = the
            disc inscribed in the crop).
        s2_channels: output channels of the S2 correlation.
        so3_channels: output channels of the four SO(3) correlations (last is 1: the logits).
        act: grid nonlinearity ("relu", "softplus", "square", "identity").
        act_grid: SO(3) grid size per Euler angle for the nonlinearity (0: 4 * lmax).
        act_grid_beta: the nonlinearity's grid size in beta alone (ours; 0 = ``act_grid``, the
            paper's cube). The grid's error is set by alpha and gamma: at L = 4 the ReLU's output
            on a 16 x 10 x 16 grid is 1.65 % from a 40^3 one's (16^3: 1.44 %, 10^3: 10.4 %), at
            62 % of the cells and of the two GEMMs' cost (docs/network.md, session 22). At least
            2 lmax + 2 (the exact linear round trip).
        norm: an equivariant :class:`~sphpose_cli.model.sphere.layers.SO3Norm` after the S2 and
            every hidden SO(3) correlation (ours, issue #13: the rotated-MNIST finding; off = the
            paper's stack).
        mlp_hidden: hidden width of the MLP head.
        max_dense_logits: above B * G^3 elements, logits are never materialised at once
            (loss and argmax stream over beta chunks).
    """

    SECTION = "sphere"

    head: str = "sphere"
    grid: int = 20
    readout_grid: int = 0
    readout_mean_deg: float = 0.0
    lmax: int = 10
    proj_channels: int = 32
    proj_bandwidth: int = 24
    proj_radius: float = 1.0
    s2_channels: int = 32
    so3_channels: tuple[int, ...] = field(default=(32, 32, 32, 1))
    act: str = "relu"
    act_grid: int = 0
    act_grid_beta: int = 0
    norm: bool = False
    mlp_hidden: int = 256
    max_dense_logits: int = 1 << 24

    def __post_init__(self) -> None:
        if isinstance(self.so3_channels, list):
            self.so3_channels = tuple(self.so3_channels)
        check.one_of(self.key("head"), self.head, ("sphere", "mlp"))
        check.one_of(self.key("grid"), self.grid, SPHERE_GRIDS)
        if self.readout_grid:
            check.one_of(self.key("readout_grid"), self.readout_grid, SPHERE_GRIDS)
        check.at_least(self.key("readout_mean_deg"), self.readout_mean_deg, 0, integer=False)
        check.at_least(self.key("lmax"), self.lmax, 1)
        check.positive(self.key("proj_channels"), self.proj_channels, integer=True)
        check.at_least(self.key("proj_bandwidth"), self.proj_bandwidth, self.lmax + 1)
        check.positive(self.key("proj_radius"), self.proj_radius)
        check.positive(self.key("s2_channels"), self.s2_channels, integer=True)
        check.sizes(self.key("so3_channels"), self.so3_channels)
        if self.so3_channels[-1] != 1:
            raise check.bad(self.key("so3_channels"), "must end with 1 (the logit channel)", self.so3_channels)
        check.one_of(self.key("act"), self.act, SPHERE_ACTS)
        check.at_least(self.key("act_grid"), self.act_grid, 0)
        if self.act_grid_beta:
            check.at_least(self.key("act_grid_beta"), self.act_grid_beta, 2 * self.lmax + 2)
        check.flag(self.key("norm"), self.norm)
        check.positive(self.key("mlp_hidden"), self.mlp_hidden, integer=True)
        check.positive(self.key("max_dense_logits"), self.max_dense_logits, integer=True)

    @property
    def act_grid_size(self) -> int:
        """Grid size per Euler angle of the nonlinearity (>= 2 lmax + 2)."""
        return self.act_grid if self.act_grid else max(4 * self.lmax, 2 * self.lmax + 2)

    @property
    def act_grid_beta_size(self) -> int:
        """The nonlinearity's grid size in beta (``act_grid_beta`` or :attr:`act_grid_size`)."""
        return self.act_grid_beta or self.act_grid_size


@dataclass(frozen=True)
class GraphConfig(Section):
    """Graph-branch hyper-parameters (paper §3.2–3.6, Table "GCN structure").

    Sizes:
        grid_size: the static regular grid is ``grid_size × grid_size`` vertices (paper: 20).
        num_samples: Poisson-disc samples per object mask (fixed count; ours: 2×#vertices, the
            paper does not say). Must be ≥ grid_size² for a one-to-one assignment.
        poisson_candidates: Bridson candidates per active point (scipy's ``ncandidates``).
        top_n: each vertex is connected to its ``top_n`` closest samples (paper: "top N", value
            not given; ours).
        matching: ``"bipartite"`` (Hungarian, unique assignment, the paper's) or ``"closest"``
            (nearest sample, duplicates allowed; the ablation's alternative).
    GCN (Table "GCN structure": 515 → 192, 192 @400 → unpool → 192, 192 @3,652 → unpool → 3):
        hidden_dim: width of every hidden GCN layer (paper: 192).
        layers_per_group: GCN layers in each of the 3 groups separated by the 2 unpoolings; the
            last group's last layer is the linear output layer (paper: (2, 2, 1)).
        num_unpool: number of unpooling stages (paper: 2).
        aggregation: neighbour aggregation of ``A H W1``: ``"mean"`` (row-normalised adjacency,
            ours: keeps magnitudes independent of vertex degree) or ``"sum"`` (the paper's Σ).
    Keypoints, voting and fitting:
        num_keypoints: farthest-point-sampled keypoints (paper / PVN3D: 8); the bbox centre is
            appended, so K+1 = 9 are voted.
        vote_bandwidth_m: MeanShift Gaussian bandwidth, metres (PVN3D eval: 0.08; FFB6D: 0.04).
        vote_cap: at most this many votes per keypoint (MeanShift is quadratic; a seeded
            random subset beyond it).
        vote_seeds: MeanShift starting points per keypoint (a subset of the capped votes).
        vote_max_iter: MeanShift iterations cap (PVN3D: 300); stops at bandwidth·1e-3 shift.
        fit_inlier_m: keypoint residual below which a keypoint is an inlier of the rigid fit.
        pnp_reproj_px: RANSAC reprojection threshold of the no-depth PnP fit, pixels.
        pnp_max_depth_ratio: a no-depth PnP translation whose z is off the voted centre's by
            more than this factor (≥ 1) is replaced by the 3D-vote fit (``fitting.fit_pose_rgb``).
        icp_max_corr_m, icp_max_iter: ICP correspondence distance (metres) and iterations (ICP
            itself is switched by ``model.icp``).
        icp_start_corr_m: ICP's first correspondence distance, metres; above
            ``icp_max_corr_m`` it shrinks from this to that over the first half of the iterations
            (``fitting.icp_radii``); 0 = one fixed distance.
        icp_visible: ICP matches the depth only to the model points facing the camera
            (re-selected under the current pose; ``poses.icp_to_depth``; needs model normals).
    Misc:
        mean_depth_m: plane depth used without a depth map (the dataset's mean object depth,
            metres; the dataset manifest overrides it).
        eval_seed: base seed of the evaluation-time sampling.
    """

    SECTION = "graph"

    grid_size: int = 20
    num_samples: int = 800
    poisson_candidates: int = 15
    top_n: int = 8
    matching: str = "bipartite"
    hidden_dim: int = 192
    layers_per_group: tuple[int, int, int] = (2, 2, 1)
    num_unpool: int = 2
    aggregation: str = "mean"
    num_keypoints: int = 8
    vote_bandwidth_m: float = 0.04
    vote_cap: int = 1000
    vote_seeds: int = 128
    vote_max_iter: int = 300
    fit_inlier_m: float = 0.02
    pnp_reproj_px: float = 4.0
    pnp_max_depth_ratio: float = 2.0
    icp_max_corr_m: float = 0.02
    icp_max_iter: int = 50
    icp_start_corr_m: float = 0.0
    icp_visible: bool = False
    mean_depth_m: float = 0.8
    eval_seed: int = 0

    def __post_init__(self) -> None:
        k = self.key
        check.at_least(k("grid_size"), self.grid_size, 2)
        if check.number(k("num_samples"), self.num_samples, integer=True) < self.num_vertices:
            raise check.bad(k("num_samples"), f"must be >= grid_size² = {self.num_vertices} (a one-to-one "
                            "vertex-sample assignment)", self.num_samples)
        check.positive(k("poisson_candidates"), self.poisson_candidates, integer=True)
        check.positive(k("top_n"), self.top_n, integer=True)
        check.one_of(k("matching"), self.matching, MATCHINGS)
        check.positive(k("hidden_dim"), self.hidden_dim, integer=True)
        check.at_least(k("num_unpool"), self.num_unpool, 0)
        check.sizes(k("layers_per_group"), self.layers_per_group, self.num_unpool + 1)
        check.one_of(k("aggregation"), self.aggregation, ("mean", "sum"))
        check.at_least(k("num_keypoints"), self.num_keypoints, 3)
        check.positive(k("vote_bandwidth_m"), self.vote_bandwidth_m)
        for name in ("vote_cap", "vote_seeds", "vote_max_iter", "icp_max_iter"):
            check.positive(k(name), getattr(self, name), integer=True)
        for name in ("fit_inlier_m", "pnp_reproj_px", "icp_max_corr_m", "mean_depth_m"):
            check.positive(k(name), getattr(self, name))
        check.at_least(k("pnp_max_depth_ratio"), self.pnp_max_depth_ratio, 1, integer=False)
        check.at_least(k("icp_start_corr_m"), self.icp_start_corr_m, 0, integer=False)
        check.at_least(k("eval_seed"), self.eval_seed, 0)

    @property
    def num_vertices(self) -> int:
        """Vertices of the initial grid, ``grid_size²``."""
        return self.grid_size * self.grid_size

    @property
    def num_voted(self) -> int:
        """Keypoints voted per object: the FPS keypoints plus the centre, K + 1."""
        return self.num_keypoints + 1
