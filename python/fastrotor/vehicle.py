"""Vehicles and rotors (docs/design.md sections 2 and 5).

A :class:`Vehicle` is a frozen description: mass, inertia, rotors, thrust and drag
coefficients, rotor inertia and gravity, all SI. It is validated on construction by the Rust
core, which reads its attributes (``ValueError`` naming the first bad field). Presets, layouts
(and their names ``PRESETS``, ``LAYOUTS``), the hover speed and the allocation matrix are defined
once, in the core crate (``crates/dynamics/src/vehicle.rs``), and read from there.
"""

from __future__ import annotations

import dataclasses
import json
import numbers
import os
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _checks, _core

#: Names of the preset vehicles (:meth:`Vehicle.preset`).
PRESETS: tuple[str, ...] = _core.PRESETS
#: Names of the rotor layouts (:func:`layout`).
LAYOUTS: tuple[str, ...] = _core.LAYOUTS
#: Values of :attr:`Vehicle.gyroscopic_sum`: ``"signed"`` (the default, physics) and ``"unsigned"``.
GYROSCOPIC_SUMS: tuple[str, ...] = _core.GYROSCOPIC_SUMS


@dataclass(frozen=True)
class Rotor:
    """One rotor: hub ``position`` (m, body frame: x forward, y left, z up) and ``spin``
    (``+1`` counter-clockwise seen from above, i.e. angular velocity along +z_body; ``-1``
    clockwise)."""

    position: tuple[float, float, float]
    spin: int = 1

    def __post_init__(self) -> None:
        pos = _checks.floats("Rotor.position", self.position)
        if pos.shape != (3,):
            raise _checks.shape_error("Rotor.position", "(3,)", pos)
        object.__setattr__(self, "position", tuple(float(x) for x in pos))
        if isinstance(self.spin, bool) or not isinstance(self.spin, numbers.Real):
            raise TypeError(f"Rotor.spin must be +1 or -1, got {type(self.spin).__name__} {self.spin!r}")
        if self.spin not in (1, -1):
            raise ValueError(f"Rotor.spin must be +1 or -1, got {_checks.number(self.spin)}")
        object.__setattr__(self, "spin", int(self.spin))


@dataclass(frozen=True)
class Motor:
    """A first-order motor on every rotor (docs/design.md section 7):
    ``u_dot_i = (clamp(u_cmd_i, speed_min, speed_max) - u_i) / time_constant``; the rotor
    speeds become states integrated with the rest, and thrust, drag torque, gyroscopic and
    rotor-acceleration torques use them.

    Parameters
    ----------
    time_constant : tau_m, s, >= 0 (default 0: ideal, the rotor speed is the command and the
        bounds are not applied).
    speed_min : rad/s, >= 0 (default 0).
    speed_max : rad/s, >= speed_min (default inf).
    """

    time_constant: float = 0.0
    speed_min: float = 0.0
    speed_max: float = float("inf")

    def __post_init__(self) -> None:
        for f in ("time_constant", "speed_min", "speed_max"):
            object.__setattr__(self, f, _checks.real(f"motor.{f}", getattr(self, f)))

    @property
    def is_ideal(self) -> bool:
        """Whether the rotor speed is the command (``time_constant == 0``)."""
        return self.time_constant == 0.0


