"""The one profile table: what ``mini`` and ``small`` change from the paper's defaults.

Every section dataclass defaults to the paper's configuration (``paper`` changes nothing);
``PROFILE_TABLE[profile][section]`` lists the fields a CPU profile sets instead. Sections:
the pose network's (data, seg, sphere, graph, model, loss, train) and the rotated-MNIST
experiment's (mnist). The synthetic dataset's render profiles describe data and stay with the
renderer (``data/synthetic/profiles.py``). docs/network.md ("Profiles") gives the reasons.
"""

from __future__ import annotations

from sphpose_cli.errors import SphposeError

PROFILES = ("mini", "small", "paper")

# The encoder/decoder of both CPU profiles: thin ResNet-18 widths, a 3-bin pyramid, thin
# upsampling stages and three taps (strides 4, 2, 1).
_CPU_SEG = dict(widths=(16, 32, 64, 96), psp_channels=96, psp_bins=(1, 2, 4), up_channels=(48, 24, 16),
                feat_channels=32, taps=(4, 2, 1))

# The CPU profiles' training recipe (issue #13; docs/network.md, "What our own choices bought"):
# the per-object stage reads zoom-in crops (64², 48² at mini) of RGB + mask + depth through its own CNN
# (model.crop_input) and its keypoints are anchored on the coarse pose (model.kp_anchor); frames
# are rolled about the optical axis (data.inplane_rot_deg); SO3Norm in the spherical head;
# canonical members of symmetric objects' orbits as targets; the crops' boxes moved / resized by up to 5 % in
# training (data.crop_shift / crop_scale; mini since session 16, small since 24); the coarse rotation read out
# as the probability-weighted mean of the cells within 70° of the argmax (sphere.readout_mean_deg; session 18:
# +0.5 ALL ADD-S on three mini trainings; small since 24); 64 objects a step, the graph on 8
# of them; and an object phase on cached GT crops before the epochs (train.object_steps). The
# segmentation reads depth too and adds a Dice term (seg.in_depth, loss.seg_dice); the baseline
# head reads a position-aware map and has a translation loss of its own (model.base_spatial,
# loss.w_trans). When verified (``--set model.hypotheses=K``), a pose's geometric twins are
# candidates too and colour picks among them (model.hypothesis_twins, model.hypothesis_colour). ICP
# (model.icp, and the verification's) matches the depth to the model's camera-facing points, its
# correspondence distance shrinking from 5 to 2 cm (graph.icp_visible, graph.icp_start_corr_m), after the
# pose's translation is re-centred on the depth along the viewing ray (model.t_align; session 11); without
# ICP the translation is fitted to the depth, the rotation held (t_align=surface; session 14).
_RECIPE = dict(data=dict(inplane_rot_deg=180.0, crop_shift=0.05, crop_scale=0.05),
               sphere=dict(norm=True, readout_mean_deg=70.0), seg=dict(in_depth=True),
               graph=dict(icp_visible=True, icp_start_corr_m=0.05),
               model=dict(crop_input="image", kp_anchor=True, max_train_instances=64, max_graph_instances=8,
                          base_spatial=True, hypothesis_twins=True, hypothesis_colour=1.0, t_align="surface"),
               loss=dict(sym_target="canonical", w_sph=1.0, seg_dice=1.0, w_trans=1.0), train=dict(batch_size=16))


def _with_recipe(table: dict) -> dict:
    return {sect: {**_RECIPE.get(sect, {}), **fields} for sect, fields in {**_RECIPE, **table}.items()}


