"""The ``loss`` section of the config tree: the loss weights and the rotation targets.

Defaults are the paper's (PVN3D's weights where the paper gives none); ``__post_init__`` checks every value
(:mod:`sphpose_cli.config.checks`), raising :class:`SphposeError` that names the dotted key.
"""

from __future__ import annotations

from dataclasses import dataclass

from sphpose_cli.config import checks as check
from sphpose_cli.config.sections import Section

#: ``loss.sym_target`` values
SYM_TARGETS = ("none", "canonical", "orbit")


@dataclass
class LossConfig(Section):
    """Loss weights (PVN3D: seg 2, keypoints 1), each ≥ 0. Chamfer, keypoint and parameter losses
    are in object diameters, the spherical loss is a cross-entropy (nats).

    Rotation targets (ours, issue #13; defaults = the paper's: GT pose as given, one-hot CE):
    sym_target: ``none`` | ``canonical`` (the GT pose replaced by the member of its symmetry orbit
        whose allocentric rotation is closest to the identity, for the CE and the keypoint
        targets) | ``orbit`` (CE over all of the orbit's cells, canonical keypoint targets);
        ``model/symmetry.py``. sym_steps: continuous symmetries discretised to this many angles
        for the orbit (≥ 1). sph_soft_sigma_deg: > 0: CE against a Gaussian (sigma, degrees) over
        the geodesic distance of every cell to the target (orbit: the nearest member); 0: one-hot.
    seg_dice: weight of a soft Dice loss (1 − Dice, mean over the object classes present in the
        batch) added to the segmentation CE inside ``w_seg`` (ours, issue #13; 0 = the paper's CE):
        per-pixel CE lets large background areas outweigh a small object's pixels.
    seg_topk: the fraction of each batch's pixels, those of the largest CE, that the segmentation's CE is
        averaged over (Panoptic-DeepLab's hard-pixel mining, its 0.2; ours, issue #13; 1 = every pixel, the
        paper's): the pixels already right stop diluting the gradient of the objects still missed.
    w_trans: weight of an L1 loss on the baseline head's translation alone (diameters; ours,
        issue #13; 0 = off, the paper's): its point loss mixes the translation with a rotation
        error that stays large for the asymmetric objects, and the keypoints are anchored on it.
    w_field: weight of the centre field's L1 offset loss (diameters; ``model.centre_field``).
    w_cls: weight of the class head's cross-entropy (nats; ``model.crop_classify``).
    w_offset: weight of the centre offsets' L1 loss (image widths; ``seg.centre_offsets``).
    w_mask: weight of the mask refiner's binary cross-entropy (nats; ``model.mask_refiner``).
    mask_from_seg: the probability that a ground-truth object's refiner input is one of the segmentation's
        own candidates on it (a component mostly on that object, touching neighbours' spill included) instead
        of its cut mask (ours, issue #13; 0 = cut masks only, session 29's).
    """

    SECTION = "loss"

    w_seg: float = 2.0
    w_sph: float = 1.0
    w_cd: float = 1.0
    w_kp: float = 1.0
    w_param: float = 1.0
    sym_target: str = "none"
    sym_steps: int = 36
    sph_soft_sigma_deg: float = 0.0
    seg_dice: float = 0.0
    seg_topk: float = 1.0
    w_trans: float = 0.0
    w_field: float = 1.0
    w_cls: float = 1.0
    w_offset: float = 1.0
    w_mask: float = 1.0
    mask_from_seg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("w_seg", "w_sph", "w_cd", "w_kp", "w_param", "sph_soft_sigma_deg", "seg_dice", "w_trans",
                     "w_field", "w_cls", "w_offset", "w_mask"):
            check.at_least(self.key(name), getattr(self, name), 0, integer=False)
        check.one_of(self.key("sym_target"), self.sym_target, SYM_TARGETS)
        check.at_least(self.key("sym_steps"), self.sym_steps, 1)
        check.fraction(self.key("mask_from_seg"), self.mask_from_seg)
        check.positive(self.key("seg_topk"), self.seg_topk)
        check.fraction(self.key("seg_topk"), self.seg_topk)
