"""The graph branch (paper §3.2–3.6): 2D features → static mesh graph → GCN → keypoints → pose.

Every stage takes N objects (a leading N; N = 1 is the same call). Public API (details and
shapes in docs/graph.md and each function's docstring)::

    cfg = GraphConfig.for_profile("small")                  # or GraphConfig() = paper
    g = build_graph_input(mask, K, depth_m, mean_depth_m, cfg, rng, sampler) -> GraphInput
        # mask (H, W) bool; K (3, 3); depth_m (H, W) metres or None; rng numpy Generator;
        # sampler "poisson" | "stratified". g.samples_uv (P, 2) px, g.vertices_uv (V, 2) px,
        # g.vertices_xyz (V, 3) m camera, g.assignment (V,), g.in_mask (V,) bool, g.levels
    dec = GraphDecoder(cfg, feat_channels=[C_1, ...], sph_channels=C_s)
    out = dec(feature_maps, img_idx, (H, W), graphs, sph_feat, xyz_scale)   # N objects
        # feature_maps: (B, C_i, H_i, W_i); img_idx (N,); graphs: N GraphInput;
        # out["vertices"] (N, V_f, 3) m, ["offsets"] (N, V_f, 3), ["kp_offsets"] (N, V_f, K+1, 3),
        # ["uv"] (N, V_f, 2) px, ["init"] (N, V_f, 3), ["centre"] (N, 3), ["params"] (N, 9) | None
    PointHead(c_in, hidden, n_out)(...)                      # the ``cnn`` ablation, same outputs
    chamfer_distance(out["vertices"], gt_surface_pts)        # (N, V_f, 3), (N, M, 3) -> (N,)
    kp_offset_l1_loss(out["kp_offsets"], keypoint_offset_targets(out["vertices"], kp_cam), labels)
    pose_point_loss(*params_to_pose(out["params"], out["centre"]), R_gt, t_gt, pts, sym, diam)
    kp_cam = vote_keypoints(vertices, kp_offsets, cfg, voters) -> (K+1, 3)     # one object
    R_m2c, t_m2c = fit_pose(kp_model, kp_cam, inlier_m=cfg.fit_inlier_m)      # with depth
    R_m2c, t_m2c = fit_pose_pnp(kp_model, project_keypoints(kp_cam, K), K)    # without
    R_m2c, t_m2c = icp(model_pts, depth_pts, R_m2c, t_m2c, cfg.icp_max_corr_m)
    save_keypoints(path, {obj_id: (K+1, 3) m}); load_keypoints(path) -> {obj_id: (K+1, 3) m}
"""

from sphpose_cli.config import GraphConfig
from sphpose_cli.model.graph.fitting import (fit_pose, fit_pose_pnp, fit_pose_rgb, icp, kabsch,
                                             open3d_available, project_keypoints)
from sphpose_cli.model.graph.gcn import (GraphConv, GraphDecoder, adjacency, params_to_pose,
                                         unpool_features, vertex_inputs)
from sphpose_cli.model.graph.graph_input import GraphInput, build_graph_input, stack_graph_field
from sphpose_cli.model.graph.grid_graph import build_topology
from sphpose_cli.model.graph.keypoints import (KEYPOINTS_FILE, farthest_point_sampling,
                                               load_keypoints, object_keypoints, save_keypoints)
from sphpose_cli.model.graph.losses import (chamfer_distance, keypoint_offset_targets, kp_offset_l1_loss,
                                            pose_point_loss)
from sphpose_cli.model.graph.matching import match, match_bipartite, match_closest
from sphpose_cli.model.graph.point_head import PointHead
from sphpose_cli.model.graph.sampling import (SAMPLERS, mask_samples, points_in_mask, poisson_disc_in_mask,
                                              sample_feature_maps, stratified_mask_samples)
from sphpose_cli.model.graph.voting import meanshift_mode, vote_keypoints

__all__ = [
    "GraphConfig", "GraphInput", "build_graph_input", "stack_graph_field", "build_topology",
    "GraphDecoder", "GraphConv", "PointHead", "adjacency", "unpool_features", "vertex_inputs",
    "params_to_pose", "chamfer_distance", "keypoint_offset_targets", "kp_offset_l1_loss",
    "pose_point_loss", "vote_keypoints", "meanshift_mode", "fit_pose", "fit_pose_pnp",
    "fit_pose_rgb", "project_keypoints", "icp", "kabsch", "open3d_available",
    "farthest_point_sampling", "object_keypoints", "save_keypoints", "load_keypoints",
    "KEYPOINTS_FILE", "match", "match_bipartite", "match_closest", "SAMPLERS", "mask_samples",
    "points_in_mask", "poisson_disc_in_mask", "stratified_mask_samples", "sample_feature_maps",
]
