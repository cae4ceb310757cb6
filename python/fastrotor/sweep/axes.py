"""Sweep axes: what an axis name means, grids (Cartesian products) and seeded random samples.

Axis names (units in :data:`UNITS`):

- vehicle fields: ``mass``, ``k_thrust``, ``k_drag``, ``rotor_inertia``, ``gravity``;
  ``inertia.xx`` ``inertia.yy`` ``inertia.zz`` ``inertia.xy`` ``inertia.xz`` ``inertia.yz``
  (off-diagonal names set both symmetric entries); per rotor ``rotors.I.x``, ``rotors.I.y``,
  ``rotors.I.z`` (hub position, body frame) and ``rotors.I.spin`` (+1 / -1), ``I`` counted from 0;
- initial-state components ``q0.C`` with ``C`` one of :data:`STATE` (the canonical
  ``q = [p, eta, p_dot, eta_dot]``);
- open-loop inputs: a :class:`fastrotor.Sinusoid` base takes ``u.offset``, ``u.amplitude``,
  ``u.omega``, ``u.phase`` (set for every rotor) or ``u.offset.I`` etc. (rotor ``I``); a held
  array base takes ``u.add`` / ``u.add.I`` (rad/s added to every row) and ``u.scale`` /
  ``u.scale.I`` (every row multiplied);
- closed loops: ``gains.L.T`` (set for the three axes) or ``gains.L.T.A`` (axis ``A`` in 0..2)
  with ``L`` in ``position``, ``attitude`` and ``T`` in ``kp``, ``ki``, ``kd``; ``scale.L``
  (the loop's kp, ki and kd multiplied) and ``scale.L.T`` (one term multiplied); set values are
  applied before scales; ``reference.F`` sets a numeric field ``F`` of the reference (e.g.
  ``reference.rate`` of a :class:`fastrotor.Helix`).

A grid is a mapping ``{name: 1-D values}``; its points are the Cartesian product in the
mapping's order, the last axis fastest (C order). A :func:`sample` draws ``n`` points from the
given distributions with one ``numpy.random.Generator`` seeded by the sweep's ``seed``, every
value up front: the points do not depend on how the sweep is chunked or where it runs.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _checks

#: Names of the canonical state components, in ``q`` order (DESIGN.md section 1).
STATE = ("x", "y", "z", "eta1", "eta2", "eta3", "x_dot", "y_dot", "z_dot", "eta1_dot", "eta2_dot", "eta3_dot")
#: Units of the canonical state components.
STATE_UNITS = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")

VEHICLE_SCALARS = {
    "mass": "kg",
    "k_thrust": "N s^2",
    "k_drag": "N m s^2",
    "rotor_inertia": "kg m^2",
    "gravity": "m/s^2",
}
INERTIA = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
ROTOR = {"x": ("m", 0), "y": ("m", 1), "z": ("m", 2), "spin": ("1", None)}
SINUSOID_FIELDS = {"offset": "rad/s", "amplitude": "rad/s", "omega": "rad/s", "phase": "rad"}
HELD_FIELDS = {"add": "rad/s", "scale": "1"}
LOOPS = ("position", "attitude")
TERMS = {"kp": "1/s^2", "ki": "1/s^3", "kd": "1/s"}
REFERENCE_UNITS = {
    "radius": "m",
    "rate": "rad/s",
    "climb": "m/s",
    "yaw0": "rad",
    "yaw": "rad",
    "time": "s",
    "yaw_start": "rad",
    "yaw_end": "rad",
    "dt": "s",
    "t0": "s",
}


@dataclass(frozen=True)
class Axis:
    """A parsed axis name: ``group`` (``vehicle``, ``inertia``, ``rotor``, ``q0``, ``sinusoid``,
    ``held``, ``gains``, ``scale``, ``reference``), the fields it addresses (``field``,
    ``index``: a rotor, state component or gain axis, None for all) and its ``unit``."""

    name: str
    group: str
    field: str
    index: int | None
    unit: str
    term: str | None = None


def _index(name: str, text: str, size: int, what: str) -> int:
    if not text.isdigit() or int(text) >= size:
        raise ValueError(f"axis {name!r}: {what} index must be an int in 0..{size - 1}, got {text!r}")
    return int(text)


def parse_axis(name: Any, run: Any) -> Axis:
    """The meaning of axis ``name`` for ``run`` (an :class:`OpenLoopRun` or
    :class:`ClosedLoopRun`); ``ValueError`` naming the axis when it means nothing for the run."""
    from .runs import ClosedLoopRun

    name = _checks.string("axis name", name)
    parts = name.split(".")
    head = parts[0]
    i: int | None
    closed = isinstance(run, ClosedLoopRun)
    n_rotors = run.vehicle.n_rotors
    if head in VEHICLE_SCALARS and len(parts) == 1:
        return Axis(name, "vehicle", head, None, VEHICLE_SCALARS[head])
    if head == "inertia" and len(parts) == 2 and parts[1] in INERTIA:
        return Axis(name, "inertia", parts[1], None, "kg m^2")
    if head == "rotors" and len(parts) == 3 and parts[2] in ROTOR:
        i = _index(name, parts[1], n_rotors, "rotor")
        return Axis(name, "rotor", parts[2], i, ROTOR[parts[2]][0])
    if head == "q0" and len(parts) == 2 and parts[1] in STATE:
        i = STATE.index(parts[1])
        return Axis(name, "q0", parts[1], i, STATE_UNITS[i])
    if head == "u" and not closed and len(parts) in (2, 3):
        if run.sinusoidal and parts[1] in SINUSOID_FIELDS:
            i = _index(name, parts[2], n_rotors, "rotor") if len(parts) == 3 else None
            return Axis(name, "sinusoid", parts[1], i, SINUSOID_FIELDS[parts[1]])
        if not run.sinusoidal and parts[1] in HELD_FIELDS:
            i = _index(name, parts[2], n_rotors, "rotor") if len(parts) == 3 else None
            return Axis(name, "held", parts[1], i, HELD_FIELDS[parts[1]])
        allowed = SINUSOID_FIELDS if run.sinusoidal else HELD_FIELDS
        kind = "a Sinusoid" if run.sinusoidal else "a held (N, n_rotors) array"
        raise ValueError(
            f"axis {name!r}: the run's input is {kind}, whose axes are " + ", ".join(f"'u.{f}[.I]'" for f in allowed)
        )
    if head == "gains" and closed and len(parts) in (3, 4) and parts[1] in LOOPS and parts[2] in TERMS:
        i = _index(name, parts[3], 3, "gain axis") if len(parts) == 4 else None
        return Axis(name, "gains", parts[1], i, TERMS[parts[2]], term=parts[2])
    if head == "scale" and closed and len(parts) in (2, 3) and parts[1] in LOOPS:
        if len(parts) == 3 and parts[2] not in TERMS:
            raise ValueError(f"axis {name!r}: the term must be one of {', '.join(TERMS)}, got {parts[2]!r}")
        return Axis(name, "scale", parts[1], None, "1", term=parts[2] if len(parts) == 3 else None)
    if head == "reference" and closed and len(parts) == 2:
        fields = {f.name for f in dataclasses.fields(run.reference)}
        value = getattr(run.reference, parts[1], None)
        if parts[1] not in fields or isinstance(value, bool) or not isinstance(value, numbers.Real):
            numeric = sorted(
                f
                for f in fields
                if isinstance(getattr(run.reference, f), numbers.Real)
                and not isinstance(getattr(run.reference, f), bool)
            )
            raise ValueError(
                f"axis {name!r}: {type(run.reference).__name__} has no numeric field {parts[1]!r}; numeric fields: {numeric}"
            )
        return Axis(name, "reference", parts[1], None, REFERENCE_UNITS.get(parts[1], ""))
    kind = "closed-loop" if closed else "open-loop"
    extra = "gains.L.T[.A], scale.L[.T], reference.F" if closed else "u.* (inputs)"
    raise ValueError(
        f"axis name {name!r} means nothing for a {kind} run; expected a vehicle field ({', '.join(VEHICLE_SCALARS)}, "
        f"inertia.{{{','.join(INERTIA)}}}, rotors.I.{{x,y,z,spin}}), q0.C with C in {STATE}, or {extra} "
        "(see fastrotor.sweep.axes)"
    )


def _values(name: str, values: Any) -> np.ndarray:
    arr = _checks.floats(f"axes[{name!r}]", values)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1 or arr.size == 0:
        raise _checks.shape_error(f"axes[{name!r}]", "(n,) with n >= 1", arr)
    if not np.isfinite(arr).all():
        raise ValueError(f"axes[{name!r}] must be finite, got {arr[~np.isfinite(arr)][0]}")
    arr.setflags(write=False)
    return arr


# ------------------------------------------------------------------------------ distributions


class Distribution:
    """A 1-D distribution drawn from a ``numpy.random.Generator``. Any object with a
    ``rvs(size=..., random_state=generator)`` method (e.g. a frozen ``scipy.stats``
    distribution) may stand in for one."""

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        return {"kind": type(self).__name__.lower(), **dataclasses.asdict(self)}  # type: ignore[call-overload]


def _finite(name: str, value: Any) -> float:
    v = _checks.real(name, value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


@dataclass(frozen=True)
class Uniform(Distribution):
    """Uniform on ``[low, high)``."""

    low: float
    high: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "low", _finite("Uniform.low", self.low))
        object.__setattr__(self, "high", _finite("Uniform.high", self.high))
        if not self.high > self.low:
            raise ValueError(f"Uniform.high must be > low = {self.low}, got {self.high}")

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(self.low, self.high, n)


@dataclass(frozen=True)
class LogUniform(Distribution):
    """``exp`` of a uniform on ``[log low, log high)``; ``0 < low < high``."""

    low: float
    high: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "low", _finite("LogUniform.low", self.low))
        object.__setattr__(self, "high", _finite("LogUniform.high", self.high))
        if not 0 < self.low < self.high:
            raise ValueError(f"LogUniform needs 0 < low < high, got low = {self.low}, high = {self.high}")

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.exp(rng.uniform(math.log(self.low), math.log(self.high), n))


@dataclass(frozen=True)
class Normal(Distribution):
    """Normal with ``mean`` and standard deviation ``std`` (> 0)."""

    mean: float
    std: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _finite("Normal.mean", self.mean))
        object.__setattr__(self, "std", _finite("Normal.std", self.std))
        if not self.std > 0:
            raise ValueError(f"Normal.std must be > 0, got {self.std}")

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.normal(self.mean, self.std, n)


@dataclass(frozen=True, eq=False)
class Choice(Distribution):
    """Equally likely ``values``."""

    values: Any

    def __post_init__(self) -> None:
        object.__setattr__(self, "values", _values("Choice.values", self.values))

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.choice(self.values, n)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "choice", "values": self.values.tolist()}


def _draw(name: str, dist: Any, rng: np.random.Generator, n: int) -> np.ndarray:
    if isinstance(dist, Distribution):
        out = dist.draw(rng, n)
    elif hasattr(dist, "rvs"):
        out = dist.rvs(size=n, random_state=rng)
    else:
        raise TypeError(
            f"dists[{name!r}] must be a fastrotor.sweep distribution (Uniform, LogUniform, Normal, Choice) "
            f"or have an rvs(size, random_state) method, got {type(dist).__name__}"
        )
    arr = np.asarray(out, dtype=np.float64).reshape(-1)
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise ValueError(f"dists[{name!r}] must draw {n} finite values, got shape {np.shape(out)}")
    return arr


@dataclass(frozen=True, eq=False)
class Sample:
    """``n`` random points from ``dists`` (axis name -> distribution); drawn by
    :func:`fastrotor.sweep.sweep` with its ``seed``. Build it with :func:`sample`."""

    n: int
    dists: Mapping[str, Any]

    def draw(self, seed: int) -> dict[str, np.ndarray]:
        """The points: one Generator seeded with ``seed`` draws ``n`` values per axis, axis after
        axis in the mapping's order."""
        try:
            np.empty(self.n)  # (a MemoryError or "array is too big" here, not deep in a draw)
        except (MemoryError, ValueError):
            raise ValueError(
                f"a sample's n values of each axis must fit in memory, got n = {_checks.number(self.n)}"
            ) from None
        rng = np.random.default_rng(seed)
        return {name: _draw(name, d, rng, self.n) for name, d in self.dists.items()}

    def to_dict(self) -> dict[str, Any]:
        return {
            "n": self.n,
            "dists": {k: (d.to_dict() if isinstance(d, Distribution) else repr(d)) for k, d in self.dists.items()},
        }


