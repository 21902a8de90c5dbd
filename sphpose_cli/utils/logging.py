"""Quiet third-party libraries so that a fault is reported by sphpose's one line only.

OpenCV logs warnings of its own to stderr (``[ WARN:0@0.020] ... imread_(...)`` for a missing
file) before the caller can report the problem; sphpose checks files and return values itself,
so the CLI turns OpenCV's logging off (:func:`quiet_third_party`). ``OPENCV_LOG_LEVEL`` is read
when cv2 is imported (also by worker processes, which inherit the environment); a cv2 already
imported is told with ``cv2.setLogLevel``. A user's own ``OPENCV_LOG_LEVEL`` is kept.
"""

from __future__ import annotations

import os
import sys


def quiet_third_party() -> None:
    """Silence OpenCV's own log output (see the module docstring)."""
    os.environ.setdefault("OPENCV_LOG_LEVEL", "SILENT")
    cv2 = sys.modules.get("cv2")
    if cv2 is not None and os.environ["OPENCV_LOG_LEVEL"] == "SILENT" and hasattr(cv2, "setLogLevel"):
        cv2.setLogLevel(0)  # cv2.utils.logging.LOG_LEVEL_SILENT
