"""Model frames of other methods' result files vs the dataset's (issue 15, class 10).

PoseCNN and DenseFusion result folders hold poses of the **original YCB-Video models**
(``models/<class>/points.xyz``). BOP's ``ycbv`` re-centred those models by a per-object vector v
(mm): ``p_bop = 1000·p_orig + v``, so the same physical pose is ``t_bop = 1000·t_orig − R·v``
with R unchanged (``../shared/specs/datasets.md`` §4). Scoring original-frame poses against BOP
models without that shift moves every point by R·v (5.1 mm on the cracker box).

:func:`to_dataset_frame` applies the shift when the dataset is in BOP's ``ycbv`` frame and knows
each object's v (``dataset.json`` ``stats.ycbv_offset_mm``, which ``sphpose prepare ycb``
writes), passes the poses through when the dataset keeps the original frames, and otherwise
refuses in one line: never a silently shifted score.
"""

from __future__ import annotations

import numpy as np

from sphpose_cli.errors import InputError
from sphpose_cli.eval.predictions import PosePrediction

#: Result formats whose poses are in the original YCB-Video model frames.
ORIGINAL_YCB_FORMATS = ("posecnn", "densefusion")


def dataset_frame(ds) -> str:
    """``"bop_ycbv"``, ``"original_ycb"`` or ``"other"``, from the dataset's manifest."""
    man = ds.manifest
    if man is None:
        return "other"
    text = (man.model_frame or "").lower()
    if text.startswith("bop 'ycbv' frame") or (man.name == "ycbv" and "original" not in text):
        return "bop_ycbv"
    if text.startswith("original ycb-video model frame"):
        return "original_ycb"
    return "other"


def ycbv_offsets_m(ds) -> dict[int, np.ndarray] | None:
    """{obj_id: v (3,) metres} from ``stats.ycbv_offset_mm`` of the manifest, or None."""
    raw = (ds.manifest.stats or {}).get("ycbv_offset_mm") if ds.manifest else None
    if not raw:
        return None
    try:
        return {int(k): np.asarray(v, dtype=np.float64).reshape(3) / 1000.0 for k, v in raw.items()}
    except (TypeError, ValueError, AttributeError):
        raise InputError(ds.root / "dataset.json", "stats.ycbv_offset_mm must map obj_id to [vx, vy, vz] mm") from None


def to_dataset_frame(ds, preds: list[PosePrediction], fmt: str) -> tuple[list[PosePrediction], str]:
    """Predictions of format ``fmt`` in the dataset's model frames, and a note of what was done.

    Raises:
        InputError: original-frame results against a BOP ``ycbv`` dataset without offsets.
    """
    if fmt not in ORIGINAL_YCB_FORMATS or dataset_frame(ds) != "bop_ycbv":
        return preds, "none"
    offsets = ycbv_offsets_m(ds)
    if offsets is None:
        raise InputError(ds.root / "dataset.json",
                         f"--format {fmt} poses are in the original YCB-Video model frames, but this dataset is "
                         "in BOP's re-centred 'ycbv' frames and records no per-object offset "
                         "(stats.ycbv_offset_mm); scoring would shift every pose by R*v. Score against a "
                         "`sphpose prepare ycb` conversion of YCB_Video_Dataset instead")
    missing = sorted({p.obj_id for p in preds} - set(offsets))
    if missing:
        raise InputError(ds.root / "dataset.json", f"stats.ycbv_offset_mm has no offset for obj_id {missing[0]}")
    out = [PosePrediction(p.scene_id, p.im_id, p.obj_id, p.score, p.R_m2c,
                          np.asarray(p.t_m2c, np.float64) - np.asarray(p.R_m2c, np.float64) @ offsets[p.obj_id],
                          p.time_s) for p in preds]
    return out, "original YCB-Video frames shifted to BOP ycbv (t_bop = t_orig - R*v)"
