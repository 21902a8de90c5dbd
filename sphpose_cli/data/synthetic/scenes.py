"""Scene sampling: objects resting on a table, a look-at camera, lights, sensor noise.

World frame: the table is the plane z = 0, z up, metres. Each object gets a uniformly random
rotation (so every view of it occurs) and is lowered until its lowest vertex touches the
table; positions are drawn in a disc with non-overlapping footprint circles, so objects stand
close and hide each other from low cameras. The camera looks at the arrangement from a random
azimuth, elevation and distance, with a small roll. Poses: ``x_c = R_w2c @ x_w + t_w2c``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sphpose_cli.data.synthetic.mesh import Mesh
from sphpose_cli.data.synthetic.render import Light


@dataclass
class Placement:
    """Object ``index`` (into the object list) at R_m2w (3, 3), t_m2w (3,) metres."""

    index: int
    R_m2w: np.ndarray
    t_m2w: np.ndarray


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform random rotation (3, 3) (Shoemake's quaternion method)."""
    u1, u2, u3 = rng.random(3)
    q = np.array([np.sqrt(u1) * np.cos(2 * np.pi * u3), np.sqrt(1 - u1) * np.sin(2 * np.pi * u2),
                  np.sqrt(1 - u1) * np.cos(2 * np.pi * u2), np.sqrt(u1) * np.sin(2 * np.pi * u3)])
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def sample_arrangement(rng: np.random.Generator, meshes: list[Mesh], n_range: tuple[int, int],
                       radius_m: float = 0.16, tries: int = 200) -> list[Placement]:
    """3-6 distinct objects on the table (footprints may touch, never overlap)."""
    lo, hi = n_range
    n = int(rng.integers(min(lo, len(meshes)), min(hi, len(meshes)) + 1))
    chosen = rng.permutation(len(meshes))[:n]
    out, circles = [], []
    for idx in sorted(int(i) for i in chosen):
        R = random_rotation(rng)
        v = meshes[idx].vertices @ R.T
        c_xy = (v[:, :2].max(0) + v[:, :2].min(0)) / 2
        r = float(np.linalg.norm(v[:, :2] - c_xy, axis=1).max()) * 0.85
        for _ in range(tries):
            p = rng.uniform(-radius_m, radius_m, 2)
            if np.linalg.norm(p) > radius_m:
                continue
            if all(np.linalg.norm(p - q) >= r + rq for q, rq in circles):
                break
        else:
            continue  # no room: leave this object out
        circles.append((p, r))
        t = np.array([p[0] - c_xy[0], p[1] - c_xy[1], -v[:, 2].min()])
        out.append(Placement(idx, R, t))
    return out


def look_at(eye: np.ndarray, target: np.ndarray, roll: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera (R_w2c (3, 3), t_w2c (3,)) of an OpenCV camera at ``eye`` looking at ``target``.

    Camera z points at the target, x is horizontal (right), y points down in the image.
    """
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0, 0])
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    c, s = np.cos(roll), np.sin(roll)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ R
    return R, -R @ eye


def sample_camera(rng: np.random.Generator, distance_m: tuple[float, float],
                  elevation_deg: tuple[float, float], target_jitter_m: float = 0.05):
    """A random look-at camera around the origin: (R_w2c, t_w2c)."""
    d = rng.uniform(*distance_m)
    el = np.deg2rad(rng.uniform(*elevation_deg))
    az = rng.uniform(0, 2 * np.pi)
    eye = d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    target = np.array([*rng.uniform(-target_jitter_m, target_jitter_m, 2), 0.03])
    return look_at(eye, target, roll=np.deg2rad(rng.uniform(-10, 10)))


def sample_light(rng: np.random.Generator) -> Light:
    """Random directional light (camera frame, from the camera's side), tint, ambient, specular."""
    d = np.array([rng.uniform(-1, 1), rng.uniform(-1, 0.3), -rng.uniform(0.3, 1.0)])
    return Light(direction=d / np.linalg.norm(d), color=rng.uniform(0.75, 1.1, 3) * rng.uniform(0.6, 1.0),
                 ambient=float(rng.uniform(0.2, 0.5)), specular=float(rng.uniform(0.0, 0.4)))


def plane_mesh(texture: np.ndarray, half_size_m: float = 1.0, tiles: float = 4.0) -> Mesh:
    """The table: a square z = 0 of side 2*half_size_m with a tiled texture."""
    s = half_size_m
    v = np.array([[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0]], dtype=np.float64)
    uv = np.array([[0, 0], [tiles, 0], [tiles, tiles], [0, tiles]], dtype=np.float64)
    return Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]), None, uv, texture, "table")


def depth_noise(rng: np.random.Generator, depth_m: np.ndarray) -> np.ndarray:
    """Sensor-like depth: axial noise sigma(z) = 1.2 mm + 1.9 mm (z - 0.4 m)^2 / m^2 (Kinect-v1
    model of Nguyen et al. 2012), dropped pixels at depth edges and a few hole blobs.

    Args: depth_m (H, W) float32 metres, 0 = no return. Returns a new (H, W) float32 array.
    """
    import cv2

    d = depth_m.astype(np.float32).copy()
    valid = d > 0
    sigma = 0.0012 + 0.0019 * (d - 0.4) ** 2
    d[valid] += (rng.standard_normal(int(valid.sum())) * sigma[valid]).astype(np.float32)
    # edges: a depth jump > 2 cm to a 4-neighbour (or to no return) drops the pixel with p = 0.5
    pad = np.pad(depth_m, 1, mode="edge")
    jump = np.zeros_like(valid)
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        jump |= np.abs(pad[dy:dy + d.shape[0], dx:dx + d.shape[1]] - depth_m) > 0.02
    d[jump & (rng.random(d.shape) < 0.5)] = 0
    holes = np.zeros(d.shape, np.uint8)
    h, w = d.shape
    for _ in range(int(rng.integers(0, 4))):
        cv2.ellipse(holes, (int(rng.integers(0, w)), int(rng.integers(0, h))),
                    (int(rng.integers(1, max(2, w // 20))), int(rng.integers(1, max(2, h // 20)))),
                    float(rng.uniform(0, 180)), 0, 360, 1, -1)
    d[holes > 0] = 0
    d[d < 0] = 0
    return d


def rgb_noise(rng: np.random.Generator, rgb: np.ndarray, sigma: float = 2.0) -> np.ndarray:
    """Gaussian pixel noise on (H, W, 3) uint8, clipped."""
    n = rng.standard_normal(rgb.shape).astype(np.float32) * sigma
    return np.clip(rgb.astype(np.float32) + n, 0, 255).astype(np.uint8)
