"""Validation at marks of the training clock (``train.val_minutes``; ours, issue #13).

The learning curve's x axis is training time, and a run's first minutes (the object phase) hold
no epoch end: a run that should be scored at 5, 15, 30, 60 and 120 minutes validates when its
clock (wall minutes, validation excluded, summed over resumes) first passes each mark, wherever
the loop is. Under torch.distributed, rank 0's clock decides for every rank.
"""

from __future__ import annotations

from sphpose_cli.engine import distributed as D
from sphpose_cli.engine.logging import write_learning_curve
from sphpose_cli.engine.validate import validate


class TimedValidation:
    """The marks still ahead of a run.

    Args:
        marks: increasing minutes (``train.val_minutes``).
        start_min: the clock at the (re)start; marks at or before it are not validated again.
    """

    def __init__(self, marks, start_min: float = 0.0):
        self.marks = [float(m) for m in marks if float(m) > start_min]

    def due(self, minutes: float, info: D.DistInfo) -> float | None:
        """The latest mark passed by ``minutes`` (rank 0's) and not validated yet, else None;
        every mark up to it is then done (one validation covers marks passed together)."""
        if not self.marks:
            return None
        passed = [m for m in self.marks if m <= minutes]
        mark = D.broadcast_object(passed[-1] if passed else None, info)
        if mark is not None:
            self.marks = [m for m in self.marks if m > mark]
        return mark

    def maybe_validate(self, tr, object_step: int = 0) -> float | None:
        """For the trainer ``tr`` (``engine/train.py``): once its clock passes the next mark,
        validate, log an ``{"event": "val", ...}`` record (the learning curve's row; training
        time as of the mark's check) and rewrite the curve; then back to training mode and the
        clock restarted (validation is not training time). Returns the mark validated, or None."""
        tr.clock.tick()
        mark = self.due(tr.clock.wall_s / 60, tr.info)
        if mark is None:
            return None
        metrics = {}
        if tr.info.is_main:
            metrics = validate(tr.model, tr.ds, tr.val_frames, tr.meta, tr.cfg, tr.device,
                               tr.out / "val" / f"min_{mark:g}", jobs=tr.val_jobs)
        metrics = D.broadcast_object(metrics, tr.info)
        tr.log.write({"event": "val", "mark_min": mark, "epoch": tr.epoch, "global_step": tr.global_step,
                      "object_step": object_step, "train_min": tr.clock.wall_s / 60,
                      "train_cpu_min": tr.clock.cpu_s / 60, **metrics})
        if tr.info.is_main:
            write_learning_curve(tr.log.path, tr.out / "learning_curve.csv", tr.out / "learning_curve.png")
        tr.clock.mark()
        tr.model.train()
        return mark
