"""Value rules of the config tree: each raises :class:`SphposeError` naming the dotted key.

Every message reads ``config: <section>.<field> <rule>, got <value>``, e.g.
``config: train.lr must be > 0, got -1``. The section dataclasses call these from
``__post_init__``, so a value is checked however the tree is built (profile, file, ``--set``,
a run's ``config.json``, or directly in Python).
"""

from __future__ import annotations

import math
import re

from sphpose_cli.errors import SphposeError


def _show(value) -> str:
    if isinstance(value, float) and math.isfinite(value):
        return f"{value:g}"
    return repr(value)


def bad(key: str, rule: str, value) -> SphposeError:
    """The error of ``key`` breaking ``rule`` (``"must be > 0"``)."""
    return SphposeError(f"config: {key} {rule}, got {_show(value)}")


def number(key: str, value, integer: bool = False):
    """``value`` itself when it is a finite int (``integer``) or real number, else raise."""
    ok_type = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, ok_type):
        raise bad(key, "must be an integer" if integer else "must be a number", value)
    if not integer and not math.isfinite(value):
        raise bad(key, "must be a finite number", value)
    return value


def at_least(key: str, value, low, integer: bool = True) -> None:
    """``value >= low``."""
    if number(key, value, integer) < low:
        raise bad(key, f"must be >= {low}", value)


def positive(key: str, value, integer: bool = False) -> None:
    """``value > 0``."""
    if number(key, value, integer) <= 0:
        raise bad(key, "must be > 0", value)


def fraction(key: str, value, open_top: bool = False) -> None:
    """``value`` in [0, 1] (a probability or a visible fraction); [0, 1) with ``open_top``."""
    v = number(key, value)
    if v < 0 or v > 1 or (open_top and v == 1):
        raise bad(key, "must be in [0, 1)" if open_top else "must be in [0, 1]", value)


def one_of(key: str, value, allowed: tuple) -> None:
    """``value`` is one of ``allowed``."""
    if isinstance(value, bool) or value not in allowed:
        raise bad(key, f"must be one of {', '.join(map(str, allowed))}", value)


def flag(key: str, value) -> None:
    """``value`` is a bool."""
    if not isinstance(value, bool):
        raise bad(key, "must be true or false", value)


def sizes(key: str, values, length: int | None = None, low: int = 1) -> None:
    """A tuple of integers ``>= low`` (``length`` of them when given, else at least one)."""
    if not isinstance(values, tuple) or (length is not None and len(values) != length) or not values:
        n = f"{length} integers" if length is not None else "a non-empty list of integers"
        raise bad(key, f"must be {n}", values)
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise bad(key, f"entries must be integers >= {low}", values)


# torch.device strings this tool can run on: a device type, optionally ``:index``. Checked as
# text only (no CUDA initialisation); whether the device exists is the engine's check.
_DEVICE = re.compile(r"cpu|cuda(:\d+)?")


def check_device(value: str, key: str = "--device") -> str:
    """``value`` when it is ``cpu``, ``cuda`` or ``cuda:N``, else raise (the devices the engine
    runs on; whether that GPU exists is ``engine.distributed.check_device``'s question).

    Raises:
        SphposeError: ``--device must be cpu, cuda or cuda:N, got 'tpu'``.
    """
    if not isinstance(value, str) or not _DEVICE.fullmatch(value):
        raise SphposeError(f"{key} must be cpu, cuda or cuda:N, got {value!r}")
    return value
