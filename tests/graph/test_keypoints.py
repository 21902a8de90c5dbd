"""FPS keypoints + centre, seeded, and their JSON (mm) round trip."""

import json

import numpy as np
import pytest

from sphpose_cli.errors import InputError
from sphpose_cli.model.graph.keypoints import (bbox_centre, farthest_point_sampling,
                                               load_keypoints, object_keypoints, save_keypoints)


def test_fps_hand_example_on_a_line():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [10, 0, 0], [4, 0, 0]])

    class FixedStart:
        def integers(self, n):
            return 1

    idx = farthest_point_sampling(pts, 3, FixedStart())
    # start x=1 → farthest x=10 (index 3); min distances to {1, 10}: x=0: 1, x=2: 1, x=4: 3
    assert idx.tolist() == [1, 3, 4]


def test_fps_seeded_and_spread():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3))
    a = object_keypoints(pts, 8, seed=3)
    b = object_keypoints(pts, 8, seed=3)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (9, 3)
    np.testing.assert_allclose(a[-1], bbox_centre(pts))
    fps = a[:8]
    d = np.linalg.norm(fps[:, None] - fps[None], axis=-1)
    assert d[np.triu_indices(8, 1)].min() > 0.5 * np.median(np.linalg.norm(pts, axis=1))


def test_round_trip_in_mm(tmp_path):
    kps = {1: np.arange(27, dtype=float).reshape(9, 3) * 0.001 + 0.1234567,
           12: -np.ones((9, 3)) * 0.05}
    path = tmp_path / "models" / "sphpose_keypoints.json"
    save_keypoints(path, kps)
    raw = json.loads(path.read_text())
    assert raw["unit"] == "mm" and raw["num_fps"] == 8
    assert raw["objects"]["12"][0] == [-50.0, -50.0, -50.0]
    back = load_keypoints(path)
    assert sorted(back) == [1, 12]
    for k in kps:
        np.testing.assert_allclose(back[k], kps[k], atol=1e-9)


def test_load_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_keypoints(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"unit": "m", "objects": {}}')
    with pytest.raises(InputError, match="unit"):
        load_keypoints(bad)
    bad.write_text('{"unit": "mm", "num_fps": 8, "objects": {"1": [[1, 2, 3]]}}')
    with pytest.raises(InputError, match="object 1"):
        load_keypoints(bad)
    bad.write_text("{not json")
    with pytest.raises(InputError, match=r"bad.json:1: invalid JSON"):
        load_keypoints(bad)
