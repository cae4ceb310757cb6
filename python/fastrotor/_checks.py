"""Argument checks shared by the public API: each names the argument, the expected and the
received value."""

from __future__ import annotations

import decimal
import math
import numbers
from typing import Any

import numpy as np


def real(name: str, value: Any) -> float:
    """A real number (not a bool), as float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    return float(value)


#: The largest integer argument the Rust core takes (i64::MAX).
MAX_INT = 2**63 - 1


def integer(name: str, value: Any, minimum: int | None = None) -> int:
    """An integer (not a bool), optionally >= minimum."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {number(value)}")
    if value > MAX_INT:
        raise ValueError(f"{name} must be an int <= {MAX_INT}, got {number(value)}")
    return value


def seed(name: str, value: Any) -> int | None:
    """``value`` when it is None or an int >= 0 of any size (what NumPy's ``SeedSequence`` and
    Gymnasium's seeding take), else a ``TypeError`` / ``ValueError`` naming ``name``."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be None or an int >= 0, got {type(value).__name__} {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be None or an int >= 0, got {number(value)}")
    return int(value)


def number(value: Any) -> str:
    """A number for a message, ``%.6g``-like: floats as ``%.6g``, integers of more than 12
    digits in scientific form (a 301-digit integer prints as ``1.000000e+300``)."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        v = int(value)
        return str(v) if abs(v) < 10**12 else format(decimal.Decimal(v), ".6e")
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return f"{float(value):.6g}"
    return repr(value)


def finite(name: str, value: float) -> float:
    """``value`` when it is finite, else a ``ValueError`` naming ``name``."""
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def steps_covering(duration: Any, period: float, what: str) -> int:
    """The number of periods of ``period`` s (``what``, e.g. ``"dt = 0.01 s"``) covering
    ``duration`` s: a ``ValueError`` naming ``duration`` unless it is a finite, non-negative
    multiple whose count fits the core's integers."""
    d = real("duration", duration)
    ratio = d / period if math.isfinite(d) else math.nan
    if not (math.isfinite(ratio) and 0 <= ratio <= MAX_INT):
        raise ValueError(
            f"duration must be a finite, non-negative multiple of {what} (at most {MAX_INT} of them), got {number(d)}"
        )
    n = round(ratio)
    if abs(n * period - d) > 1e-9 * max(1.0, abs(d)):
        raise ValueError(f"duration must be a non-negative multiple of {what}, got {number(d)}")
    return n


def string(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a str, got {type(value).__name__} {value!r}")
    return value


def boolean(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool, got {type(value).__name__} {value!r}")
    return bool(value)


def held_speeds(name: str, value: Any) -> np.ndarray:
    """:func:`floats` with ``copy=False``, except that a float64 (B, N, n) array that is the
    ``transpose(1, 0, 2)`` of a C-contiguous (N, B, n) one (time-major: a step's rows of all
    trajectories side by side) is returned as it is, for the core to read in place."""
    if (
        isinstance(value, np.ndarray)
        and value.dtype == np.float64
        and value.ndim == 3
        and value.flags.aligned
        and value.transpose(1, 0, 2).flags.c_contiguous
    ):
        return value
    return floats(name, value, copy=False)


def floats(name: str, value: Any, copy: bool = True) -> np.ndarray:
    """A float64 C-contiguous copy of an array-like of real numbers; with ``copy=False`` the
    argument itself when it already is one (for callers that only read it)."""
    if value is None or isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be an array of real numbers, got {type(value).__name__} {value!r}")
    try:
        complex_valued = np.iscomplexobj(value)
    except ValueError:  # ragged: reported below
        complex_valued = False
    if complex_valued:
        raise TypeError(f"{name} must be real-valued, got a complex array")
    try:
        arr = np.array(value, dtype=np.float64, order="C", copy=True if copy else None)
    except ValueError as exc:
        if "inhomogeneous" in str(exc):
            raise ValueError(
                f"{name} must be a rectangular array (equal lengths along each axis), got ragged nested sequences"
            ) from None
        raise TypeError(f"{name} must be an array of real numbers, got {type(value).__name__}: {exc}") from None
    except TypeError as exc:
        raise TypeError(f"{name} must be an array of real numbers, got {type(value).__name__}: {exc}") from None
    if arr.dtype.kind != "f":  # pragma: no cover - np.array(dtype=float64) guarantees it
        raise TypeError(f"{name} must be real-valued, got dtype {arr.dtype}")
    return arr


def finite_result(out: Any, arguments: str) -> np.ndarray:
    """``out`` as an array when every entry is finite, else a ``ValueError`` naming the
    ``arguments`` that produced it (non-finite, or so large that the result overflows)."""
    arr = np.asarray(out)
    if not np.isfinite(arr).all():
        at = np.argwhere(~np.isfinite(arr))[0].tolist()
        raise ValueError(
            f"{arguments} must be finite and small enough for a finite result, got a non-finite result at index {at}"
        )
    return arr


def shape_error(name: str, expected: str, arr: np.ndarray) -> ValueError:
    return ValueError(f"{name} must have shape {expected}, got shape {arr.shape}")
