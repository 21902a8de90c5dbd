"""Size profiles of ``sphpose prepare synthetic``: image size, K, object set, frame counts.

The scene geometry (table, camera distances 0.5-1.0 m) is the same in every profile; only the
image size and K (YCB-Video's K, scaled) change, so objects cover the same fraction of the view.

| profile | image   | objects | train_pbr frames     | test frames       |
|---------|---------|---------|----------------------|-------------------|
| mini    | 160x120 | 6       | 8 scenes x 50 = 400  | 2 x 25 = 50       |
| small   | 320x240 | 8       | 30 x 100 = 3000      | 6 x 50 = 300      |
| paper   | 640x480 | 8       | 40 x 500 = 20000     | 12 x 250 = 3000   |
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# YCB-Video's camera (camera_uw), 640 x 480
YCBV_FX, YCBV_FY, YCBV_CX, YCBV_CY = 1066.778, 1067.487, 312.9869, 241.3109
ALL_OBJECTS = ["bowl", "can", "block", "foam_brick", "clamp", "print_box", "drill", "mug"]
MINI_OBJECTS = ["bowl", "foam_brick", "clamp", "print_box", "drill", "mug"]


def scaled_ycbv_K(scale: float) -> np.ndarray:
    """YCB-Video's K for an image scaled by ``scale`` (pixel centres at integers: c' = (c+0.5)s-0.5)."""
    return np.array([[YCBV_FX * scale, 0.0, (YCBV_CX + 0.5) * scale - 0.5],
                     [0.0, YCBV_FY * scale, (YCBV_CY + 0.5) * scale - 0.5],
                     [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class SyntheticProfile:
    """One profile. ``views_per_arrangement``: frames sharing one object arrangement."""

    name: str
    width: int
    height: int
    scale: float
    objects: tuple[str, ...]
    train_scenes: int
    train_frames: int  # per scene
    test_scenes: int
    test_frames: int  # per scene
    views_per_arrangement: int = 5
    objects_per_frame: tuple[int, int] = (3, 6)
    cam_distance_m: tuple[float, float] = (0.5, 1.0)
    cam_elevation_deg: tuple[float, float] = (15.0, 80.0)
    depth_scale: float = 0.1  # mm per raw unit (YCB-Video's)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsics, pixels."""
        return scaled_ycbv_K(self.scale)


PROFILES = {
    "mini": SyntheticProfile("mini", 160, 120, 0.25, tuple(MINI_OBJECTS), 8, 50, 2, 25),
    "small": SyntheticProfile("small", 320, 240, 0.5, tuple(ALL_OBJECTS), 30, 100, 6, 50),
    "paper": SyntheticProfile("paper", 640, 480, 1.0, tuple(ALL_OBJECTS), 40, 500, 12, 250),
}


def get_profile(name: str) -> SyntheticProfile:
    from sphpose_cli.errors import SphposeError

    if name not in PROFILES:
        raise SphposeError(f"unknown profile {name!r} (choose from {', '.join(PROFILES)})")
    return PROFILES[name]
