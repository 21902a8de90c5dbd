"""The graph branch (paper §3.2–3.6): 2D features → static mesh graph → GCN → keypoints → pose.

Public API (details and shapes in docs/graph.md and each function's docstring)::

    cfg = GraphConfig.for_profile("small")                  # or GraphConfig() = paper
    g = build_graph_input(mask, K, depth_m, mean_depth_m, cfg, rng) -> GraphInput
        # mask (H, W) bool; K (3, 3); depth_m (H, W) metres or None; rng numpy Generator
        # g.samples_uv (P, 2) px, g.vertices_uv (V, 2) px, g.vertices_xyz (V, 3) m camera,
        # g.assignment (V,) sample index, g.in_mask (V,) bool, g.faces, g.edges, g.levels
    dec = GraphDecoder(cfg, feat_channels=[C_1, ...], sph_channels=C_s)
    out = dec(feature_maps, (H, W), g, sph_feat)             # one object per call
        # out["vertices"] (V_f, 3) m, ["offsets"] (V_f, 3), ["kp_offsets"] (V_f, K+1, 3),
        # ["uv"] (V_f, 2) px, ["init"] (V_f, 3), ["centre"] (3,), ["params"] (9,)
    chamfer_distance(out["vertices"], gt_surface_pts)        # KD-tree gather, L2
    kp_offset_l1_loss(out["kp_offsets"], keypoint_offset_targets(out["vertices"], kp_cam), labels)
    param_pose_loss(*params_to_pose(out["params"], out["centre"]), R_gt, t_gt, model_pts)
    kp_cam = vote_keypoints(out["vertices"], out["kp_offsets"], cfg, voters) -> (K+1, 3)
    R_m2c, t_m2c = fit_pose(kp_model, kp_cam, inlier_m=cfg.fit_inlier_m)      # with depth
    R_m2c, t_m2c = fit_pose_pnp(kp_model, project_keypoints(kp_cam, K), K)    # without
    R_m2c, t_m2c = icp(model_pts, depth_pts, R_m2c, t_m2c, cfg.icp_max_corr_m)
    save_keypoints(path, {obj_id: (K+1, 3) m}); load_keypoints(path) -> {obj_id: (K+1, 3) m}
"""

from sphpose_cli.config import GraphConfig
from sphpose_cli.model.graph.fitting import (fit_pose, fit_pose_pnp, fit_pose_rgb, icp, kabsch,
                                             open3d_available, project_keypoints)
from sphpose_cli.model.graph.gcn import (GraphConv, GraphDecoder, adjacency, params_to_pose,
                                         rot6d_to_R, unpool_features)
from sphpose_cli.model.graph.graph_input import GraphInput, build_graph_input
from sphpose_cli.model.graph.grid_graph import build_topology
from sphpose_cli.model.graph.keypoints import (KEYPOINTS_FILE, farthest_point_sampling,
                                               load_keypoints, object_keypoints, save_keypoints)
from sphpose_cli.model.graph.losses import (camera_facing_points, chamfer_distance,
                                            keypoint_offset_targets, kp_offset_l1_loss,
                                            param_pose_loss)
from sphpose_cli.model.graph.matching import match, match_bipartite, match_closest
from sphpose_cli.model.graph.sampling import points_in_mask, poisson_disc_in_mask, sample_feature_maps
from sphpose_cli.model.graph.voting import meanshift_mode, vote_keypoints

__all__ = [
    "GraphConfig", "GraphInput", "build_graph_input", "build_topology", "GraphDecoder",
    "GraphConv", "adjacency", "unpool_features", "rot6d_to_R", "params_to_pose",
    "chamfer_distance", "keypoint_offset_targets", "kp_offset_l1_loss", "param_pose_loss",
    "camera_facing_points", "vote_keypoints", "meanshift_mode", "fit_pose", "fit_pose_pnp",
    "project_keypoints", "icp", "kabsch", "open3d_available", "farthest_point_sampling",
    "object_keypoints", "save_keypoints", "load_keypoints", "KEYPOINTS_FILE", "match",
    "match_bipartite", "match_closest", "points_in_mask", "poisson_disc_in_mask",
    "sample_feature_maps",
]
