"""What a user hands the environments, checked the way Gymnasium's own envs and spaces check it:
a ``TypeError`` for a value of the wrong kind, a ``ValueError`` for a wrong value, each one line
naming what is expected, raised before anything changes.

Python's and numpy's own errors for these (``AttributeError: 'str' object has no attribute
'get'``, a NaN pose driven silently, a complex action cast to its real part) say nothing of the
argument that caused them."""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from linefollow.world.track import Pose, Track

# Action dtypes that reach the action modes' own checks ("b" and "f" are refused there for the
# discrete modes, with their message); complex, text and objects are no actions at all.
_ACTION_KINDS = "biuf"


def _is_whole(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def whole(name: str, value: Any, lo: int, none_ok: bool = False) -> int | None:
    """``value`` as an int >= ``lo`` (None when ``none_ok``): 2.5, "4" and True are refused,
    not truncated or converted."""
    if value is None and none_ok:
        return None
    if not _is_whole(value):
        also = " or None" if none_ok else ""
        raise TypeError(f"{name} must be an integer{also}, not {value!r}")
    if value < lo:
        raise ValueError(f"{name} must be at least {lo}, not {value}")
    return int(value)


def finite(name: str, value: Any, positive: bool = False) -> float:
    """``value`` as a finite float that is >= 0 (> 0 when ``positive``)."""
    if not _is_real(value):
        raise TypeError(f"{name} must be a real number, not {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        bound = "positive" if positive else "non-negative"
        raise ValueError(f"{name} must be a finite {bound} number, not {value}")
    return value


def flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, not {value!r}")
    return bool(value)


def instance(name: str, value: Any, cls: type) -> Any:
    """``value`` when it is a ``cls`` or None (the default); a TypeError naming ``cls`` else."""
    if value is not None and not isinstance(value, cls):
        raise TypeError(f"{name} must be a {cls.__module__}.{cls.__name__} or None, "
                        f"not {type(value).__name__}")
    return value


def track(value: Any) -> str | Track:
    """A track's name or file (``str`` or ``os.PathLike``) or a ``Track``."""
    if isinstance(value, (str, Track)):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"track must be a track's name, a PNG file or a track.Track, not {value!r}")


def reset_options(options: Any, allowed: tuple[str, ...]) -> dict:
    """``reset(options=...)`` as a dict of the keys ``allowed`` (None: no options)."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict (or None), not {type(options).__name__}")
    unknown = [k for k in options if k not in allowed]
    if unknown:
        raise ValueError(f"unknown reset option(s) {', '.join(map(repr, unknown))}; "
                         f"the options are {', '.join(map(repr, allowed))}")
    return dict(options)


def pose(value: Any) -> Pose | None:
    """``options["pose"]``: a ``Pose`` or (x, y, yaw), three finite numbers [m, m, rad]."""
    if value is None:
        return None
    if isinstance(value, Pose):
        xyz, name = (value.x, value.y, value.yaw), value.name
    else:
        xyz, name = value, "given"
    what = "options['pose'] must be (x, y, yaw), three finite numbers [m, m, rad]"
    try:
        x, y, yaw = xyz
    except (TypeError, ValueError):
        raise TypeError(f"{what}, not {value!r}") from None
    if not all(_is_real(v) for v in (x, y, yaw)):
        raise TypeError(f"{what}, not {value!r}")
    x, y, yaw = float(x), float(y), float(yaw)
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise ValueError(f"{what}, not {value!r}")
    return Pose(x, y, yaw, name)


def action_array(action: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``action`` as an array of real numbers of ``shape`` (the action modes check the rest):
    a TypeError for complex numbers or text, a ValueError for another shape. ``what`` says
    what the action must be ("action must be in Discrete(7)")."""
    if type(action) is np.ndarray:      # the batched envs' every step: no conversion
        a = action
    else:
        try:
            a = np.asarray(action)
        except ValueError:      # a ragged list
            raise ValueError(f"{what}, not {_short(action)}") from None
    if a.dtype.kind not in _ACTION_KINDS:
        raise TypeError(f"{what}: real numbers, not {a.dtype} ({_short(action)})")
    if a.shape != shape:
        raise ValueError(f"{what}: shape {shape}, not {a.shape}")
    return a


def _short(value: Any) -> str:
    """``repr(value)`` on one line, at most 60 characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."
