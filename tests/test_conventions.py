"""Each convention of docs/conventions.md, pinned so that the opposite one fails."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sphpose_cli.geometry.camera import K_from_params, backproject, depth_to_points, project, transform_points
from sphpose_cli.geometry.rotations import R_to_quat_wxyz, quat_wxyz_to_R


def test_quaternion_w_first_pi_about_x():
    # (0, 1, 0, 0) is w=0, x=1: π about x. Read as SciPy's xyzw it would be π about y.
    np.testing.assert_allclose(quat_wxyz_to_R([0.0, 1.0, 0.0, 0.0]), np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    assert not np.allclose(Rotation.from_quat([0.0, 1.0, 0.0, 0.0]).as_matrix(), np.diag([1.0, -1.0, -1.0]))


def test_quaternion_read_as_xyzw_differs():
    h = math.radians(90) / 2
    q = np.array([math.cos(h), math.sin(h), 0.0, 0.0])  # w, x, y, z: 90° about x
    Rx90 = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    np.testing.assert_allclose(quat_wxyz_to_R(q), Rx90, atol=1e-12)
    assert not np.allclose(Rotation.from_quat(q).as_matrix(), Rx90, atol=1e-3)  # xyzw reading is wrong
    q2 = R_to_quat_wxyz(Rx90)
    np.testing.assert_allclose(q2, q, atol=1e-12)
    assert R_to_quat_wxyz(quat_wxyz_to_R(-q))[0] >= 0  # w >= 0


def test_column_vectors_model_to_camera():
    Rz90 = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    t = np.array([0.0, 0.0, 1.0])
    x_c = transform_points(np.array([[1.0, 0.0, 0.0]]), Rz90, t)[0]
    np.testing.assert_allclose(x_c, Rz90 @ [1.0, 0.0, 0.0] + t, atol=1e-15)
    np.testing.assert_allclose(x_c, [0.0, 1.0, 1.0], atol=1e-15)     # the row-vector x @ R gives (0, -1, 1)


def test_projection_axes_u_right_v_down():
    K = K_from_params(500.0, 500.0, 320.0, 240.0)
    uv = project(np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, 0.1, 1.0]]), K)
    np.testing.assert_allclose(uv[0], [320.0, 240.0])
    assert uv[1, 0] > uv[0, 0] and uv[1, 1] == uv[0, 1]              # +x -> larger u (column)
    assert uv[2, 1] > uv[0, 1] and uv[2, 0] == uv[0, 0]              # +y -> larger v (row, down)
    np.testing.assert_allclose(uv[1], [370.0, 240.0])


def test_pixel_centres_at_integer_coordinates():
    K = K_from_params(500.0, 500.0, 7.0, 3.0)
    depth = np.zeros((6, 10))
    depth[3, 7] = 2.0                                                # row 3, column 7 = principal point
    pts, rc = depth_to_points(depth, K)
    assert rc.tolist() == [[3, 7]]
    np.testing.assert_allclose(pts[0], [0.0, 0.0, 2.0], atol=1e-15)  # a +0.5 shift would move it off-axis
    np.testing.assert_allclose(project(backproject(np.array([[7.0, 3.0]]), np.array([2.0]), K), K), [[7.0, 3.0]])


def test_bop_files_mm_inside_metres(tmp_path, rng):
    from sphpose_cli.data.bop import BopDataset, CameraInfo, GtInstance, write_scene
    from tests.toy_bop import make_solids_bop
    from sphpose_cli.eval.predictions import PosePrediction, read_bop_csv, write_bop_csv

    root = make_solids_bop(tmp_path / "d", n_scenes=1, n_images=1)
    write_scene(root / "test" / "000048", {1: [GtInstance(1, np.eye(3), np.array([0.01, 0.0, 0.5]))]},
                {1: CameraInfo(np.eye(3))})
    raw = json.loads((root / "test" / "000048" / "scene_gt.json").read_text())
    assert raw["1"][0]["cam_t_m2c"] == [10.0, 0.0, 500.0]            # mm in the file
    ds = BopDataset(root)
    np.testing.assert_allclose(ds.scene_gt("test", 48)[1][0].t_m2c, [0.01, 0.0, 0.5])   # metres inside
    assert ds.model_points(1).max(axis=0)[0] == pytest.approx(0.06, abs=1e-6)           # 12 cm box, metres
    assert ds.objects[1].diameter_m < 1.0
    write_bop_csv(tmp_path / "p.csv", [PosePrediction(48, 1, 1, 1.0, np.eye(3), np.array([0.0, 0.0, 0.5]))])
    assert tmp_path.joinpath("p.csv").read_text().splitlines()[1].split(",")[5] == "0.0 0.0 500.0"
    assert read_bop_csv(tmp_path / "p.csv")[0].t_m2c[2] == 0.5


def test_rotation_error_in_degrees():
    from sphpose_cli.eval.metrics import re_deg

    assert re_deg(Rotation.from_euler("y", 90, degrees=True).as_matrix(), np.eye(3)) == pytest.approx(90.0)
