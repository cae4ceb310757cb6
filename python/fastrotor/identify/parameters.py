"""Named vehicle parameters, their physical constraints and the internal coordinates a fit
moves in.

Names (``PARAMETERS``; each a scalar, SI units as :class:`fastrotor.Vehicle`):

- ``mass``, ``k_thrust``, ``gravity``: > 0, fitted in log coordinates ``z = log(x / x_start)``.
- ``k_drag`` (b), ``rotor_inertia`` (Jr): >= 0, fitted as ``z = x / scale`` with the bound
  ``z >= 0`` (zero is reachable, unlike in log coordinates).
- The rotors' inertia fits inside J: ``n Jr <= J_zz`` (each of the ``n`` rotors carries at
  least ``Jr`` about an axis parallel to body z, and J is the whole vehicle's). With J_zz held
  (``rotor_inertia`` fitted, no inertia entry) it is the bound ``Jr <= J_zz / n`` (reachable);
  when J_zz is fitted too it is enforced on the candidates (one violating it is not a valid
  vehicle: its residuals are NaN, which the fit's trust region steps back from). A start
  that violates it is a ValueError naming it.
- ``inertia.xx``, ``inertia.yy``, ``inertia.zz``, ``inertia.xy``, ``inertia.xz``,
  ``inertia.yz`` (``inertia.yx`` etc. are aliases): entries of J. A physical J is one whose
  second-moment matrix ``S = tr(J)/2 I - J`` (``S = integral of r r^T dm``) is positive
  semi-definite; for the principal moments that is exactly "J positive and
  ``J_zz <= J_xx + J_yy`` and its permutations". Diagonal entries (any subset, with ties, of a
  vehicle whose J is diagonal) are enforced by a parametrization: all but the last diagonal
  label in ``params`` are magnitudes in log coordinates (bounds allowed), the last is placed
  in the interval the triangle inequalities leave it given the others by a fraction t in
  [0, 1] (a bound of the fit: ``t = 1`` for ``inertia.zz`` is the flat-body limit
  ``J_zz = J_xx + J_yy``, reachable; it takes no bounds of its own: its range follows from
  the others); see :class:`_DiagonalInertia`. Off-diagonal entries are fitted all six at
  once, through the Cholesky factor of S (``S = L L^T``, ``L_ii >= 0``; no inertia bounds).
- ``arm_length``: > 0, the common horizontal distance of all rotors from the centre of mass
  (their horizontal positions are scaled together; the vehicle's rotors must share one
  distance). ``rotors[i].x``, ``rotors[i].y``, ``rotors[i].z``: coordinates of rotor ``i``
  (0-based, the vehicle's rotor order), m, any sign. The two kinds cannot be fitted together.

Effects added to :class:`fastrotor.Vehicle` later (motor, drag constants) become fittable by
adding their entry to ``_QUANTITIES`` below, under a dotted name such as ``motor.tau``, naming
the :class:`fastrotor.VehicleBatch` field that carries it: the fits build candidates with
``VehicleBatch.around(base, C, **changed_fields)``, so nothing else changes.

A tie, ``("inertia.xx", "inertia.yy")`` in ``params``, fits one value for several names of one
kind; its label is the names joined by ``=``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..simulator import VehicleBatch
from ..vehicle import Vehicle

POSITIVE, NONNEGATIVE, REAL = "positive", "nonnegative", "real"
#: The smallest non-zero magnitude the core accepts for ``k_drag``, ``rotor_inertia``
#: (``PHYSICAL_RANGE`` of ``crates/dynamics/src/vehicle.rs``): a fitted >= 0 value below it is 0.
NONNEGATIVE_FLOOR = 1e-30

_AXES = "xyz"
_INERTIA_INDEX = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
_ROTOR = re.compile(r"rotors\[(\d+)\]\.([xyz])")


@dataclass(frozen=True)
class Quantity:
    """One scalar vehicle parameter: where it lives in a :class:`fastrotor.VehicleBatch`'s
    fields, its unit and the sign constraint of its kind."""

    name: str
    unit: str
    kind: str
    field: str
    index: tuple[int, ...] = ()

    def read(self, parts: Mapping[str, np.ndarray]) -> float:
        """Its value in one vehicle's fields (arrays without the batch axis)."""
        if self.name == "arm_length":
            return _arm_length(parts["positions"])
        return float(parts[self.field][self.index])

    def write(self, fields: dict[str, np.ndarray], values: np.ndarray) -> None:
        """Set it in batched fields (leading axis C) to ``values`` (C,)."""
        arr = fields[self.field]
        if self.name == "arm_length":
            horizontal = np.hypot(arr[:, :, 0], arr[:, :, 1])
            factor = values[:, None] / horizontal
            arr[:, :, 0] *= factor
            arr[:, :, 1] *= factor
            return
        arr[(slice(None),) + self.index] = values
        if self.field == "inertia" and self.index[0] != self.index[1]:
            arr[:, self.index[1], self.index[0]] = values