PROFILE_TABLE: dict[str, dict[str, dict]] = {
    # mini: tuned for `make demo` on 2 CPU cores (docs/network.md, "Profiles"): thin full- and
    # half-resolution decoder stages (they dominated the step time), a global object descriptor,
    # lr 4e-3, the recipe on 48² zoom-in crops with 1,500 object steps (each with 4 segmentation frames;
    # session 9; 1,000 on 64² crops before session 22's cheaper steps, 1,200 before session 23's smaller
    # crops, the same minutes), then 7 epochs of 24 steps.
    "mini": _with_recipe({
        "data": dict(workers=1),
        "seg": dict(_CPU_SEG, dropout=0.0),
        # L = 4 (tests, ablations)
        # the nonlinearity on a 16 × 10 × 16
        # grid, 2 L + 2 betas (session 22: as accurate as 16³ at 62 % of its cost)
        "sphere": dict(lmax=4, proj_channels=16, proj_bandwidth=8, s2_channels=8, so3_channels=(8, 8, 8, 1),
                       mlp_hidden=64, act_grid_beta=10),
        # 10×10 grid (100 → 361 → 1,369 vertices), width 32, one layer per group
        "graph": dict(grid_size=10, num_samples=200, hidden_dim=32, layers_per_group=(1, 1, 1), vote_cap=300,
                      vote_seeds=48),
        # the object CNN also names the object of each segmentation component (issue #13, session 9)
        # verified (--set model.hypotheses=K): the 3 best candidates' half turns are candidates too,
        # and a pose that would hide depth seen behind it is marked down (session 13)
        # without depth (model.use_depth=false) the translation is refitted to the mask; verified, the
        # candidates are fitted on 300 depth points, the chosen one on all (session 17)
        # 48² zoom-in crops: the objects span ~20-50 pixels of the 160 x 120 frames, so 64² only
        # upsampled them (session 23: the time spent on 1,500 object steps, ALL ADD-S / ADD(-S) over 784
        # instances up on three seeds, 79.1 / 63.5 -> 80.4 / 66.1 on average)
        "model": dict(zoom_size=48, crop_size=16, chamfer_points=200, loss_points=200, sampler="stratified",
                      global_feature=32, mask_depth_band=1.0, crop_classify=True, hypothesis_flips=3,
                      hypothesis_free_space=1.0, rgb_translation="silhouette", hypothesis_fit_points=300),
        "train": dict(epochs=7, lr=4e-3, warmup_steps=20, val_every=7, object_steps=1500, object_seg_frames=4),
        # L = 6 with SO3Norm and a one-cycle schedule (issue #13: 0.45 -> 0.9 NR/R at L = 4 without)
        "mnist": dict(lmax=6, sphere_epochs=30, flat_epochs=5, n_train=500, n_test=200, s2_channels=8,
                      so3_channels=16, sphere_lr=1e-2, sphere_norm=True, sphere_schedule="onecycle"),
    }),
    # small: the recipe sized to 2 h on 2 CPU cores on datasets/synthetic-small (issue #13; session
    # 26: ~1.2 s an object step with 4 segmentation frames (session 25), 2.0-2.25 s an epoch step with
    # the segmentation on 8 of its 16 frames): 3,000 object steps (~60 min), then 9 epochs of 186
    # steps (~60 min), lr 4e-3 as mini (session 24: 2,000 object steps with 8 segmentation frames and
    # 13 epochs, 148 training minutes); validated
    # at 5, 15, 30, 60, 90 and 120 training minutes and at the end; the object CNN names each mask's
    # object as at mini (model.crop_classify; session 12). Measured: README, "The small profile";
    # results/small/.
    "small": _with_recipe({
        # heads at 1/2 resolution (SegConfig.head_stride)
        "seg": dict(_CPU_SEG, dropout=0.1, head_stride=2),
        # L = 6
        "sphere": dict(lmax=6, proj_channels=16, proj_bandwidth=16, s2_channels=12, so3_channels=(12, 12, 12, 1),
                       act_grid=14),
        # 14×14 grid (196 → 729 → 2,809 vertices), width 64
        "graph": dict(grid_size=14, num_samples=400, hidden_dim=64, vote_cap=500, vote_seeds=64),
        "model": dict(crop_size=24, chamfer_points=500, loss_points=300, sampler="stratified",
                      global_feature=32, mask_depth_band=1.0, crop_classify=True),
        "train": dict(epochs=9, lr=4e-3, object_steps=3000, object_seg_frames=4, seg_frames=8, val_every=0,
                      val_minutes=(5.0, 15.0, 30.0, 60.0, 90.0, 120.0)),
        "mnist": dict(lmax=6, sphere_epochs=20, flat_epochs=10, sphere_lr=1e-2, sphere_norm=True,
                      sphere_schedule="onecycle"),
    }),
    # paper: L = 10, 20×20 grid (400 → 1,521 → 5,929 vertices), width 192 (Table "GCN structure")
    "paper": {},
}


def profile_fields(profile: str, section: str) -> dict:
    """The fields ``profile`` sets in ``section`` (a copy; {} for the paper's defaults).

    Raises:
        SphposeError: an unknown profile.
    """
    if profile not in PROFILE_TABLE:
        raise SphposeError(f"unknown profile {profile!r}; expected one of {', '.join(PROFILES)}")
    return dict(PROFILE_TABLE[profile].get(section, {}))
