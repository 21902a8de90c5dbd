"""The assembled network (paper Fig. "overall structure"; docs/network.md, docs/architecture.md).

This module only assembles: each step below is one batched function of its own module, called
once for the N objects of a batch (leading N). Per image: segmentation CNN → (N+1)-class
logits, per-pixel features, multi-scale taps. Per object (GT visible masks at training,
predicted masks — ``model/masks.py``; with ``model.crop_classify`` every component, named by the
object CNN's class head, ``model/instances.py``; or GT for oracle runs — at inference):

1. crop the per-pixel features ⊕ the mask to ``crop_size²`` around the mask (``model/crops.py``),
   or (``model.crop_input=image``) crop RGB + mask + depth from the image at ``zoom_size²`` and run
   the object CNN (``model/zoom.py``), whose maps then feed steps 2 and 4;
2. rotation head (``model/sphere``: spherical correlation on the G³ grid, or MLP) → coarse
   allocentric rotation, turned to ``R_m2c`` by the crop centre's viewing ray
   (``geometry/torch_rotations.py``); the baseline head (``model/heads.py``) where needed;
3. Poisson-disc or stratified sampling in the mask → static grid graph placed on it, lifted by
   depth or onto the mean-depth plane, filled by bipartite/closest matching
   (``model/graph/graph_input.py``);
4. vertex features = CNN taps at the assigned samples ⊕ spherical features at the same 2D
   points ⊕ the coarse rotation (6D, detached) ⊕ [global descriptor] ⊕ vertex coordinates →
   GCN with two unpoolings (``model/graph/gcn.py``, or the per-point ``cnn`` head,
   ``graph/point_head.py``) → deformation and keypoint offsets, in object diameters (with
   ``model.kp_anchor`` residuals to the coarse pose's keypoints; ``model.graph_frame=coarse`` adds
   each vertex's misfit in the coarse pose's frame, ``graph/anchor_frame.py``); losses
   ``model/object_losses.py``;
5. voting (MeanShift) → Kabsch with depth, EPnP+RANSAC without → [ICP] → ``R_m2c, t_m2c``
   (``model/poses.py``); [``model.hypotheses > 1``: the head's top cells verified by depth,
   ``model/hypotheses.py``].

Variants (``cfg.model``): ``refine=false`` → coarse rotation + baseline translation;
``use_sphere=false`` → the baseline's rotation is the coarse one; ``target=parameter`` →
graph/baseline direct pose; ``regression=cnn`` → no graph convolution.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from sphpose_cli.config import Config
from sphpose_cli.errors import SphposeError
from sphpose_cli.geometry.torch_rotations import R_to_rot6d, ray_rotation
from sphpose_cli.model.centre_field import CentreField, field_outputs
from sphpose_cli.model.crops import crop_maps, jitter_crops, object_geometry, uv_to_crop
from sphpose_cli.model.detection import STAGES, Detection
from sphpose_cli.model.graph import GraphDecoder, PointHead, build_graph_input, stack_graph_field, vertex_inputs
from sphpose_cli.model.graph.anchor_frame import ANCHOR_CHANNELS, anchor_misfit, anchored_offsets, surface_tensors
from sphpose_cli.model.heads import BaselineHead, GlobalContext, baseline_pose
from sphpose_cli.model.hypotheses import verification_rotations
from sphpose_cli.model.instances import CropClassifier, as_bool_mask, image_objects
from sphpose_cli.model.mask_refine import MaskRefiner, refiner_loss
from sphpose_cli.model.masks import silhouette_foreground
from sphpose_cli.model.meta import DatasetMeta
from sphpose_cli.model.poses import final_pose
from sphpose_cli.model.seg_loss import seg_losses
from sphpose_cli.model.segmentation import SegmentationNet
from sphpose_cli.model.sphere import build_rotation_head
from sphpose_cli.model.stage_output import first_objects
from sphpose_cli.model.symmetry import SymmetryGroup, group_members
from sphpose_cli.model.object_losses import object_losses, total_loss
from sphpose_cli.model.zoom import ZoomCNN, zoom_inputs

__all__ = ["STAGES", "Detection", "PoseNet", "build_model"]


class PoseNet(nn.Module):
    """Segmentation + rotation head + graph branch, assembled from ``cfg`` for ``meta``'s objects."""

    def __init__(self, cfg: Config, meta: DatasetMeta):
        super().__init__()
        self.cfg, self.meta = cfg, meta
        m, g = cfg.model, cfg.graph
        # seg.in_depth is ignored on the RGB-only path (model.use_depth=false): no depth to read
        seg_cfg = replace(cfg.seg, in_depth=bool(cfg.seg.in_depth and m.use_depth))
        self.seg = SegmentationNet(seg_cfg, meta.num_classes, features=m.crop_input == "features")
        self.zoom = ZoomCNN(m.zoom_widths) if m.crop_input == "image" else None
        taps = self.zoom.channels if self.zoom is not None else self.seg.tap_channels
        c_crop = (taps[0] if self.zoom is not None else cfg.seg.feat_channels) + 1
        self.rot_head = build_rotation_head(cfg.sphere, c_crop) if m.use_sphere else None
        # which object a zoom-in crop shows (model/instances.py): re-labels the segmentation's masks
        self.classifier = CropClassifier(c_crop, meta.num_classes - 1) if m.crop_classify and self.zoom is not None \
            else None
        self.use_graph_stage = m.refine and not (m.regression == "cnn" and m.target == "parameter")
        need_base = (not m.use_sphere) or (not m.refine) or (m.regression == "cnn" and m.target == "parameter") \
            or (m.kp_anchor and self.use_graph_stage)
        hid = max(32, cfg.seg.feat_channels)
        self.baseline = BaselineHead(c_crop, hid, m.base_spatial, m.base_centre) if need_base else None
        self.field = CentreField(taps[0], hid) if m.centre_field and m.use_depth and self.zoom is not None else None
        c_sph = (self.rot_head.out_channels if self.rot_head is not None else 0) + (6 if m.coarse_feature else 0)
        self.context = None
        # with model.graph_frame=coarse every vertex (and the global descriptor) sees its misfit
        self.anchor_frame = self.use_graph_stage and m.graph_frame == "coarse"
        c_frame = ANCHOR_CHANNELS if self.anchor_frame else 0
        if self.use_graph_stage and m.global_feature > 0:
            self.context = GlobalContext(sum(taps) + 3 + c_frame, 2 * m.global_feature, m.global_feature)
            c_sph += m.global_feature
        self.c_sph = c_sph = c_sph + c_frame
        self.decoder = self.point_head = None
        if self.use_graph_stage and m.regression == "graph":
            self.decoder = GraphDecoder(g, taps, c_sph, param_head=m.target == "parameter")
        elif self.use_graph_stage:
            self.point_head = PointHead(sum(taps) + c_sph + 3, g.hidden_dim, 3 + 3 * g.num_voted)
        # model/mask_refine.py; built last: the other modules' initial weights as without it
        self.refiner = MaskRefiner() if m.mask_refiner and self.classifier is not None else None
        ids = meta.obj_ids
        self.register_buffer("kp_model", torch.tensor(np.stack([meta.keypoints[i] for i in ids]), dtype=torch.float32))
        if self.kp_model.shape[1] != g.num_voted:
            raise SphposeError(f"dataset keypoints have {self.kp_model.shape[1] - 1} FPS points, "
                               f"graph.num_keypoints is {g.num_keypoints}")
        pts = [np.asarray(p)[np.linspace(0, len(p) - 1, m.loss_points).astype(int)]
               for p in (meta.model_points[i] for i in ids)]
        self.register_buffer("loss_pts", torch.tensor(np.stack(pts), dtype=torch.float32))
        self.register_buffer("diam", torch.tensor([meta.diameters_m[i] for i in ids], dtype=torch.float32))
        if self.anchor_frame:   # the model surface the misfit is measured against (not saved)
            for name, arr in surface_tensors(meta, ids).items():
                self.register_buffer(name, arr, persistent=False)
        self.register_buffer("sym", torch.tensor(list(meta.symmetric), dtype=torch.bool))
        # symmetry groups for loss.sym_target (plain attributes, not buffers: the state dict and
        # checkpoints are the same whatever the target)
        self.sym_groups = self.sym_members = None
        if cfg.loss.sym_target != "none":
            self.sym_groups = [SymmetryGroup.from_bop(*meta.symmetries(i)) for i in ids]
            if cfg.loss.sym_target == "orbit":
                self.sym_members = [group_members(gr, cfg.loss.sym_steps) for gr in self.sym_groups]

    @property
    def has_object_phase(self) -> bool:
        """Whether ``train.object_steps`` has branches to train (``engine/object_phase.py``):
        the object CNN over zoom-in crops."""
        return self.zoom is not None

    @property
    def _needs_z_ref(self) -> bool:
        return self.baseline is not None or self.zoom is not None

    # ------------------------------------------------------------------ shared object stage
    def _objects(self, seg_out: dict, objs: list[dict], K: torch.Tensor, depth_np, rng, timer=None,
                 rgb: torch.Tensor | None = None, n_graph: int | None = None) -> dict:
        """Run steps 1–4 for N objects ``objs`` (dicts: b, cls, mask (H, W) bool numpy); ``rgb``
        (B, 3, H, W) the images (needed with ``model.crop_input=image``); ``n_graph``: the graph
        stage (step 3–4) runs on the first this many objects only (None: all; training with
        ``model.max_graph_instances``), so ``graphs`` and ``heads`` have that many.

        Returns a dict with per-object tensors ``boxes`` (N, 3), ``R_ray`` (N, 3, 3),
        ``R_coarse`` (N, 3, 3), optional ``rot_out``, ``base_R``/``base_t``, and with the graph
        stage ``graphs`` (N :class:`GraphInput`) and ``heads`` (the decoder's / point head's dict:
        ``vertices`` metres, ``offsets`` / ``kp_offsets`` in diameters, ``uv``, ``centre``, ``params``).
        """
        tick, m, d = timer or (lambda name: None), self.cfg.model, self.cfg.data
        logits, use_d = seg_out["logits"], depth_np is not None and m.use_depth
        H, W = logits.shape[-2:]  # the image's size (feat may be at 1/seg.head_stride)
        geo = object_geometry(objs, K, depth_np if use_d else None, self.diam, m.crop_margin, logits, self._needs_z_ref)
        if self.training and d.jitters_crops:            # the GT masks' boxes, moved (data.crop_*)
            geo["boxes"], geo["z_ref"] = jitter_crops(geo["boxes"], geo["z_ref"], d, torch.rand(len(objs), 3), not use_d)
        b_idx, cls, boxes, Kn, diam, z_ref = (geo[k] for k in ("b", "cls", "boxes", "K", "diam", "z_ref"))
        own = torch.arange(len(objs), device=logits.device)
        n = len(objs) if n_graph is None else min(int(n_graph), len(objs))
        if self.zoom is not None:
            x_zoom = self.object_crops(geo, rgb, depth_np if use_d else None)
            taps, crop = self.zoom_stage(x_zoom, n if self.use_graph_stage else 0)
            tap_idx, tap_boxes = own, boxes
        else:
            crop = torch.cat([crop_maps(seg_out["feat"], b_idx, boxes, m.crop_size, (H, W)),
                              crop_maps(geo["mask"], own, boxes, m.crop_size)], 1)
            taps, tap_idx, tap_boxes = seg_out["taps"], b_idx, None
        out = self.coarse_stage(crop, boxes, Kn, cls, z_ref)
        out.update(b=b_idx, taps=taps, tap_idx=tap_idx, tap_boxes=tap_boxes)
        if self.field is not None and use_d:
            out.update(field_outputs(self.field, taps[0], x_zoom, boxes, Kn, z_ref, diam, out["R_ray"],
                                     out["R_coarse"].detach(), self.kp_model[cls - 1, -1], out.get("base_t")))
        tick("spherical")
        if not self.use_graph_stage:
            return out
        g_out = first_objects(out, n, per_object_taps=self.zoom is not None)
        graphs = [build_graph_input(o["mask"], K[o["b"]].detach().cpu().double().numpy(),
                                    depth_np[o["b"]] if use_d else None, self.meta.mean_depth_m,
                                    self.cfg.graph, rng, m.sampler) for o in objs[:n]]
        diam = diam[:n]
        sph = self._vertex_extras(g_out, graphs, (H, W), diam) if self.c_sph else None
        tick("sampling_matching")
        head = self.decoder if self.decoder is not None else self.point_head
        heads = head(g_out["taps"], g_out["tap_idx"], (H, W), graphs, sph, xyz_scale=diam, boxes=g_out["tap_boxes"])
        if m.kp_anchor:   # residuals to the coarse pose's keypoints (graph/anchor_frame.py)
            heads["kp_offsets"] = anchored_offsets(heads, self.kp_model[g_out["cls"] - 1], g_out, diam,
                                                   turn=self.anchor_frame)
        elif m.kp_relative:
            # The head predicts (keypoint − centre) / diameter per vertex; the vertex's own
            # position is subtracted analytically, so a vote is centre + prediction · diameter
            # and the network never has to learn the identity map from its xyz input.
            rel = (heads["vertices"].detach() - heads["centre"][:, None]) / diam[:, None, None]
            heads["kp_offsets"] = heads["kp_offsets"] - rel[:, :, None]
        out["graphs"], out["heads"] = graphs, heads
        tick("gcn")
        return out

    def object_crops(self, geo: dict, rgb: torch.Tensor, depth_np) -> torch.Tensor:
        """The objects' zoom-in crops (N, 6, Z, Z) (``model/zoom.py``) for ``crops.object_geometry``'s ``geo``."""
        depth_t = None if depth_np is None else torch.from_numpy(depth_np)[:, None].to(rgb.device, rgb.dtype)
        return zoom_inputs(rgb, depth_t, geo["mask"], geo["b"], geo["boxes"], self.cfg.model.zoom_size,
                           geo["z_ref"], geo["diam"])

    @torch.no_grad()
    def class_probs(self, objs: list[dict], rgb: torch.Tensor, depth_np, K: torch.Tensor) -> np.ndarray:
        """(N, J) the class head's probabilities for N candidate objects (dicts: b, cls, mask;
        ``cls`` sets the diameter the crop's depth is scaled by); ``depth_np`` (B, H, W) or None."""
        geo = object_geometry(objs, K, depth_np, self.diam, self.cfg.model.crop_margin, rgb, self._needs_z_ref)
        return self.classifier(self.zoom_stage(self.object_crops(geo, rgb, depth_np), 0)[1]).softmax(-1).cpu().numpy()

    def zoom_stage(self, x: torch.Tensor, n_fine: int | None = None) -> tuple[list[torch.Tensor], torch.Tensor]:
        """Object CNN over zoom-in crops ``x`` (N, 6, Z, Z) (``model/zoom.py``; ``n_fine`` as there) → (its
        maps, the rotation head's input: the stride-4 map ⊕ the crop's mask averaged to that size)."""
        taps = self.zoom(x, n_fine)
        mask = F.adaptive_avg_pool2d(x[:, 3:4], taps[0].shape[-2:])
        return taps, torch.cat([taps[0], mask], 1)

    def coarse_stage(self, crop: torch.Tensor, boxes: torch.Tensor, K: torch.Tensor, cls: torch.Tensor,
                     z_ref: torch.Tensor | None) -> dict:
        """Step 2 for N crops: the rotation head and the baseline head.

        Args:
            crop: (N, C, S, S) the heads' input; boxes: (N, 3) pixels; K: (N, 3, 3); cls: (N,)
                class indices (1-based); z_ref: (N,) metres (needed with the baseline head).
        Returns:
            dict ``boxes``, ``R_ray``, ``cls``, ``K``, ``R_coarse`` (N, 3, 3) and ``rot_out`` /
            ``base_R``, ``base_t`` (N, 3) metres as the network has them.
        """
        R_ray = ray_rotation(boxes[:, :2], K)
        out = {"boxes": boxes, "R_ray": R_ray, "cls": cls, "K": K}
        if self.classifier is not None:
            out["cls_logits"] = self.classifier(crop)
        if self.rot_head is not None:
            rot = self.rot_head(crop)
            out["rot_out"] = rot
            out["R_coarse"] = R_ray @ rot["R"].to(crop.dtype)
        if self.baseline is not None:
            out["base_R"], out["base_t"] = baseline_pose(self.baseline(crop), boxes, z_ref, K)
            if self.rot_head is None:
                out["R_coarse"] = out["base_R"]
        return out

    def _vertex_extras(self, out: dict, graphs: list, image_hw: tuple[int, int],
                       diam: torch.Tensor) -> torch.Tensor:
        """Per-vertex inputs beyond the CNN taps, (N, V0, c_sph): spherical features at the assigned
        samples ⊕ the coarse rotation (6D, detached) ⊕ the global object descriptor ⊕ (with
        ``model.graph_frame=coarse``) the vertices' misfit in the anchor's object frame."""
        m, b_idx = self.cfg.model, out["b"]
        dev, dt = out["boxes"].device, out["boxes"].dtype
        uv = stack_graph_field(graphs, "assigned_uv", dev, dt)
        parts = []
        if self.rot_head is not None:
            parts.append(self.rot_head.sample_points(out["rot_out"], uv_to_crop(uv, out["boxes"])).to(dt))
        if m.coarse_feature:
            parts.append(R_to_rot6d(out["R_coarse"].detach())[:, None].expand(-1, uv.shape[1], -1))
        frame = anchor_misfit(out, stack_graph_field(graphs, "vertices_xyz", dev, dt), self.surf_pts,
                              self.surf_nrm, diam) if self.anchor_frame else None
        if self.context is not None:
            g_in = vertex_inputs(out["taps"], out["tap_idx"], image_hw, graphs, None, diam, out["tap_boxes"])[0]
            if frame is not None:
                g_in = torch.cat([g_in, frame], dim=-1)
            valid = stack_graph_field(graphs, "in_mask", dev)
            parts.append(self.context(g_in, valid)[:, None].expand(-1, uv.shape[1], -1))
        if frame is not None:
            parts.append(frame)
        return torch.cat(parts, dim=-1)

    def segment(self, rgb: torch.Tensor, depth: torch.Tensor | None) -> dict:
        """The segmentation CNN's outputs for ``rgb`` (B, 3, H, W); it reads ``depth`` (B, 1, H, W)
        metres only with ``seg.in_depth`` (and depth used), else the image alone (the paper's)."""
        return self.seg(rgb, depth if self.seg.cfg.in_depth else None)

    # ------------------------------------------------------------------ training
    def forward(self, batch: dict) -> dict:
        """Training losses for a batch in the loader's format (docs/network.md, "Batch").

        Returns scalars ``loss`` (weighted sum), ``loss_seg`` (and ``loss_offset`` with
        ``seg.centre_offsets``), ``loss_sph``, ``loss_cd``, ``loss_kp`` and, when a direct-parameter head is
        trained, ``loss_param`` (``loss_mask`` with ``model.mask_refiner``).
        """
        cfg, m, w = self.cfg, self.cfg.model, self.cfg.loss
        rgb = batch["rgb"]
        n_seg = cfg.train.seg_frames if self.zoom is not None and cfg.train.seg_frames else rgb.shape[0]
        # with zoom-in crops the object stage needs no segmentation output: the CNN runs on the
        # first train.seg_frames frames only (their class maps are the segmentation loss)
        depth_in = batch.get("depth")
        seg_out = self.segment(rgb[:n_seg], None if depth_in is None else depth_in[:n_seg].to(rgb.device))
        zero = seg_out["logits"].sum() * 0.0
        objs = [dict(b=b, cls=int(inst["cls"]), obj_id=int(inst["obj_id"]), mask=as_bool_mask(inst["mask"]),
                     R=inst["R_m2c"], t=inst["t_m2c"])
                for b, lst in enumerate(batch["instances"]) for inst in lst if as_bool_mask(inst["mask"]).any()]
        seed = int(torch.randint(0, 2 ** 31 - 1, (1,)).item())
        rng = np.random.default_rng(seed)
        if m.max_train_instances and len(objs) > m.max_train_instances:
            keep = np.sort(rng.choice(len(objs), m.max_train_instances, replace=False))
            objs = [objs[i] for i in keep]
        losses = {**seg_losses(seg_out, batch, n_seg, w), "loss_sph": zero, "loss_cd": zero, "loss_kp": zero}
        has_param = self.baseline is not None or (self.decoder is not None and self.decoder.param_head is not None)
        if has_param:
            losses["loss_param"] = zero
        if objs:
            depth = batch.get("depth")
            depth_np = None if depth is None else depth[:, 0].detach().cpu().numpy()
            out = self._objects(seg_out, objs, batch["K"].to(rgb.device), depth_np, rng, rgb=rgb,
                                n_graph=m.max_graph_instances or None)
            losses.update(self._object_losses(out, objs, batch["K"], rng))
        if self.refiner is not None:
            losses["loss_mask"] = refiner_loss(self, batch, rng, seg_logits=seg_out["logits"])
        return {"loss": total_loss(losses, w), **losses}

    def _object_losses(self, out: dict, objs: list[dict], K: torch.Tensor, rng) -> dict:
        """Per-object losses of the object stage's ``out`` (``model/object_losses.py``)."""
        return object_losses(self, out, objs, rng)

    # ------------------------------------------------------------------ inference
    @torch.no_grad()
    def predict(self, rgb: torch.Tensor, depth: torch.Tensor | None, K: torch.Tensor,
                gt_instances: list | None = None) -> list[list[Detection]]:
        """Poses of the objects in a batch of images.

        Args:
            rgb: (B, 3, H, W) float in [0, 1]; depth: (B, 1, H, W) metres (0 invalid) or None
                (RGB-only path: plane initialisation and PnP); K: (B, 3, 3) pixels.
            gt_instances: the loader's ``instances`` (list per image of dicts with obj_id, cls,
                mask); used only when ``cfg.model.oracle_masks``.
        Returns:
            per image, a list of :class:`Detection` (order: objects' class index).
        """
        if self.rot_head is not None:      # self.cfg may carry inference overrides (sphere.readout_grid)
            self.rot_head.cfg = self.cfg.sphere
        was_training = self.training
        self.eval()
        try:
            return self._predict(rgb, depth, K, gt_instances)
        finally:
            self.train(was_training)

    def _predict(self, rgb, depth, K, gt_instances):
        cfg, m = self.cfg, self.cfg.model
        t0 = time.perf_counter()
        seg_out = self.segment(rgb, depth)
        per_img = image_objects(self, seg_out, rgb, depth, K, gt_instances)
        t_seg = time.perf_counter() - t0
        objs = [dict(b=b, cls=c, mask=mk, score=s) for b, lst in enumerate(per_img) for c, mk, s in lst]
        results: list[list[Detection]] = [[] for _ in range(rgb.shape[0])]
        if not objs:
            return results
        use_d = depth is not None and m.use_depth
        depth_np = depth[:, 0].cpu().numpy() if use_d else None
        times = dict.fromkeys(STAGES[1:], 0.0)
        last = [time.perf_counter()]

        def tick(name):
            now = time.perf_counter()
            times[name] += now - last[0]
            last[0] = now

        out = self._objects(seg_out, objs, K, depth_np, np.random.default_rng(cfg.graph.eval_seed), tick, rgb=rgb)
        if (R_hyp := verification_rotations(self.rot_head, out, cfg, len(objs), use_d)) is not None:
            out["R_hyp"] = R_hyp  # verified (depth or mask) in final_pose
        K_np = K.detach().cpu().double().numpy()
        colour = "R_hyp" in out and m.hypothesis_twins and m.hypothesis_colour > 0 and self.meta.model_colours
        rgb_np = rgb.detach().cpu().permute(0, 2, 3, 1).numpy() if colour else None
        fg = silhouette_foreground(seg_out["logits"], objs, m, use_d)
        for i, o in enumerate(objs):
            ci, obj = o["cls"] - 1, self.meta.obj_of(o["cls"])
            extra = dict(rgb=rgb_np[o["b"]], model_rgb=self.meta.model_colours[obj]) if colour else {}
            if fg is not None:
                extra["fg"] = fg[o["b"]]
            o["R"], o["t"] = final_pose(out, i, o["mask"], K_np[o["b"]], None if depth_np is None else depth_np[o["b"]],
                                        self.kp_model[ci].cpu().double().numpy(), float(self.diam[ci]),
                                        self.meta.model_points[obj], cfg, **extra, model_nrm=self.meta.normals(obj),
                                        **self.meta.verification_geometry(obj, m),
                                        mesh=self.meta.mesh(obj))
        tick("voting_fitting")
        n, R_c = len(objs), out["R_coarse"].detach().cpu().double().numpy()
        for i, o in enumerate(objs):
            timing = {"segmentation": t_seg, **{k: v / n for k, v in times.items()}}
            results[o["b"]].append(Detection(obj_id=self.meta.obj_of(o["cls"]), score=float(o["score"]),
                                             R_m2c=o["R"], t_m2c=o["t"], R_coarse=R_c[i],
                                             mask=o["mask"], timings=timing))
        return results


def build_model(cfg: Config, meta: DatasetMeta) -> PoseNet:
    """The network of ``cfg`` for ``meta``'s objects (sets ``cfg.data.image_size``), weights channels-last."""
    if cfg.data.image_size is None:
        cfg.data.image_size = tuple(meta.image_size)
    return PoseNet(cfg, meta).to(memory_format=torch.channels_last)  # oneDNN's faster NHWC path (session 22)
