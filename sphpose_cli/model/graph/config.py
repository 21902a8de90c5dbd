"""Configuration of the graph branch (paper §3.2–3.6, Table "GCN structure").

Defaults are the paper's values where the paper gives one; the others are ours and marked so.
``GraphConfig.for_profile("mini" | "small" | "paper")`` scales the sizes down for CPU runs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from sphpose_cli.errors import SphposeError

MATCHINGS = ("bipartite", "closest")
PROFILES = ("mini", "small", "paper")


@dataclass(frozen=True)
class GraphConfig:
    """Graph-branch hyper-parameters.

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
        param_head: also build the pooled direct 6D-parameter head (ablation "parameter" rows).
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
            more than this factor is replaced by the 3D-vote fit (``fitting.fit_pose_rgb``).
        use_icp: refine with ICP against the depth points (paper: off).
        icp_max_corr_m, icp_max_iter: ICP correspondence distance (metres) and iterations.
    Misc:
        mean_depth_m: plane depth used without a depth map (the dataset's mean object depth,
            metres; the dataset manifest overrides it).
        eval_seed: base seed of the evaluation-time sampling.
    """

    grid_size: int = 20
    num_samples: int = 800
    poisson_candidates: int = 15
    top_n: int = 8
    matching: str = "bipartite"
    hidden_dim: int = 192
    layers_per_group: tuple[int, int, int] = (2, 2, 1)
    num_unpool: int = 2
    aggregation: str = "mean"
    param_head: bool = True
    num_keypoints: int = 8
    vote_bandwidth_m: float = 0.04
    vote_cap: int = 1000
    vote_seeds: int = 128
    vote_max_iter: int = 300
    fit_inlier_m: float = 0.02
    pnp_reproj_px: float = 4.0
    pnp_max_depth_ratio: float = 2.0
    use_icp: bool = False
    icp_max_corr_m: float = 0.02
    icp_max_iter: int = 50
    mean_depth_m: float = 0.8
    eval_seed: int = 0

    def __post_init__(self) -> None:
        if self.matching not in MATCHINGS:
            raise SphposeError(f"graph.matching must be one of {MATCHINGS}, got {self.matching!r}")
        if self.aggregation not in ("mean", "sum"):
            raise SphposeError(f"graph.aggregation must be 'mean' or 'sum', got {self.aggregation!r}")
        if self.grid_size < 2:
            raise SphposeError(f"graph.grid_size must be ≥ 2, got {self.grid_size}")
        if len(self.layers_per_group) != self.num_unpool + 1 or min(self.layers_per_group) < 1:
            raise SphposeError("graph.layers_per_group needs num_unpool + 1 entries, each ≥ 1, got "
                               f"{self.layers_per_group} for num_unpool={self.num_unpool}")
        if self.num_samples < self.num_vertices:
            raise SphposeError(f"graph.num_samples ({self.num_samples}) must be ≥ grid_size² "
                               f"({self.num_vertices}) for a one-to-one assignment")
        if self.top_n < 1 or self.num_keypoints < 3:
            raise SphposeError("graph.top_n must be ≥ 1 and graph.num_keypoints ≥ 3")

    @property
    def num_vertices(self) -> int:
        """Vertices of the initial grid, ``grid_size²``."""
        return self.grid_size * self.grid_size

    @property
    def num_voted(self) -> int:
        """Keypoints voted per object: the FPS keypoints plus the centre, K + 1."""
        return self.num_keypoints + 1

    @classmethod
    def for_profile(cls, profile: str, **overrides) -> "GraphConfig":
        """The config of a named profile, with field overrides.

        mini: 10×10 grid (100 → 361 → 1,369 vertices), width 32, one layer per group.
        small: 14×14 grid (196 → 729 → 2,809 vertices), width 64.
        paper: 20×20 grid (400 → 1,521 → 5,929 vertices), width 192 (Table "GCN structure").
        """
        if profile not in PROFILES:
            raise SphposeError(f"unknown profile {profile!r}; expected one of {PROFILES}")
        base = cls()
        if profile == "mini":
            base = replace(base, grid_size=10, num_samples=200, hidden_dim=32,
                           layers_per_group=(1, 1, 1), vote_cap=300, vote_seeds=48)
        elif profile == "small":
            base = replace(base, grid_size=14, num_samples=400, hidden_dim=64, vote_cap=500,
                           vote_seeds=64)
        return replace(base, **overrides)
