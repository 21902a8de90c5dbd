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


# --------------------------------------------------------------------------- code layout and CLI

PKG = __import__("pathlib").Path(__file__).resolve().parents[1] / "sphpose_cli"
MAX_LINES = 400
# Files allowed past MAX_LINES, each with the reason it cannot be split. Empty: every file fits.
LONG_FILE_ALLOW: dict[str, str] = {}


def test_no_package_file_exceeds_400_lines():
    too_long = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG).as_posix()
        n = len(p.read_text(encoding="utf-8").splitlines())
        if n > MAX_LINES and rel not in LONG_FILE_ALLOW:
            too_long[rel] = n
    assert not too_long, f"files over {MAX_LINES} lines (split them by what each part does): {too_long}"
    assert all((PKG / rel).is_file() for rel in LONG_FILE_ALLOW)      # no stale allow-list entries


def _cli_commands() -> list[list[str]]:
    from sphpose_cli.cli.main import app

    import typer.main

    group = typer.main.get_command(app)
    out = []

    def walk(cmd, path):
        out.append(path)
        for name, sub in getattr(cmd, "commands", {}).items():
            walk(sub, path + [name])

    walk(group, [])
    return out


def test_every_command_has_a_help_that_exits_0():
    import os
    import subprocess
    import sys

    cmds = _cli_commands()
    names = {" ".join(c) for c in cmds}
    for expected in ("train", "infer", "eval", "ablate", "mnist", "prepare", "prepare bop", "prepare synthetic"):
        assert expected in names, sorted(names)
    root = PKG.parent
    env = {**os.environ, "PYTHONPATH": str(root), "OMP_NUM_THREADS": "1"}
    code = ("import sys\nfrom sphpose_cli.cli.main import app\nrcs = []\n"
            "for line in sys.stdin.read().splitlines():\n"
            "    try:\n        app(line.split() + ['--help'])\n    except SystemExit as e:\n"
            "        rcs.append(e.code or 0)\n    else:\n        rcs.append(0)\n"
            "print('RCS', rcs)\n")
    res = subprocess.run([sys.executable, "-c", code], input="\n".join(" ".join(c) for c in cmds),
                         capture_output=True, text=True, env=env, cwd=root, timeout=120)
    assert res.returncode == 0, res.stderr
    rcs = eval(res.stdout.strip().splitlines()[-1][4:])
    assert len(rcs) == len(cmds) and all(rc == 0 for rc in rcs), list(zip(map(" ".join, cmds), rcs))
    assert "Traceback" not in res.stderr
    # and the console script's own path, once, as a user types it
    res = subprocess.run([sys.executable, "-m", "sphpose_cli", "--help"], capture_output=True, text=True,
                         env=env, cwd=root, timeout=60)
    assert res.returncode == 0 and "train" in res.stdout, res.stderr


def test_cli_modules_do_not_import_torch_at_module_top():
    import os
    import subprocess
    import sys

    root = PKG.parent
    env = {**os.environ, "PYTHONPATH": str(root)}
    code = ("import sys\nimport sphpose_cli.cli.main\n"
            "mods = sorted(m for m in sys.modules if m.startswith('sphpose_cli.cli.'))\n"
            "heavy = sorted(m for m in ('torch', 'cv2', 'trimesh', 'e3nn', 'matplotlib') if m in sys.modules)\n"
            "print(len(mods), heavy)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=root, timeout=60)
    assert res.returncode == 0, res.stderr
    n, heavy = res.stdout.strip().split(" ", 1)
    assert int(n) >= 8                                                # every command module was imported
    assert heavy == "[]", f"imported at CLI module top: {heavy}"