def _arm_length(positions: np.ndarray) -> float:
    horizontal = np.hypot(positions[:, 0], positions[:, 1])
    if horizontal.min() <= 0 or horizontal.max() - horizontal.min() > 1e-9 * horizontal.max():
        raise ValueError(
            "params 'arm_length' needs rotors at one horizontal distance > 0 from the centre of mass, "
            f"got distances {np.round(horizontal, 12).tolist()} m; fit rotors[i].x/.y instead"
        )
    return float(horizontal.mean())


_QUANTITIES: dict[str, Quantity] = {
    "mass": Quantity("mass", "kg", POSITIVE, "mass"),
    "k_thrust": Quantity("k_thrust", "N s^2", POSITIVE, "k_thrust"),
    "k_drag": Quantity("k_drag", "N m s^2", NONNEGATIVE, "k_drag"),
    "rotor_inertia": Quantity("rotor_inertia", "kg m^2", NONNEGATIVE, "rotor_inertia"),
    "gravity": Quantity("gravity", "m/s^2", POSITIVE, "gravity"),
    "arm_length": Quantity("arm_length", "m", POSITIVE, "positions"),
    **{f"inertia.{k}": Quantity(f"inertia.{k}", "kg m^2", REAL, "inertia", ij) for k, ij in _INERTIA_INDEX.items()},
}

#: The fixed parameter names (plus ``rotors[i].x|y|z`` for each rotor ``i``).
PARAMETERS = tuple(_QUANTITIES) + ("rotors[i].x", "rotors[i].y", "rotors[i].z")


def quantity(name: Any, n_rotors: int) -> Quantity:
    """The :class:`Quantity` called ``name`` (aliases resolved)."""
    if not isinstance(name, str):
        raise TypeError(
            f"params entries must be parameter names (str) or tuples of names, got {type(name).__name__} {name!r}"
        )
    key = name.strip()
    if key.startswith("inertia.") and key[8:] in ("yx", "zx", "zy"):
        key = "inertia." + key[8:][::-1]
    if key in _QUANTITIES:
        return _QUANTITIES[key]
    m = _ROTOR.fullmatch(key)
    if m:
        i = int(m.group(1))
        if i >= n_rotors:
            raise ValueError(f"params {name!r}: the vehicle has rotors 0..{n_rotors - 1}, got rotor {i}")
        return Quantity(key, "m", REAL, "positions", (i, _AXES.index(m.group(2))))
    raise ValueError(f"params: unknown parameter {name!r}; expected one of {', '.join(PARAMETERS)}")


def _row(base: Vehicle) -> dict[str, np.ndarray]:
    """The base vehicle's fields without the batch axis."""
    return {f: np.array(v[0]) for f, v in VehicleBatch.around(base, 1).fields().items()}


def _bound_pair(label: str, value: Any) -> tuple[float, float]:
    try:
        lo, hi = value
        lo, hi = float(lo), float(hi)
    except (TypeError, ValueError):
        raise TypeError(f"bounds[{label!r}] must be a pair (lower, upper) of numbers, got {value!r}") from None
    if math.isnan(lo) or math.isnan(hi) or not lo < hi:
        raise ValueError(f"bounds[{label!r}] must have lower < upper, got ({lo}, {hi})")
    return lo, hi