def sample(n: int, dists: Mapping[str, Any]) -> Sample:
    """Seeded random sampling for :func:`fastrotor.sweep.sweep`: ``n`` points, each axis drawn
    from its distribution (:class:`Uniform`, :class:`LogUniform`, :class:`Normal`,
    :class:`Choice`, or a frozen ``scipy.stats`` distribution). The result has a ``point``
    dimension.

    >>> import fastrotor.sweep as sw
    >>> s = sw.sample(3, {"mass": sw.Uniform(1.1, 1.3)})
    >>> s.draw(0)["mass"].round(4).tolist()
    [1.2274, 1.1539, 1.2641]
    """
    n = _checks.integer("n", n, minimum=1)
    if not isinstance(dists, Mapping) or not dists:
        raise TypeError(
            f"dists must be a non-empty mapping of axis names to distributions, got {type(dists).__name__} {dists!r}"
        )
    for k, d in dists.items():
        _checks.string("dists key", k)
        if not isinstance(d, Distribution) and not hasattr(d, "rvs"):
            _draw(k, d, np.random.default_rng(0), 1)  # raises the TypeError naming the key
    return Sample(n, dict(dists))


# ------------------------------------------------------------------------------------ points


@dataclass(frozen=True, eq=False)
class Points:
    """The points of a sweep: a grid (``shape`` = the axis lengths, ``values`` the 1-D axes) or
    a sample (``shape = (n,)``, ``values`` the drawn values per axis)."""

    axes: tuple[Axis, ...]
    values: dict[str, np.ndarray]
    grid: bool

    @property
    def shape(self) -> tuple[int, ...]:
        if self.grid:
            return tuple(self.values[a.name].size for a in self.axes)
        return (next(iter(self.values.values())).size,)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def slice(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Axis values of points ``start..stop`` (flat C order)."""
        if not self.grid:
            return {k: v[start:stop] for k, v in self.values.items()}
        idx = np.unravel_index(np.arange(start, stop), self.shape)
        return {a.name: self.values[a.name][i] for a, i in zip(self.axes, idx)}


def points(run: Any, axes: Any, seed: int) -> Points:
    """Parse and check ``axes`` (a mapping of 1-D values, or a :class:`Sample`) against
    ``run``."""
    if isinstance(axes, Sample):
        values = axes.draw(seed)
        grid = False
    elif isinstance(axes, Mapping):
        if not axes:
            raise ValueError("axes must name at least one axis, got an empty mapping")
        values = {_checks.string("axis name", k): _values(k, v) for k, v in axes.items()}
        grid = True
    else:
        raise TypeError(
            f"axes must be a mapping of axis names to 1-D values or fastrotor.sweep.sample(...), got {type(axes).__name__}"
        )
    parsed = tuple(parse_axis(k, run) for k in values)
    _no_overlap(parsed)
    for a in parsed:
        _check_values(a, values[a.name], run)
    return Points(parsed, values, grid)


def _no_overlap(axes: tuple[Axis, ...]) -> None:
    """Two axes may not set the same quantity (e.g. ``u.offset`` and ``u.offset.0``)."""
    seen: dict[tuple[str, str, str | None], list[Axis]] = {}
    for a in axes:
        seen.setdefault((a.group, a.field, a.term), []).append(a)
    for group in seen.values():
        whole = [a for a in group if a.index is None]
        if len(group) > 1 and (whole or len({a.index for a in group}) < len(group)):
            raise ValueError(f"axes {[a.name for a in group]} set the same quantity; give one of them")


_INDEX = re.compile(r"vehicles\[(\d+)\]")


def _check_values(axis: Axis, values: np.ndarray, run: Any) -> None:
    """Check the extreme values of a vehicle, input or reference axis up front (each alone on the
    run's base), so that a bad value fails before any work is sent out, naming the axis."""
    lo, hi = float(values.min()), float(values.max())
    for v in {lo, hi}:
        try:
            run.check({axis.name: np.array([v])}, (axis,))
        except (ValueError, TypeError) as exc:
            raise ValueError(
                f"axes[{axis.name!r}] holds {v!r}, which is not a valid value: {_INDEX.sub('vehicle', str(exc))}"
            ) from None
    if axis.group == "rotor" and axis.field == "spin" and not np.isin(values, (-1.0, 1.0)).all():
        raise ValueError(
            f"axes[{axis.name!r}] must hold +1 or -1 (rotor spins), got {values[~np.isin(values, (-1.0, 1.0))][0]}"
        )
