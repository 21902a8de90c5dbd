"""One detected object of :meth:`~sphpose_cli.model.network.PoseNet.predict` (a plain record)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: the per-object stage's timing keys, in order (``Detection.timings``)
STAGES = ("segmentation", "spherical", "sampling_matching", "gcn", "voting_fitting")


@dataclass
class Detection:
    """One detected object: pose, coarse rotation, mask and stage timings.

    obj_id: BOP id; score: mean class probability on the mask (1.0 for oracle masks; with the
    class head, ``model.crop_classify``, the posterior of its class assignment);
    R_m2c (3, 3), t_m2c (3,) metres; R_coarse (3, 3) the rotation head's (or baseline's) coarse
    rotation; mask (H, W) bool; timings: seconds per stage (:data:`STAGES`): ``segmentation``
    is the image's (shared by its detections), the others are this object's share.
    """

    obj_id: int
    score: float
    R_m2c: np.ndarray
    t_m2c: np.ndarray
    R_coarse: np.ndarray
    mask: np.ndarray
    timings: dict = field(default_factory=dict)
