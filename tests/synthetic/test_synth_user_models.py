"""--models: .obj+.mtl+texture, .ply, models.yaml, unit guessing, and bad input; the CLI end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from sphpose_cli.data.images import write_rgb
from sphpose_cli.data.ply import PlyData, write_ply
from sphpose_cli.data.synthetic.user_models import load_user_mesh, load_user_models
from sphpose_cli.errors import InputError

CUBE_V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
CUBE_F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def write_obj(folder, name="duck", half=1.0, texture=True):
    """A textured cube OBJ (+ .mtl + .png) of half-size ``half`` units."""
    lines = [f"mtllib {name}.mtl"] + [f"v {x * half} {y * half} {z * half}" for x, y, z in CUBE_V]
    lines += [f"vt {u} {v}" for u, v in ((0, 0), (1, 0), (1, 1), (0, 1))] + ["usemtl mat"]
    lines += [f"f {a + 1}/{1} {b + 1}/{2} {c + 1}/{3}" for a, b, c in CUBE_F]
    (folder / f"{name}.obj").write_text("\n".join(lines) + "\n")
    (folder / f"{name}.mtl").write_text(f"newmtl mat\nKd 1 1 1\n" + (f"map_Kd {name}.png\n" if texture else ""))
    if texture:
        tex = np.zeros((8, 8, 3), np.uint8)
        tex[:, :, 0] = 250
        write_rgb(folder / f"{name}.png", tex)


@pytest.fixture
def models_dir(tmp_path):
    d = tmp_path / "models"
    d.mkdir()
    write_obj(d, "duck", half=4.0)  # 8 units wide: cm guessed unless models.yaml says otherwise
    cols = np.tile(np.array([[0, 200, 0]], np.uint8), (8, 1))
    write_ply(d / "brick.ply", PlyData(CUBE_V * np.array([25.0, 40.0, 30.0]), CUBE_F, colors=cols))  # mm
    (d / "models.yaml").write_text(
        "duck.obj: {name: duckie, scale: 0.01, symmetric: false}\n"
        "brick.ply:\n  symmetries_discrete: [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]\n")
    return d


def test_load_models_with_yaml_texture_and_units(models_dir):
    warnings = []
    meshes = load_user_models(models_dir, warn=warnings.append)
    assert [m.name for m in meshes] == ["brick", "duckie"]
    brick, duck = meshes
    assert np.allclose(brick.vertices.max(0), [0.025, 0.04, 0.03])  # mm guessed, with a warning
    assert any("brick.ply" in w and "millimetres" in w for w in warnings)
    assert not any("duck" in w for w in warnings)
    assert np.allclose(duck.vertices.max(0), 0.04)  # scale 0.01 from models.yaml
    assert duck.texture is not None and duck.uv is not None and duck.texture[0, 0, 0] == 250
    assert brick.colors is not None and np.all(brick.colors[:, 1] == 200)
    assert brick.meta["symmetric"] and len(brick.meta["symmetries_discrete"]) == 1
    assert not duck.meta["symmetric"]


def test_prepare_with_user_models(models_dir, tmp_path):
    from sphpose_cli.data.bop import BopDataset
    from sphpose_cli.data.synthetic.prepare import prepare_synthetic

    out = tmp_path / "out"
    prepare_synthetic(out, "mini", models_dir=models_dir, limit_frames=2, limit_scenes=1, warn=lambda m: None)
    ds = BopDataset(out)
    assert [ds.name(i) for i in ds.obj_ids] == ["brick", "duckie"] and ds.symmetric_obj_ids == [1]
    assert (out / "models" / "obj_000002.png").is_file()  # the duck's texture travels with the model
    assert ds.model(2).texture_file == "obj_000002.png"
    info = json.loads((out / "models" / "models_info.json").read_text())
    assert info["1"]["symmetries_discrete"][0][:3] == [-1.0, 0.0, 0.0]
    assert info["2"]["diameter"] == pytest.approx(80 * np.sqrt(3), rel=1e-6)


@pytest.mark.parametrize("case,match", [
    ("empty", "empty or unreadable"), ("noface", "no faces"), ("random_obj", "not a valid OBJ"),
    ("garbage", "not a valid PLY|empty"), ("yaml", "unknown key")])
def test_bad_meshes(tmp_path, case, match):
    d = tmp_path / "m"
    d.mkdir()
    if case == "empty":
        (d / "a.stl").write_bytes(b"")
        bad = d / "a.stl"
    elif case == "noface":
        write_ply(d / "a.ply", PlyData(CUBE_V))
        bad = d / "a.ply"
    elif case == "random_obj":
        (d / "a.obj").write_bytes(np.random.default_rng(0).bytes(4000))
        bad = d / "a.obj"
    elif case == "garbage":
        (d / "a.ply").write_bytes(b"ply\nformat nonsense\n")
        bad = d / "a.ply"
    else:
        write_obj(d, "a")
        (d / "models.yaml").write_text("a.obj: {scael: 2}\n")
        bad = d / "models.yaml"
    with pytest.raises(InputError, match=match) as e:
        load_user_models(d, warn=lambda m: None)
    assert e.value.path == bad


def test_cli_end_to_end_and_bad_input(models_dir, tmp_path):
    from sphpose_cli.cli.main import app

    runner = CliRunner()
    out = tmp_path / "cli"
    r = runner.invoke(app, ["prepare", "synthetic", "--out", str(out), "--limit-frames", "2", "--limit-scenes", "1",
                            "--seed", "3"])
    assert r.exit_code == 0, r.output
    assert "rendered" in r.output and (out / "dataset.json").is_file()
    r = runner.invoke(app, ["prepare", "synthetic", "--out", str(out), "--limit-frames", "2", "--limit-scenes", "1",
                            "--seed", "3"])
    assert r.exit_code == 0 and "already complete" in r.output
    r = runner.invoke(app, ["prepare", "synthetic", "--out", str(out), "--seed", "4"])
    assert r.exit_code == 2 and "different synthetic dataset" in r.output
    (models_dir / "duck.obj").write_bytes(np.random.default_rng(1).bytes(3000))
    bad_out = tmp_path / "bad"
    r = runner.invoke(app, ["prepare", "synthetic", "--out", str(bad_out), "--models", str(models_dir)])
    assert r.exit_code == 2 and "duck.obj" in r.stderr and "not a valid OBJ" in r.stderr, r.output
    lines = r.stderr.strip().splitlines()  # a unit-guess warning may come first; one error line, last
    assert lines[-1].startswith("sphpose: error:") and sum("error" in ln for ln in lines) == 1
    assert not bad_out.exists()


@pytest.mark.parametrize("missing", ["mtl", "texture"])
def test_missing_material_or_texture_loads_with_a_default_colour(tmp_path, missing):
    d = tmp_path / "m"
    d.mkdir()
    write_obj(d, "lego")  # as pybullet ships lego/lego.obj without its lego.mtl
    (d / ("lego.mtl" if missing == "mtl" else "lego.png")).unlink()
    warnings = []
    (mesh,) = load_user_models(d, warn=warnings.append)
    assert len(mesh.faces) == 12
    assert mesh.texture is None or np.ptp(mesh.texture.reshape(-1, 3), axis=0).max() == 0  # one colour
    gone = "lego.mtl" if missing == "mtl" else "lego.png"
    assert any(gone in w and "missing" in w and "colour" in w for w in warnings), warnings


def test_missing_texture_renders_through_the_cli(tmp_path):
    from sphpose_cli.cli.main import app

    d = tmp_path / "m"
    d.mkdir()
    write_obj(d, "lego", half=4.0)
    (d / "lego.mtl").unlink()
    r = CliRunner().invoke(app, ["prepare", "synthetic", "--out", str(tmp_path / "o"), "--models", str(d),
                                 "--limit-frames", "1", "--limit-scenes", "1"])
    assert r.exit_code == 0, r.output
    assert "lego.mtl" in r.stderr and "default colour" in r.stderr


def test_stl_and_glb_load(tmp_path):
    import trimesh

    tm = trimesh.Trimesh(CUBE_V * 0.05, CUBE_F, process=False)
    tm.export(tmp_path / "c.stl")
    tm.export(tmp_path / "c.glb")
    for name in ("c.stl", "c.glb"):
        m = load_user_mesh(tmp_path / name, {"unit": "m"})
        assert len(m.faces) == 12 and np.allclose(np.abs(m.vertices).max(), 0.05, atol=1e-6)
