"""The profile table resolves to the same values as before the refactor of issue #12; the config
package imports nothing of the model."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from sphpose_cli.config import (LEGACY_KEYS, PROFILES, MnistConfig, config_from_dict, config_hash, config_to_dict,
                                load_config, profile_config)
from sphpose_cli.config.load import SINCE_KEYS

#: config_to_dict(load_config(p)) and the MNIST experiment's configs at commit 0db6388
GOLDEN = json.loads((Path(__file__).parent / "config_profiles_0db6388.json").read_text())
#: config_hash of each profile today: ablation caches and run keys depend on it. The values before
#: the refactor (GOLDEN["config_hash"]) differ because LEGACY_KEYS are no longer in the tree and
#: NEW_FIELDS are (before NEW_FIELDS: mini 67d437c747dd, small fc820932a9b7, paper 32ae991e27c6),
#: and the CPU profiles carry issue #13's recipe (PROFILE_CHANGES). Before the RGB-D segmentation,
#: Dice, translation-loss and position-aware baseline fields: mini 9a29529c11a1, small ff7373bab024,
#: paper 841f9b5779c3. Before the centre field, free-space and clock-validation fields and the small
#: profile's 95-minute sizing (session 6): mini 756774e7bc77, small 39f61cf70a29, paper 66b6ba767d2e.
#: Before model.graph_frame (session 8): mini ac03599d8761, small 02ddb44dd58f, paper 01968b221f10.
#: Before the class head and the mini profile's 1,000 object steps with 4 segmentation frames
#: (session 9): mini 4613c87cf293, small bce98c460843, paper 8cdf83455f67.
#: Before colour and twins in the verification (session 10): mini 5d401b6badc5, small 773474e21b30,
#: paper 01ac4da2cd22; before model.base_centre: mini 9e84e873bda5, small 885673c1f48d, paper 7243711d010a.
#: Before the small profile's class head (session 12): small 21c51ed63005. Before the verification's
#: half-turned candidates (model.hypothesis_flips) and the mini profile's free-space weight (session 13):
#: mini d28e03def67e, small d26e5f12e4ba, paper ba775b7a59c6. Before t_align=surface (session 14): mini
#: 505e8b049414, small f04bd4dc4f02. Before train.object_lr_scale (session 15): mini 4267255a5bae, small
#: be96fb6fd22d, paper d5d1bc0c3fd8. Before data.crop_shift / crop_scale (session 16): mini 08c2e19f6237,
#: small 62be7845cf00, paper 24b9eb0ea840; before the mini profile's 5 % crop jitter: mini 38f3dfd29c71.
#: Before model.rgb_translation and model.hypothesis_fit_points (session 17): mini 6fb4299264b2, small
#: f044fcbb7dce, paper 3efb088df36e. Before sphere.readout_mean_deg (session 18): mini 6ae07c3d2eaa, small
#: 00ca6fd07c4f, paper 7d317fcac312. Before train.object_phase_lr_scale (session 20): mini c6b844128e5e,
#: small 9bd0794afa73, paper 379e9339b785. Before sphere.act_grid_beta (session 22): mini 1aa26562b43c,
#: small 11578d9a28e4, paper 3e510a7d4949. Before the mini profile's 48² zoom-in crops and 1,500
#: object steps (session 23): mini 75c7d7b5168d. Before the small profile's crop jitter and readout
#: (session 24): small 272f7326d25b. Before the small profile's 2-hour sizing (3,000 object steps with 4
#: segmentation frames, 9 epochs, a 120-minute mark; session 26): small 603bf9c29394. Before the
#: segmentation's centre votes (seg.centre_offsets, seg.merge_centre, loss.w_offset; session 26): mini
#: 3218c292478a, small 2bc21f31ae47, paper 93f995657d8a. Before model.twin_check (session 27): mini dec775de284a,
#: small be9e8ce5cc7b, paper 7ce26b7a3e0a. Before model.hypothesis_axis_turns, model.mask_shift and
#: model.class_challenge (session 28): mini d72b878b1e54, small b0190526f309, paper 8616ba5a497a. Before
#: loss.mask_from_seg (session 30): mini a8796be2c7f2, small 67709e1b7ce8, paper ecab657466d0. Before
#: model.silhouette_raster (session 31): mini 9e783a749675, small d0e36e5136aa, paper ac191e3e795a. Before
#: loss.seg_topk (session 33): mini 1614676caa28, small 30db677d0895, paper f70445ebbd63.
HASHES = {"mini": "b7722c207769", "small": "4d02f55dd992", "paper": "57d13ad1d201"}
#: config_hash of the golden (old) resolved configs read today: the fields added since take their
#: defaults (before issue #13's recipe fields: mini b6bb765e4d25, small fa59334e5506, paper d8eb618b2ecc;
#: before its segmentation / translation fields: mini b3191d20d8c4, small d23743136127, paper 841f9b5779c3;
#: before session 6's fields: mini a4cd3898f1ed, small 7f5fda4fd1a6, paper 66b6ba767d2e;
#: before model.graph_frame: mini f981108375d5, small 11dd8184b709, paper 01968b221f10;
#: before the class head: mini 5bc4094ecf84, small 7b98ac694890, paper 8cdf83455f67;
#: before colour and twins in the verification: mini 383aa4f00a82, small 3a5376227945, paper 01ac4da2cd22;
#: before model.base_centre: mini 6168e2ea0714, small 21d237a85c50, paper 7243711d010a;
#: before session 11's ICP, alignment and readout keys: mini bbdb51697ead, small b8c933049340, paper fcc812d7c56c;
#: before model.hypothesis_flips: mini 89907e0d6f4e, small 07e2691a5b2f, paper ba775b7a59c6;
#: before train.object_lr_scale: mini 7c79cc32b961, small 0ad56cd6b2c3, paper d5d1bc0c3fd8;
#: before data.crop_shift / crop_scale: mini 042ca9861bf2, small eeadbdb3645a, paper 24b9eb0ea840;
#: before model.rgb_translation and model.hypothesis_fit_points: mini 56b6481754f8, small 4912cb6a6d74,
#: paper 3efb088df36e; before sphere.readout_mean_deg: mini db6321b3df1d, small 695ae1d04571, paper 7d317fcac312;
#: before train.object_phase_lr_scale: mini 015d9ae18bbe, small 61c4716d2e48, paper 379e9339b785;
#: before sphere.act_grid_beta: mini c67c0a987f94, small 056526796f9f, paper 3e510a7d4949;
#: before seg.centre_offsets: mini 4ccf956965a6, small 9562a28cfe5d, paper 93f995657d8a;
#: before model.twin_check: mini b02d2e6cc31a, small 0ef8e3e94366, paper 7ce26b7a3e0a;
#: before model.hypothesis_axis_turns, model.mask_shift and model.class_challenge: mini ac36c846a65d, small defdc332fed7, paper 8616ba5a497a;
#: before loss.mask_from_seg: mini 6d13a672ccc8, small 653a71e2b6c4, paper ecab657466d0;
#: before loss.seg_topk: mini 4d68f7d5a8bf, small d327056a1eda, paper f70445ebbd63)
OLD_HASHES = {"mini": "da16b22615dc", "small": "7d839fcdf2bf", "paper": "57d13ad1d201"}


#: the CPU profiles' training recipe (issue #13): zoom-in crops of the image through an object CNN,
#: keypoints anchored on the coarse pose, rolls about the optical axis, SO3Norm in the spherical
#: head, canonical symmetric targets, and an object phase on cached crops before the epochs
_RECIPE = {"data.inplane_rot_deg": 180.0, "sphere.norm": True, "model.crop_input": "image", "model.kp_anchor": True,
           "loss.sym_target": "canonical", "loss.w_sph": 1.0, "model.max_train_instances": 64,
           "model.max_graph_instances": 8, "train.batch_size": 16,
           "seg.in_depth": True, "loss.seg_dice": 1.0, "model.base_spatial": True, "loss.w_trans": 1.0,
           # how the verification (model.hypotheses > 1) reads colour: among a pose's twins (session 10)
           "model.hypothesis_twins": True, "model.hypothesis_colour": 1.0,
           # ICP against the camera-facing model points, coarse to fine (session 11); the translation fitted
           # to the depth where no ICP follows (session 14)
           "graph.icp_visible": True, "graph.icp_start_corr_m": 0.05, "model.t_align": "surface",
           # the zoom-in crops' boxes jittered in training (session 16; small since 24), the coarse rotation
           # as the local mean of the grid's probabilities (session 18; inference key; small since 24)
           "data.crop_shift": 0.05, "data.crop_scale": 0.05, "sphere.readout_mean_deg": 70.0}
MINI_RECIPE = {**_RECIPE, "model.crop_classify": True, "train.object_steps": 1500, "train.object_seg_frames": 4,
               "train.epochs": 7, "train.val_every": 7,
               # the verification's half-turned candidates and free space (session 13; inference keys)
               "model.hypothesis_flips": 3, "model.hypothesis_free_space": 1.0,
               # without depth, the translation refitted to the mask (session 17; inference key)
               "model.rgb_translation": "silhouette", "model.hypothesis_fit_points": 300,
               # the nonlinearity's grid 16 x 10 x 16 (session 22)
               "sphere.act_grid_beta": 10,
               # 48² zoom-in crops (session 23)
               "model.zoom_size": 48}
SMALL_RECIPE = {**_RECIPE, "model.crop_classify": True, "train.object_steps": 3000, "train.object_seg_frames": 4,
                "train.epochs": 9,
                "train.lr": 0.004, "train.seg_frames": 8, "train.val_every": 0,
                "train.val_minutes": [5.0, 15.0, 30.0, 60.0, 90.0, 120.0]}
#: fields added since the golden, with their default in every profile (issue #13: hypotheses
#: verified by depth, inference-time, 1 = the paper's pipeline; symmetry-aware / soft rotation
#: targets, "none" / 0 = the paper's loss)
NEW_FIELDS = {"model.hypotheses": 1, "model.hypothesis_nms_cells": 2.0, "model.hypothesis_inlier_m": 0.01,
              "loss.sym_target": "none", "loss.sym_steps": 36, "loss.sph_soft_sigma_deg": 0.0,
              # zoom-in crops, anchored keypoints, roll augmentation, the object phase (issue #13);
              # the defaults are the paper's pipeline
              "data.inplane_rot_deg": 0.0, "sphere.norm": False, "model.crop_input": "features",
              "model.zoom_size": 64, "model.zoom_widths": [16, 48, 64], "model.kp_anchor": False,
              "model.max_graph_instances": 0, "train.seg_frames": 0, "train.object_steps": 0,
              "train.object_seg_frames": 0,
              # segmentation from RGB-D with a Dice term, a translation loss (issue #13)
              "seg.in_depth": False, "loss.seg_dice": 0.0, "loss.w_trans": 0.0,
              "model.base_spatial": False,
              # the centre field, free space in the verification, validation by the clock (issue #13)
              "model.centre_field": False, "loss.w_field": 1.0, "model.hypothesis_free_space": 0.0,
              "train.val_minutes": [],
              # what the graph sees of its anchor (issue #13, session 8)
              "model.graph_frame": "camera",
              # which object a mask is: the object CNN's class head (issue #13, session 9)
              "model.crop_classify": False, "model.class_seg_weight": 1.0, "loss.w_cls": 1.0,
              # colour and geometric twins in the verification (issue #13, session 10; inference keys)
              "model.hypothesis_colour": 0.0, "model.hypothesis_colour_tol": 0.1, "model.hypothesis_twins": False,
              # the baseline head's centre by a heatmap's soft-argmax (session 10; off by default)
              "model.base_centre": "regress",
              # ICP and the verification read the visible surface; the depth-aligned translation, a
              # finer readout of the spherical head (session 11; inference keys, off by default)
              "graph.icp_visible": False, "graph.icp_start_corr_m": 0.0, "model.hypothesis_visible": False,
              "model.t_align": "none", "sphere.readout_grid": 0,
              # the verification's half-turned candidates (session 13; inference key, off by default)
              "model.hypothesis_flips": 0,
              # the epochs' learning rate of the object phase's branches (session 15; 1 = as the rest)
              "train.object_lr_scale": 1.0,
              # the zoom-in crops' boxes moved and resized in training (session 16; off by default)
              "data.crop_shift": 0.0, "data.crop_scale": 0.0,
              # the RGB-only translation refitted to the mask (session 17; inference key, off by default)
              "model.rgb_translation": "none",
              # the verification's candidates fitted on a subsample of the depth (session 17; 0 = all)
              "model.hypothesis_fit_points": 0,
              # the coarse rotation's sub-cell read-out (session 18; 0 = the argmax cell, the paper's)
              "sphere.readout_mean_deg": 0.0,
              # the object phase's rate for the object branches (session 20; 1 = train.lr)
              "train.object_phase_lr_scale": 1.0,
              # the nonlinearity's grid size in beta (session 22; 0 = act_grid, the paper's cube)
              "sphere.act_grid_beta": 0,
              # the segmentation's centre votes and the fragments they join (session 26; off by default)
              "seg.centre_offsets": False, "loss.w_offset": 1.0, "seg.merge_centre": 0.0,
              # the pipeline's pose verified against its own twins and flips (session 27; off by default)
              "model.twin_check": False,
              # the verification's turns about a mug's body axis, the mask's lateral shift (session 28; 0 = off)
              "model.hypothesis_axis_turns": 0, "model.mask_shift": 0.0,
              "model.class_challenge": False,
              # masks completed in a zoom-in crop (session 29; off by default)
              "model.mask_refiner": False, "model.mask_refine_rounds": 2, "loss.w_mask": 1.0,
              "loss.mask_from_seg": 0.0,
              # the silhouette drawn from the mesh (session 31; inference key, points by default)
              "model.silhouette_raster": "points",
              # hard-pixel mining in the segmentation's CE (session 33; 1 = every pixel, the paper's)
              "loss.seg_topk": 1.0}
#: deliberate changes of the CPU profiles since the golden (issue #13: the training recipe that
#: learns poses in the demo's budget; docs/network.md, "What our own choices bought")
PROFILE_CHANGES = {"mini": MINI_RECIPE, "small": SMALL_RECIPE, "paper": {}}


def _without_legacy(d: dict) -> dict:
    d = json.loads(json.dumps(d))
    for key in LEGACY_KEYS:
        sect, name = key.split(".")
        del d[sect][name]
    return d


def _today(golden: dict, changes: dict | None = None) -> dict:
    """The golden resolved tree as today's: legacy keys gone, NEW_FIELDS at their defaults, then
    ``changes`` (dotted key → value)."""
    d = _without_legacy(golden)
    for key, value in {**NEW_FIELDS, **(changes or {})}.items():
        sect, name = key.split(".")
        d[sect][name] = value
    return d


@pytest.mark.parametrize("profile", PROFILES)
def test_profiles_resolve_to_the_golden_plus_the_named_changes(profile):
    now = config_to_dict(load_config(profile))
    assert now == _today(GOLDEN["config"][profile], PROFILE_CHANGES[profile])
    assert config_to_dict(profile_config(profile)) == now


@pytest.mark.parametrize("profile", PROFILES)
def test_an_old_resolved_config_reads_as_it_was_trained(profile):
    """runs/demo and ablation caches hold config.json files with the removed keys and without
    the new ones: those read as their defaults (the behaviour the run was trained with), not as
    what the profile sets today (config.load.SINCE_KEYS)."""
    old = GOLDEN["config"][profile]
    assert config_to_dict(config_from_dict(old)) == _today(old)
    assert config_hash(config_from_dict(old)) == OLD_HASHES[profile]
    assert set(PROFILE_CHANGES[profile]) - set(NEW_FIELDS) <= {f"{s}.{k}" for s, d in old.items()
                                                              if isinstance(d, dict) for k in d}
    assert set(NEW_FIELDS) - {"model.hypotheses", "model.hypothesis_nms_cells",
                              "model.hypothesis_inlier_m", "model.hypothesis_free_space", "model.hypothesis_colour",
                              "model.hypothesis_colour_tol", "model.hypothesis_twins", "model.hypothesis_visible",
                              "model.t_align", "sphere.readout_grid"} <= set(SINCE_KEYS)


def test_profile_hashes_are_pinned():
    assert {p: config_hash(load_config(p)) for p in PROFILES} == HASHES


#: deliberate changes since the golden (issue #13: a spherical model that learns on the CPU budget)
MNIST_CHANGES = {
    "mini": dict(lmax=6, sphere_epochs=30, sphere_lr=1e-2, sphere_norm=True, sphere_schedule="onecycle"),
    "small": dict(sphere_epochs=20, sphere_lr=1e-2, sphere_norm=True, sphere_schedule="onecycle"),
    "paper": dict(sphere_norm=False, sphere_schedule="constant"),
}


@pytest.mark.parametrize("profile", PROFILES)
def test_mnist_profiles_are_the_golden_plus_the_named_changes(profile):
    want = {**GOLDEN["mnist"][profile], **MNIST_CHANGES[profile]}
    assert dataclasses.asdict(MnistConfig.for_profile(profile)) == want


def test_mnist_defaults_are_the_papers():
    assert MnistConfig() == MnistConfig.for_profile("paper")
    unset = MnistConfig.for_profile("mini", seed=3, lmax=None, n_train=30)   # unset CLI options are None
    assert (unset.seed, unset.lmax, unset.n_train, unset.n_test) == (3, 6, 30, 200)


def test_config_imports_nothing_of_the_model():
    code = ("import sys, sphpose_cli.config as C; C.load_config('mini', None, ['sphere.grid=10']); "
            "C.config_hash(C.profile_config('paper')); C.MnistConfig.for_profile('small'); "
            "bad = sorted(m for m in sys.modules if m.startswith('sphpose_cli.') and not "
            "m.startswith(('sphpose_cli.config', 'sphpose_cli.errors'))) + "
            "[m for m in ('torch', 'numpy') if m in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