def _triple(name: str, value: Any, size: int) -> tuple[float, ...]:
    arr = _checks.floats(name, value)
    if arr.shape != (size,):
        raise _checks.shape_error(name, f"({size},)", arr)
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class Drag:
    """Drag coefficients (docs/design.md section 7), all >= 0, default 0 (no drag).

    Parameters
    ----------
    linear : (A_x, A_y, A_z), N s/m: Luukkonen's (2011) world force ``-diag(A) (p_dot - w)``.
    parasitic : (c_Dx, c_Dy, c_Dz), N s^2/m^2: RotorPy's frame drag, body force
        ``-|v_a| diag(c_D) v_a`` with ``v_a = R^T (p_dot - w)``.
    rotor : (k_d, k_z), N s^2/m: RotorPy's rotor drag (H-force) at each hub,
        ``-u_i diag(k_d, k_d, k_z) (v_a + omega x r_i)``.
    """

    linear: tuple[float, float, float] = (0.0, 0.0, 0.0)
    parasitic: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotor: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "linear", _triple("drag.linear", self.linear, 3))
        object.__setattr__(self, "parasitic", _triple("drag.parasitic", self.parasitic, 3))
        object.__setattr__(self, "rotor", _triple("drag.rotor", self.rotor, 2))

    @property
    def is_zero(self) -> bool:
        """Whether every coefficient is zero."""
        return not any(self.linear + self.parasitic + self.rotor)