class _Block:
    """Some labels' physical values as a function of some internal coordinates."""

    labels: list[int]  # indices into Parametrization.labels
    lower: np.ndarray
    upper: np.ndarray
    z_start: np.ndarray

    def physical(self, z: np.ndarray) -> np.ndarray:  # (C, nz) -> (C, len(labels))
        raise NotImplementedError

    def derivative(self, z: np.ndarray) -> np.ndarray:  # (nz,) -> (len(labels), nz)
        raise NotImplementedError

    def near(self, factor: float) -> tuple[np.ndarray, np.ndarray]:
        """A neighbourhood of the start to search where the bounds are not finite."""
        return _near(self.z_start, factor)


def _near(z: np.ndarray, factor: float) -> tuple[np.ndarray, np.ndarray]:
    """A scaled coordinate's neighbourhood: ``z -+ (factor - 1) max(|z|, 0.1)``."""
    w = (factor - 1) * np.maximum(np.abs(z), 0.1)
    return z - w, z + w


class _Log(_Block):
    """``x = x_ref exp(z)``: a positive quantity, multiplicative steps."""

    def __init__(self, label: int, start: float, lo: float, hi: float) -> None:
        self.labels = [label]
        self.ref = start
        with np.errstate(divide="ignore"):
            self.lower = np.array([np.log(lo / start) if lo > 0 else -np.inf])
        self.upper = np.array([np.log(hi / start)])
        self.z_start = np.zeros(1)

    def physical(self, z: np.ndarray) -> np.ndarray:
        return self.ref * np.exp(z)

    def near(self, factor: float) -> tuple[np.ndarray, np.ndarray]:
        """The start's neighbourhood: within ``factor`` of the starting value."""
        return np.array([-np.log(factor)]), np.array([np.log(factor)])

    def derivative(self, z: np.ndarray) -> np.ndarray:
        return np.array([[self.ref * np.exp(z[0])]])


class _Affine(_Block):
    """``x = A z + c`` with box bounds on z: a quantity that may be 0 or negative, scaled."""

    def __init__(
        self, labels: list[int], a: np.ndarray, c: np.ndarray, lower: np.ndarray, upper: np.ndarray, start: np.ndarray
    ) -> None:
        self.labels = labels
        self.a = a
        self.c = c
        self.lower = lower
        self.upper = upper
        self.z_start = np.linalg.solve(a, start - c)

    def physical(self, z: np.ndarray) -> np.ndarray:
        return z @ self.a.T + self.c

    def derivative(self, z: np.ndarray) -> np.ndarray:
        return self.a


_TRIL = [(0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2)]


class _CholeskyInertia(_Block):
    """All six inertia entries through the second-moment matrix ``S = s L L^T`` (L lower
    triangular, ``L_ii >= 0``, 6 coordinates), ``J = tr(S) I - S``: every coordinate value is
    a physical inertia (positive semi-definite S), and every physical inertia has coordinates."""

    def __init__(self, labels: list[int], entries: list[tuple[int, int]], start: np.ndarray, scale: float) -> None:
        self.labels = labels
        self.entries = entries
        self.scale = scale
        j0 = np.zeros((3, 3))
        for (i, k), v in zip(entries, start):
            j0[i, k] = j0[k, i] = v
        s0 = np.trace(j0) / 2 * np.eye(3) - j0
        if np.linalg.eigvalsh(s0).min() < -1e-12 * np.trace(j0):
            raise _unphysical_inertia(j0)
        try:
            l0 = np.linalg.cholesky(s0 / scale)
        except np.linalg.LinAlgError:  # a flat or linear body: S singular
            l0 = np.linalg.cholesky(s0 / scale + 1e-12 * np.eye(3))
        self.z_start = np.array([l0[i, k] for i, k in _TRIL])
        self.lower = np.array([0.0 if i == k else -np.inf for i, k in _TRIL])
        self.upper = np.full(6, np.inf)

    def _factor(self, z: np.ndarray) -> np.ndarray:
        lower = np.zeros(z.shape[:-1] + (3, 3))
        for n, (i, k) in enumerate(_TRIL):
            lower[..., i, k] = z[..., n]
        return lower

    def physical(self, z: np.ndarray) -> np.ndarray:
        lower = self._factor(z)
        s = self.scale * lower @ np.swapaxes(lower, -1, -2)
        j = np.trace(s, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) - s
        return np.stack([j[..., i, k] for i, k in self.entries], axis=-1)

    def derivative(self, z: np.ndarray) -> np.ndarray:
        lower = self._factor(z)
        out = np.zeros((6, 6))
        for n, (a, b) in enumerate(_TRIL):
            e = np.zeros((3, 3))
            e[a, b] = 1.0
            ds = self.scale * (e @ lower.T + lower @ e.T)
            dj = np.trace(ds) * np.eye(3) - ds
            out[:, n] = [dj[i, k] for i, k in self.entries]
        return out


