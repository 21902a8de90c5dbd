"""The graph's view of its anchor (``model.graph_frame=coarse``, ``model/graph/anchor_frame.py``):
hand-computed misfits, and the network path with the features and turned residuals."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from sphpose_cli.errors import SphposeError
from sphpose_cli.model.graph.anchor_frame import ANCHOR_CHANNELS, anchor_frame_features, turn_residuals
from sphpose_cli.model.network import build_model

from tests.model.conftest import box_points
from tests.model.test_zoom_anchor import ZOOM, assert_zero_residual_gives_the_coarse_pose


def _box(n=4000, seed=0):
    p, nrm = box_points((0.04, 0.03, 0.02), n, np.random.default_rng(seed))
    return torch.tensor(p, dtype=torch.float64)[None], torch.tensor(nrm, dtype=torch.float64)[None]


def _facing(surf, nrm, R, t):
    """Which model points face the camera under (R, t) (the camera centre in the model frame)."""
    cam = R[0].T @ -t[0]
    return ((surf[0] - cam) * nrm[0]).sum(-1) < 0


def test_exact_anchor_gives_zero_misfit_and_the_model_frame_points():
    """Visible vertices on the model surface seen under the anchor pose itself: p is the model
    point, its nearest camera-facing surface point is itself, both misfits are 0."""
    surf, nrm = _box()
    R = torch.tensor(Rotation.from_euler("xyz", [0.3, -0.5, 1.1]).as_matrix())[None]
    t = torch.tensor([[0.05, -0.02, 0.6]], dtype=torch.float64)
    model = surf[:, _facing(surf, nrm, R, t)][:, :50]
    xyz = model @ R.transpose(1, 2) + t[:, None]
    f = anchor_frame_features(xyz, R, t, surf, nrm, torch.tensor([0.1], dtype=torch.float64))
    assert f.shape == (1, 50, ANCHOR_CHANNELS)
    torch.testing.assert_close(f[..., :3], model / 0.1)
    torch.testing.assert_close(f[..., 3:], torch.zeros(1, 50, 4, dtype=torch.float64))


def _front_face_case(shift_m: float):
    """The box seen along its z axis (camera at z = −0.5 m in the model frame, the −z face towards
    it), interior points of that face observed, the anchor's translation off by ``shift_m`` along
    the face's normal −z: the observed points then sit ``shift_m`` inside the anchor's box."""
    surf, nrm = _box(20000)
    R = torch.tensor(Rotation.from_euler("z", 0.7).as_matrix())[None]
    t_true = torch.tensor([[0.0, 0.0, 0.5]], dtype=torch.float64)
    t_anchor = t_true + (R[0] @ torch.tensor([0.0, 0.0, -shift_m], dtype=torch.float64))[None]
    g = np.stack(np.meshgrid(np.linspace(-0.03, 0.03, 5), np.linspace(-0.02, 0.02, 5)), -1).reshape(-1, 2)
    face = torch.tensor(np.c_[g, np.full(len(g), -0.02)], dtype=torch.float64)[None]
    xyz = face @ R.transpose(1, 2) + t_true[:, None]
    return anchor_frame_features(xyz, R, t_anchor, surf, nrm, torch.tensor([1.0], dtype=torch.float64))


def test_translation_error_along_a_face_normal_is_the_point_to_plane_distance():
    """5 mm along the normal: p_z = −0.015, the offset to the face −5 mm along z, the signed
    point-to-plane distance −5 mm (inside)."""
    f = _front_face_case(0.005)
    np.testing.assert_allclose(f[0, :, 2].numpy(), -0.015, atol=1e-9)
    np.testing.assert_allclose(f[0, :, 5].numpy(), -0.005, atol=1e-9)
    np.testing.assert_allclose(f[0, :, 6].numpy(), -0.005, atol=1e-9)
    assert float(f[0, :, 3:5].abs().max()) < 2e-3                              # surface sampling


def test_back_faces_are_not_matched():
    """25 mm inside a 40 mm thick box the back face (+z, 15 mm away) is nearer than the seen face
    (25 mm): culled by its normal, the match stays on the front face."""
    f = _front_face_case(0.025)
    np.testing.assert_allclose(f[0, :, 5].numpy(), -0.025, atol=1e-9)
    np.testing.assert_allclose(f[0, :, 6].numpy(), -0.025, atol=1e-9)


def test_turn_residuals_rotates_every_vote():
    R = torch.tensor(Rotation.from_euler("y", np.pi / 2).as_matrix())[None]
    res = torch.zeros(1, 2, 3, 3, dtype=torch.float64)
    res[..., 0] = 1.0                                                          # +x in the object frame
    out = turn_residuals(res, R)
    torch.testing.assert_close(out[..., 2], torch.full((1, 2, 3), -1.0, dtype=torch.float64))
    torch.testing.assert_close(out[..., :2], torch.zeros(1, 2, 3, 2, dtype=torch.float64))


def test_coarse_graph_frame_trains_and_with_zero_residual_gives_the_coarse_pose(tiny):
    """The features reach the graph (per vertex and through the global descriptor: its first layer
    reads them and gets gradient there), and with the
    output layer zeroed the votes are still the anchor keypoints: the refined pose is the coarse."""
    torch.manual_seed(0)
    cfg = tiny.config(*ZOOM, "model.kp_anchor=true", "model.graph_frame=coarse")
    net = build_model(cfg, tiny.meta())
    plain = build_model(tiny.config(*ZOOM, "model.kp_anchor=true"), tiny.meta())
    w = net.decoder.groups[0][0].w0.weight
    assert w.shape[1] == plain.decoder.groups[0][0].w0.weight.shape[1] + ANCHOR_CHANNELS
    assert net.context.net[0].in_features == plain.context.net[0].in_features + ANCHOR_CHANNELS
    assert not any(k.startswith("surf_") for k in net.state_dict())        # checkpoints unchanged
    batch = tiny.batch()
    net(batch)["loss"].backward()
    assert float(w.grad[:, -3 - ANCHOR_CHANNELS:-3].abs().sum()) > 0   # the 7 columns before xyz
    assert_zero_residual_gives_the_coarse_pose(net, cfg, batch)


def test_coarse_graph_frame_needs_the_anchor(tiny):
    with pytest.raises(SphposeError, match="model.graph_frame"):
        tiny.config(*ZOOM, "model.kp_anchor=false", "model.graph_frame=coarse")