def _inertia(value: Any) -> np.ndarray:
    arr = _checks.floats("inertia", value)
    if arr.shape == (3,):
        arr = np.diag(arr)
    if arr.shape != (3, 3):
        raise _checks.shape_error("inertia", "(3,) (the diagonal) or (3, 3)", arr)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A multirotor.

    Parameters
    ----------
    mass : kg, > 0.
    inertia : kg m^2 about the centre of mass in body axes; a symmetric positive-definite
        (3, 3) matrix, or its diagonal as 3 numbers.
    rotors : the rotors (:class:`Rotor`), in the order rotor speeds are given.
    k_thrust : thrust coefficient k, N s^2 (``f_i = k u_i^2``), > 0.
    k_drag : drag-torque coefficient b, N m s^2 (``|tau_i| = b u_i^2``), >= 0.
    rotor_inertia : rotor inertia about its axis Jr, kg m^2, >= 0.
    gravity : m/s^2 (world -z), default 9.81.
    motor : the rotors' :class:`Motor` (default ideal), or a mapping of its fields.
    drag : the :class:`Drag` coefficients (default none), or a mapping of its fields.
    gyroscopic_sum : the rotor-speed sum of the gyroscopic torque (docs/design.md sections 2
        and 7): ``"signed"`` (default, the physics: ``M_g = -Jr (omega x e3) sum s_i u_i``, the
        rotor momenta of counter-rotating rotors cancel) or ``"unsigned"`` (``sum u_i``: every
        rotor's angular momentum along +z_body, the variant that tests what the paper's
        published numbers imply). The yaw drag torque keeps each rotor's spin either way; the
        rotor-acceleration reaction (``rotor_acceleration=True``) takes the same sum,
        ``-Jr sum u_dot_i e3``. Every model, the fast kernels, per-trajectory batches, the closed
        loop and the MuJoCo plant (its rotor hinges then all spin counter-clockwise) follow it.
    """

    mass: float
    inertia: np.ndarray
    rotors: tuple[Rotor, ...]
    k_thrust: float
    k_drag: float
    rotor_inertia: float
    gravity: float = 9.81
    name: str | None = field(default=None, compare=False)
    motor: Motor = field(default_factory=Motor)
    drag: Drag = field(default_factory=Drag)
    gyroscopic_sum: str = "signed"

    def __post_init__(self) -> None:
        for f in ("mass", "k_thrust", "k_drag", "rotor_inertia", "gravity"):
            object.__setattr__(self, f, _checks.real(f, getattr(self, f)))
        object.__setattr__(self, "inertia", _inertia(self.inertia))
        if isinstance(self.rotors, (str, bytes)) or not isinstance(self.rotors, Iterable):
            raise TypeError(f"rotors must be a sequence of Rotor, got {type(self.rotors).__name__}")
        rotors = tuple(self.rotors)
        for i, r in enumerate(rotors):
            if not isinstance(r, Rotor):
                raise TypeError(f"rotors[{i}] must be a fastrotor.Rotor, got {type(r).__name__} {r!r}")
        object.__setattr__(self, "rotors", rotors)
        # A mapping (as written by to_dict / to_toml) is read as the dataclass's fields.
        if isinstance(self.motor, Mapping):
            object.__setattr__(self, "motor", Motor(**self.motor))
        if isinstance(self.drag, Mapping):
            object.__setattr__(self, "drag", Drag(**self.drag))
        if not isinstance(self.motor, Motor):
            raise TypeError(f"motor must be a fastrotor.Motor, got {type(self.motor).__name__}")
        if not isinstance(self.drag, Drag):
            raise TypeError(f"drag must be a fastrotor.Drag, got {type(self.drag).__name__}")
        object.__setattr__(self, "gyroscopic_sum", gyroscopic_sum_name(self.gyroscopic_sum))
        _core.validate_vehicle(self)

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def preset(cls, name: str) -> Vehicle:
        """A preset: ``"paper"`` (a reconstruction: the paper publishes no parameters; see
        docs/design.md section 5), ``"luukkonen"`` (Luukkonen 2011), ``"crazyflie"`` (RotorPy's
        Crazyflie 2.0, rotor constants from Foerster 2015, "System Identification of the
        Crazyflie 2.0 Nano Quadrocopter"; motor tau_m = 5 ms, rotor and parasitic drag) or
        ``"hummingbird"`` (RotorPy's AscTec Hummingbird). RotorPy: Folk et al. 2023,
        ``rotorpy/vehicles/{crazyflie,hummingbird}_params.py``; it models no rotor inertia, so
        these two have Jr = 0. Sources and every value: ``crates/dynamics/src/vehicle.rs``."""
        p = _core.preset(_checks.string("name", name))
        return cls(
            mass=p.mass,
            inertia=p.inertia,
            rotors=tuple(Rotor(tuple(pos), int(s)) for pos, s in zip(p.positions, p.spins)),
            k_thrust=p.k_thrust,
            k_drag=p.k_drag,
            rotor_inertia=p.rotor_inertia,
            gravity=p.gravity,
            name=name,
            motor=Motor(*p.motor),
            drag=Drag(
                linear=(p.drag[0][0], p.drag[0][1], p.drag[0][2]),
                parasitic=(p.drag[1][0], p.drag[1][1], p.drag[1][2]),
                rotor=(p.drag[2][0], p.drag[2][1]),
            ),
            gyroscopic_sum=p.gyroscopic_sum,
        )

    def replace(self, **changes: Any) -> Vehicle:
        """A copy with some fields changed (validated again)."""
        changes.setdefault("name", None)
        return dataclasses.replace(self, **changes)

    # -- derived quantities -------------------------------------------------------------------

    @property
    def n_rotors(self) -> int:
        return len(self.rotors)

    @property
    def hover_speed(self) -> float:
        """Speed (rad/s) at which equal rotor speeds balance gravity, ``sqrt(m g / (n k))``."""
        return _core.hover_speed(self)

    @property
    def allocation_matrix(self) -> np.ndarray:
        """A (4, n): ``(T, Mx, My, Mz) = A @ u**2``."""
        return _core.allocation_matrix(self)

    def _parts(self) -> dict[str, Any]:
        """The fields as flat arrays (for comparisons and :class:`fastrotor.VehicleBatch`)."""
        return {
            "mass": self.mass,
            "inertia": np.ascontiguousarray(self.inertia, dtype=np.float64).ravel(),
            "positions": np.array([r.position for r in self.rotors], dtype=np.float64).reshape(-1),
            "spins": np.array([float(r.spin) for r in self.rotors], dtype=np.float64),
            "k_thrust": self.k_thrust,
            "k_drag": self.k_drag,
            "rotor_inertia": self.rotor_inertia,
            "gravity": self.gravity,
            "motor": np.array([self.motor.time_constant, self.motor.speed_min, self.motor.speed_max]),
            "drag": np.array(self.drag.linear + self.drag.parasitic + self.drag.rotor),
            "gyroscopic_sum": np.array(self.gyroscopic_sum),
        }

    @property
    def has_effects(self) -> bool:
        """Whether a first-order motor or any drag is on (docs/design.md section 7)."""
        return not (self.motor.is_ideal and self.drag.is_zero)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Vehicle):
            return NotImplemented
        a, b = self._parts(), other._parts()
        return all(np.array_equal(a[k], b[k]) for k in a)

    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON description (units in the keys' docs above)."""
        return {
            "name": self.name,
            "mass": self.mass,
            "inertia": self.inertia.tolist(),
            "rotors": [{"position": list(r.position), "spin": r.spin} for r in self.rotors],
            "k_thrust": self.k_thrust,
            "k_drag": self.k_drag,
            "rotor_inertia": self.rotor_inertia,
            "gravity": self.gravity,
            "motor": dataclasses.asdict(self.motor),
            "drag": {k: list(v) for k, v in dataclasses.asdict(self.drag).items()},
            "gyroscopic_sum": self.gyroscopic_sum,
        }

    # -- files --------------------------------------------------------------------------------

    def to_toml(self, path: str | os.PathLike[str]) -> None:
        """Write this vehicle to a TOML file that :meth:`from_toml` reads back exactly (every
        float in its shortest round-trip form; ``inf`` as TOML's ``inf``). The format, with
        units:

        .. code-block:: toml

            name = "paper"            # optional
            mass = 1.2                # kg
            inertia = [[0.0131, 0.0, 0.0], [0.0, 0.0131, 0.0], [0.0, 0.0, 0.0234]]  # kg m^2
            k_thrust = 1.2989e-05     # N s^2
            k_drag = 3.0784e-07       # N m s^2
            rotor_inertia = 3.357e-05 # kg m^2
            gravity = 9.81            # m/s^2
            gyroscopic_sum = "signed" # or "unsigned" (docs/design.md section 7)

            [motor]
            time_constant = 0.0       # s (0: ideal)
            speed_min = 0.0           # rad/s
            speed_max = inf           # rad/s

            [drag]
            linear = [0.0, 0.0, 0.0]     # N s/m
            parasitic = [0.0, 0.0, 0.0]  # N s^2/m^2
            rotor = [0.0, 0.0]           # k_d, k_z: N s^2/m

            [[rotors]]
            position = [0.225, 0.0, 0.0] # m, body frame
            spin = 1                     # +1 counter-clockwise seen from above
        """
        with open(path, "w", encoding="utf-8") as f:
            f.write(_toml_text(self))

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> Vehicle:
        """Read a vehicle written by :meth:`to_toml` (the format is documented there); missing
        ``gravity``, ``motor``, ``drag``, ``gyroscopic_sum`` and ``name`` take their defaults, unknown keys are a
        ``ValueError`` naming them."""
        if sys.version_info >= (3, 11):
            import tomllib
        else:  # pragma: no cover - Python < 3.11
            try:
                import tomli as tomllib  # type: ignore[import-not-found, no-redef, unused-ignore]
            except ImportError as e:
                raise ImportError("Vehicle.from_toml needs Python >= 3.11 or the tomli package") from e
        with open(path, "rb") as f:
            data = tomllib.load(f)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{os.fspath(path)}: unknown vehicle keys {unknown}; expected some of {sorted(known)}")
        rotors = data.get("rotors")
        if not isinstance(rotors, list) or not all(isinstance(r, dict) for r in rotors):
            raise TypeError(f"{os.fspath(path)}: rotors must be an array of tables [[rotors]], got {rotors!r}")
        data["rotors"] = tuple(Rotor(**r) for r in rotors)
        return cls(**data)


def _toml_float(x: float) -> str:
    """A float as TOML: Python's shortest round-trip repr, with TOML's inf / nan."""
    if np.isnan(x):
        return "nan"
    if np.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(float(x))


def _toml_array(values: Iterable[float]) -> str:
    return "[" + ", ".join(_toml_float(v) for v in values) + "]"


def _toml_text(v: Vehicle) -> str:
    lines = ["# fastrotor vehicle (SI units; see fastrotor.Vehicle.to_toml)"]
    if v.name is not None:
        lines.append(f"name = {json.dumps(v.name)}")
    lines += [
        f"mass = {_toml_float(v.mass)}  # kg",
        "inertia = [" + ", ".join(_toml_array(row) for row in v.inertia) + "]  # kg m^2",
        f"k_thrust = {_toml_float(v.k_thrust)}  # N s^2",
        f"k_drag = {_toml_float(v.k_drag)}  # N m s^2",
        f"rotor_inertia = {_toml_float(v.rotor_inertia)}  # kg m^2",
        f"gravity = {_toml_float(v.gravity)}  # m/s^2",
        f"gyroscopic_sum = {json.dumps(v.gyroscopic_sum)}  # sum s_i u_i (signed) or sum u_i (unsigned)",
        "",
        "[motor]",
        f"time_constant = {_toml_float(v.motor.time_constant)}  # s (0: ideal)",
        f"speed_min = {_toml_float(v.motor.speed_min)}  # rad/s",
        f"speed_max = {_toml_float(v.motor.speed_max)}  # rad/s",
        "",
        "[drag]",
        f"linear = {_toml_array(v.drag.linear)}  # N s/m",
        f"parasitic = {_toml_array(v.drag.parasitic)}  # N s^2/m^2",
        f"rotor = {_toml_array(v.drag.rotor)}  # k_d, k_z: N s^2/m",
    ]
    for r in v.rotors:
        lines += ["", "[[rotors]]", f"position = {_toml_array(r.position)}  # m", f"spin = {r.spin}"]
    return "\n".join(lines) + "\n"


def gyroscopic_sum_name(value: Any) -> str:
    """``value`` as one of :data:`GYROSCOPIC_SUMS` (case-insensitive); a ``TypeError`` or
    ``ValueError`` naming ``gyroscopic_sum`` otherwise."""
    if not isinstance(value, str):
        raise TypeError(
            f"gyroscopic_sum must be one of {list(GYROSCOPIC_SUMS)} (a str), got {type(value).__name__} {value!r}"
        )
    key = value.strip().lower()
    if key not in GYROSCOPIC_SUMS:
        raise ValueError(
            f"gyroscopic_sum must be 'signed' (sum s_i u_i, the default) or 'unsigned' (sum u_i), got {value!r}"
        )
    return key


def layout(kind: str, arm_length: float, spins: Sequence[int] | None = None) -> tuple[Rotor, ...]:
    """Rotors of a standard layout, numbered clockwise seen from above.

    ``kind``: ``"quad_plus"`` (rotor 1 on +x, then -y, -x, +y: Luukkonen's numbering),
    ``"quad_x"`` (rotor 1 at azimuth 45 deg), ``"hexa_x"`` (30 deg), ``"octo_x"`` (22.5 deg).
    ``spins`` defaults to alternating ``+1, -1, ...``.
    """
    kind = _checks.string("kind", kind)
    arm = _checks.real("arm_length", arm_length)
    given: list[float] | None = None
    if spins is not None:
        if (
            isinstance(spins, (str, bytes))
            or not isinstance(spins, Iterable)
            or (isinstance(spins, np.ndarray) and spins.ndim == 0)
        ):
            # (A 0-d array is Iterable to `isinstance` but cannot be iterated.)
            raise TypeError(f"spins must be a sequence of +1 and -1, got {type(spins).__name__} {spins!r}")
        given = []
        for i, s in enumerate(spins):
            if isinstance(s, bool) or not isinstance(s, numbers.Real):
                raise TypeError(f"spins[{i}] must be +1 or -1, got {type(s).__name__} {s!r}")
            if s not in (1, -1):
                raise ValueError(f"spins[{i}] must be +1 or -1, got {_checks.number(s)}")
            given.append(float(s))
    positions, spins_out = _core.layout(kind, arm, given)
    return tuple(Rotor(p, int(s)) for p, s in zip(positions, spins_out))