def _unphysical_inertia(j: np.ndarray) -> ValueError:
    d = np.diag(j)
    return ValueError(
        "the starting inertia is not physical (its second moments tr(J)/2 - J must be positive "
        f"semi-definite: J_zz <= J_xx + J_yy and permutations), got diagonal {d.tolist()}; give x0 inside"
    )


class _DiagonalInertia(_Block):
    """Diagonal inertia labels (tie sets ``axes`` of the diagonal, the rest fixed).

    The triangle inequalities are "every second moment ``S_i = (J_j + J_k - J_i)/2 >= 0``",
    affine in the free values ``x``: ``S = G x + h``. All labels but the last are magnitudes,
    in log coordinates (bounds are boxes on them). The last one, given the others, must lie in
    the interval ``[L, U]`` the rows of ``S >= 0`` leave it (never empty for positive
    magnitudes: three positive numbers with a suitable third always make a triangle) and is
    placed there as ``x_last = L + t (U - L)``, ``t`` in [0, 1] (``t = 1`` for the last axis
    ``z``: the flat-body limit ``J_zz = J_xx + J_yy``), or as ``L + scale s``, ``s >= 0``,
    when the interval has no upper end. A single label is its own scaled value within its
    interval (and the user's bounds).
    """

    def __init__(
        self,
        labels: list[int],
        axes: list[list[int]],
        start: np.ndarray,
        fixed: np.ndarray,
        scale: float,
        user: list[tuple[float, float] | None],
    ) -> None:
        self.labels = labels
        d = len(labels)
        e = np.zeros((3, d))
        for g, ax in enumerate(axes):
            e[ax, g] = 1.0
        f = np.where(e.any(axis=1), 0.0, fixed)
        m = (np.ones((3, 3)) - 2 * np.eye(3)) / 2  # S = M J
        self.g, self.h = m @ e, m @ f
        if (self.g @ start + self.h).min() < -1e-12 * scale:
            raise _unphysical_inertia(np.diag(e @ start + f))
        self.scale = scale
        self.refs = start[:-1].copy()
        for b in user:
            if b is not None and b[0] < 0:
                raise ValueError(
                    f"bounds on inertia diagonal entries must lie in the physical range (> 0), got lower bound {b[0]}"
                )
        if d > 1 and user[-1] is not None:
            raise ValueError(
                "bounds on inertia entries: the last diagonal inertia entry in params is placed within the range the "
                "triangle inequalities leave it given the others; bound the others, or reorder params"
            )
        lo, hi = (float(v[0]) for v in self._interval(start[None, :-1])[:2])
        self.open = not np.isfinite(hi)
        lower, upper = [], []
        for ref, b in zip(self.refs, user[:-1]):
            lower.append(np.log(b[0] / ref) if b is not None and b[0] > 0 else -np.inf)
            upper.append(np.log(b[1] / ref) if b is not None else np.inf)
        if d == 1:
            ulo, uhi = user[0] if user[0] is not None else (-np.inf, np.inf)
            lower.append(max(lo, ulo) / scale)
            upper.append(min(hi, uhi) / scale)
            last = start[-1] / scale
        elif self.open:
            lower.append(0.0)
            upper.append(np.inf)
            last = (start[-1] - lo) / scale
        else:
            lower.append(0.0)
            upper.append(1.0)
            last = (start[-1] - lo) / (hi - lo)
        self.lower, self.upper = np.array(lower), np.array(upper)
        self.z_start = np.concatenate([np.zeros(d - 1), [last]])

    def _interval(self, others: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``[L, U]`` of the last label for the others' values (C, d-1), and the rows of S
        that bind them."""
        rest = others @ self.g[:, :-1].T + self.h  # (C, 3): S minus the last label's part
        coef = self.g[:, -1]
        with np.errstate(divide="ignore"):
            lows = np.where(coef > 1e-12, -rest / np.where(coef > 1e-12, coef, 1.0), -np.inf)
            highs = np.where(coef < -1e-12, rest / np.where(coef < -1e-12, -coef, 1.0), np.inf)
        return lows.max(axis=1), highs.min(axis=1), lows.argmax(axis=1), highs.argmin(axis=1)

    def physical(self, z: np.ndarray) -> np.ndarray:
        others = self.refs * np.exp(z[:, :-1])
        if len(self.labels) == 1:
            return z * self.scale
        lo, hi, _, _ = self._interval(others)
        last = lo + z[:, -1] * self.scale if self.open else lo + z[:, -1] * (hi - lo)
        return np.concatenate([others, last[:, None]], axis=1)

    def derivative(self, z: np.ndarray) -> np.ndarray:
        d = len(self.labels)
        if d == 1:
            return np.array([[self.scale]])
        others = self.refs * np.exp(z[:-1])
        lo, hi, rows_lo, rows_hi = self._interval(others[None])
        r_lo, r_hi = rows_lo[0], rows_hi[0]
        coef = self.g[:, -1]
        d_lo = -self.g[r_lo, :-1] / coef[r_lo]  # dL/d(others), the binding row's
        out = np.zeros((d, d))
        out[:-1, :-1] = np.diag(others)
        if self.open:
            out[-1, :-1] = d_lo * others
            out[-1, -1] = self.scale
        else:
            d_hi = self.g[r_hi, :-1] / -coef[r_hi]
            t = z[-1]
            out[-1, :-1] = ((1 - t) * d_lo + t * d_hi) * others
            out[-1, -1] = hi[0] - lo[0]
        return out

    def near(self, factor: float) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = _near(self.z_start, factor)
        lo[:-1], hi[:-1] = -np.log(factor), np.log(factor)
        return lo, hi


class Parametrization:
    """The free parameters of a fit: labels, their quantities, the internal coordinates and
    bounds, and the map to batched vehicle fields."""

    def __init__(
        self,
        base: Vehicle,
        params: Any,
        bounds: Mapping[str, Any] | None = None,
        x0: Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(base, Vehicle):
            raise TypeError(f"vehicle must be a fastrotor.Vehicle, got {type(base).__name__}")
        self.base = base
        n = base.n_rotors
        if isinstance(params, str):
            params = [params]
        if not isinstance(params, Sequence) or len(params) == 0:
            raise ValueError(
                f"params must name at least one parameter (a list of names or tuples of tied names), got {params!r}"
            )
        members: list[tuple[Quantity, ...]] = []
        seen: dict[str, str] = {}
        for entry in params:
            names = (entry,) if isinstance(entry, str) else entry
            if not isinstance(names, (tuple, list)) or len(names) == 0:
                raise TypeError(f"params entries must be names or tuples of names, got {entry!r}")
            qs = tuple(quantity(x, n) for x in names)
            for q in qs:
                if q.name in seen:
                    raise ValueError(f"params: {q.name!r} is given twice (in {seen[q.name]!r} and {entry!r})")
                seen[q.name] = str(entry)
            if len({(q.kind, q.unit) for q in qs}) > 1:
                raise ValueError(f"params: tied names must be one kind of quantity (same unit and sign), got {entry!r}")
            members.append(qs)
        if "arm_length" in seen and any(k.startswith("rotors[") for k in seen):
            raise ValueError(
                "params: 'arm_length' and rotors[i] coordinates cannot be fitted together (both move the rotors)"
            )
        self.members = members
        self.labels = tuple("=".join(q.name for q in qs) for qs in members)
        lookup = {q.name: i for i, qs in enumerate(members) for q in qs}
        lookup.update({lab: i for i, lab in enumerate(self.labels)})

        def by_label(mapping: Mapping[str, Any] | None, what: str) -> dict[int, Any]:
            if mapping is None:
                return {}
            if not isinstance(mapping, Mapping):
                raise TypeError(f"{what} must be a dict {{parameter name: value}}, got {type(mapping).__name__}")
            out: dict[int, Any] = {}
            for key, v in mapping.items():
                k = key
                if isinstance(key, str) and key not in lookup:
                    try:
                        k = quantity(key, n).name
                    except ValueError:
                        pass
                if k not in lookup:
                    raise ValueError(f"{what}: {key!r} is not one of the fitted parameters {list(self.labels)}")
                i = lookup[k]
                if i in out and out[i] != v:
                    raise ValueError(f"{what}: tied parameter {self.labels[i]!r} given two values {out[i]!r} and {v!r}")
                out[i] = v
            return out

        user_bounds = {i: _bound_pair(self.labels[i], v) for i, v in by_label(bounds, "bounds").items()}
        starts = by_label(x0, "x0")
        row = _row(base)
        self.row = row
        start = np.empty(len(members))
        for i, qs in enumerate(members):
            if i in starts:
                try:
                    start[i] = float(starts[i])
                except (TypeError, ValueError):
                    raise TypeError(f"x0[{self.labels[i]!r}] must be a real number, got {starts[i]!r}") from None
                if not math.isfinite(start[i]):
                    raise ValueError(f"x0[{self.labels[i]!r}] must be finite, got {start[i]}")
            else:
                vals = [q.read(row) for q in qs]
                if max(vals) - min(vals) > 1e-12 * max(abs(v) for v in vals):
                    raise ValueError(
                        f"x0: tied parameters {self.labels[i]!r} differ in the vehicle ({vals}); give x0[{self.labels[i]!r}]"
                    )
                start[i] = vals[0]
        # Physical range of each kind, then the user's bounds inside it.
        ranges: dict[int, tuple[float, float]] = {}
        for i, qs in enumerate(members):
            kind = qs[0].kind
            lo, hi = {POSITIVE: (0.0, np.inf), NONNEGATIVE: (0.0, np.inf), REAL: (-np.inf, np.inf)}[kind]
            if i in user_bounds:
                ulo, uhi = user_bounds[i]
                if ulo < lo:
                    rule = "> 0" if kind == POSITIVE else ">= 0"
                    raise ValueError(
                        f"bounds[{self.labels[i]!r}] must lie in the physical range ({rule}), got lower bound {ulo}"
                    )
                lo, hi = ulo, uhi
            if qs[0].field == "rotor_inertia" and not any(m[0].field == "inertia" for m in members):
                # n Jr <= J_zz with J held: a bound.
                cap = float(row["inertia"][2, 2]) / n
                if lo > cap:
                    raise ValueError(
                        f"bounds[{self.labels[i]!r}]: the rotors' inertia must fit inside J (n Jr <= J_zz, "
                        f"Jr <= {cap:.6g} kg m^2 for n = {n}, J_zz = {row['inertia'][2, 2]:.6g}), got lower bound {lo}"
                    )
                hi = min(hi, cap)
                if start[i] > cap:
                    raise ValueError(
                        "the start violates the physical constraint that the rotors' inertia fits inside J "
                        f"(n Jr <= J_zz): x0[{self.labels[i]!r}] = {start[i]:.6g} > J_zz / n = {cap:.6g} kg m^2 "
                        f"(n = {n}, J_zz = {row['inertia'][2, 2]:.6g})"
                    )
            ranges[i] = (lo, hi)
            if not qs[0].field == "inertia":
                v = start[i]
                if not (lo <= v <= hi) or (kind == POSITIVE and v <= 0):
                    raise ValueError(f"x0[{self.labels[i]!r}] = {v} violates its bounds [{lo}, {hi}]")
        self.blocks: list[_Block] = []
        inertia = [i for i, qs in enumerate(members) if qs[0].field == "inertia"]
        off = [i for i in inertia if qs_off_diagonal(members[i])]
        if off:
            entries = [(members[i][0].index[0], members[i][0].index[1]) for i in inertia]
            if len(inertia) != 6 or any(len(members[i]) > 1 for i in inertia):
                raise ValueError(
                    "params: off-diagonal inertia entries are fitted with all six entries of J, untied "
                    f"(inertia.xx, .yy, .zz, .xy, .xz, .yz), got {[self.labels[i] for i in inertia]}"
                )
            if any(i in user_bounds for i in inertia):
                raise ValueError(
                    "bounds on inertia entries are not supported when all six are fitted (S = L L^T keeps J physical)"
                )
            scale = float(np.trace(row["inertia"]) / 3)
            self.blocks.append(_CholeskyInertia(inertia, entries, start[inertia], scale))
        elif inertia:
            j = row["inertia"]
            if np.abs(j - np.diag(np.diag(j))).max() > 0:
                raise ValueError(
                    "params: fitting diagonal inertia entries of a vehicle whose J has off-diagonal entries needs "
                    "all six entries fitted (the physical region is then not a box in the diagonal)"
                )
            axes = [[members[i][k].index[0] for k in range(len(members[i]))] for i in inertia]
            scale = float(np.trace(j) / 3)
            user = [user_bounds.get(i) for i in inertia]
            self.blocks.append(_DiagonalInertia(inertia, axes, start[inertia], np.diag(j).copy(), scale, user))
        for i, qs in enumerate(members):
            if qs[0].field == "inertia":
                continue
            lo, hi = ranges[i]
            if qs[0].kind == POSITIVE:
                self.blocks.append(_Log(i, float(start[i]), lo, hi))
            else:
                s = abs(start[i]) or _typical(qs[0].name, base)
                self.blocks.append(
                    _Affine([i], np.array([[s]]), np.zeros(1), np.array([lo / s]), np.array([hi / s]), start[i : i + 1])
                )
        self.slices = []
        at = 0
        for b in self.blocks:
            self.slices.append(slice(at, at + b.z_start.size))
            at += b.z_start.size
        self.size = at
        self.z_start = np.concatenate([b.z_start for b in self.blocks])
        self.lower = np.concatenate([b.lower for b in self.blocks])
        self.upper = np.concatenate([b.upper for b in self.blocks])
        bad = np.flatnonzero(
            (self.z_start < self.lower - 1e-12 * np.abs(self.lower))
            | (self.z_start > self.upper + 1e-12 * np.abs(self.upper))
        )
        if bad.size:
            lab = self._label_of_coordinate(int(bad[0]))
            raise ValueError(
                f"x0 violates the bounds of {self.labels[lab]!r} (physical constraints and the bounds given): "
                f"start {start[lab]}"
            )
        self.z_start = np.clip(self.z_start, self.lower, self.upper)
        self._rotors_in_j = "rotor_inertia" in seen or any(q.field == "inertia" for qs in members for q in qs)
        if np.any(self.lower >= self.upper):
            lab = self._label_of_coordinate(int(np.flatnonzero(self.lower >= self.upper)[0]))
            raise ValueError(f"bounds leave no room for {self.labels[lab]!r}")
        self.start = self.physical(self.z_start[None])[0]
        if self._rotors_in_j:
            fields, _ = self.fields(self.start[None], physical_only=True)
            jr = float(fields.get("rotor_inertia", np.array([base.rotor_inertia]))[0])
            jzz = float(fields.get("inertia", np.array([base.inertia]))[0][2, 2])
            if n * jr > jzz:
                raise ValueError(
                    "the start violates the physical constraint that the rotors' inertia fits inside J "
                    f"(n Jr <= J_zz): n = {n}, rotor_inertia = {jr:.6g}, inertia.zz = {jzz:.6g} kg m^2, "
                    f"n Jr = {n * jr:.6g}; give x0 (or a vehicle) that satisfies it"
                )

    def search_box(self, factor: float) -> tuple[np.ndarray, np.ndarray]:
        """Internal coordinates' ranges for a search: the bounds where both are finite, else
        the start's neighbourhood (values within ``factor`` of the start for log coordinates,
        ``z -+ (factor - 1) max(|z|, 0.1)`` for scaled ones) clipped to the bounds."""
        near = [b.near(factor) for b in self.blocks]
        lo = np.concatenate([a for a, _ in near])
        hi = np.concatenate([b for _, b in near])
        finite = np.isfinite(self.lower) & np.isfinite(self.upper)
        lo = np.where(finite, self.lower, np.clip(lo, self.lower, self.upper))
        hi = np.where(finite, self.upper, np.clip(hi, self.lower, self.upper))
        return lo, hi

    def _label_of_coordinate(self, n: int) -> int:
        for b, s in zip(self.blocks, self.slices):
            if s.start <= n < s.stop:
                return b.labels[min(n - s.start, len(b.labels) - 1)]
        raise IndexError(n)  # pragma: no cover

    @property
    def n_params(self) -> int:
        return len(self.labels)

    def physical(self, z: np.ndarray) -> np.ndarray:
        """Internal coordinates (C, size) -> physical label values (C, n_params)."""
        out = np.empty((z.shape[0], self.n_params))
        for b, s in zip(self.blocks, self.slices):
            out[:, b.labels] = b.physical(z[:, s])
        return out

    def derivative(self, z: np.ndarray) -> np.ndarray:
        """``d(physical)/dz`` at one point (n_params, size)."""
        out = np.zeros((self.n_params, self.size))
        for b, s in zip(self.blocks, self.slices):
            out[np.ix_(b.labels, range(s.start, s.stop))] = b.derivative(z[s])
        return out

    def fields(self, theta: np.ndarray, physical_only: bool = False) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Batched :class:`fastrotor.VehicleBatch` fields (only those the parameters touch) for
        physical values ``theta`` (C, n_params), and which rows are valid vehicles (the others
        carry the base vehicle's values): the physical constraints of each kind, a positive
        definite J, and the rotors' inertia inside J (``n Jr <= J_zz``; not checked with
        ``physical_only``, which also keeps the invalid rows' own values)."""
        c = theta.shape[0]
        theta = np.array(theta, dtype=float)
        for i, qs in enumerate(self.members):
            if qs[0].kind == NONNEGATIVE:
                # Below the core's physical range (a coordinate a rounding away from its bound 0):
                # the value 0 it stands for, not an invalid vehicle.
                col = theta[:, i]
                col[(col > 0) & (col < NONNEGATIVE_FLOOR)] = 0.0
        touched = {q.field for qs in self.members for q in qs}
        fields = {f: np.array(np.broadcast_to(self.row[f], (c,) + self.row[f].shape)) for f in touched}
        for i, qs in enumerate(self.members):
            for q in qs:
                q.write(fields, theta[:, i])
        valid = np.isfinite(theta).all(axis=1)
        for i, qs in enumerate(self.members):
            if qs[0].kind == POSITIVE:
                valid &= theta[:, i] > 0
            elif qs[0].kind == NONNEGATIVE:
                valid &= theta[:, i] >= 0
        if "inertia" in fields:
            j = fields["inertia"]
            with np.errstate(invalid="ignore"):
                valid &= np.array([np.isfinite(x).all() and np.linalg.eigvalsh(x).min() > 0 for x in j])
        if physical_only:
            return fields, valid
        if self._rotors_in_j:
            jr = fields["rotor_inertia"] if "rotor_inertia" in fields else np.full(c, self.base.rotor_inertia)
            jzz = fields["inertia"][:, 2, 2] if "inertia" in fields else np.full(c, self.base.inertia[2, 2])
            with np.errstate(invalid="ignore"):
                valid &= self.base.n_rotors * jr <= jzz
        for f, arr in fields.items():
            arr[~valid] = self.row[f]
        return fields, valid

    def vehicle(self, theta: np.ndarray) -> Vehicle:
        """The base vehicle with physical values ``theta`` (n_params,)."""
        fields, valid = self.fields(theta[None])
        if not valid[0]:
            raise ValueError(f"parameters {dict(zip(self.labels, theta.tolist()))} do not make a valid vehicle")
        return VehicleBatch.around(self.base, 1, **fields).vehicle(0)

    def scales(self, theta: np.ndarray) -> np.ndarray:
        """A magnitude per label for relative errors: |value|, or the typical size at 0."""
        out = np.abs(theta).astype(float)
        for i, qs in enumerate(self.members):
            if out[i] == 0:
                out[i] = _typical(qs[0].name, self.base)
        return out


def qs_off_diagonal(qs: tuple[Quantity, ...]) -> bool:
    return any(q.field == "inertia" and q.index[0] != q.index[1] for q in qs)


def _typical(name: str, base: Vehicle) -> float:
    """A magnitude for a parameter whose value is 0 (its coordinate scale)."""
    pos = np.array([r.position for r in base.rotors])
    arm = float(np.hypot(pos[:, 0], pos[:, 1]).mean()) or 0.1
    j = float(np.trace(base.inertia) / 3)
    table = {
        "k_drag": 0.03 * base.k_thrust,  # b/k is a few cm on usual rotors
        "rotor_inertia": 1e-2 * j,
        "mass": 1.0,
        "k_thrust": 1e-5,
        "gravity": 9.81,
    }
    if name.startswith("inertia."):
        return j
    if name.startswith("rotors[") or name == "arm_length":
        return arm
    return table.get(name, 1.0)
