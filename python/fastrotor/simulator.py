"""Simulation: :class:`Simulator` (batched rollouts, derivatives) and :class:`Sinusoid` inputs.

The canonical state is ``q = [p (3), eta (3), p_dot (3), eta_dot (3)]`` (world-frame position
and velocity, Euler angles of the chosen sequence and their rates). Every model is integrated
in its own native coordinates by the Rust core; ``q`` is what goes in and comes out.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from . import _checks, _core
from .stepper import Stepper
from .vehicle import Vehicle

if TYPE_CHECKING:
    from .cost import QuadraticCost

# The names the Rust core accepts, from its own tables.
#: The models: Newton-Euler, literature Euler-Lagrange, revised Euler-Lagrange.
MODELS: tuple[str, ...] = _core.MODELS
#: Every model: ``MODELS`` and ``"ne-quat"``, Newton-Euler with a unit-quaternion attitude (no
#: Euler singularity; docs/design.md section 7).
ALL_MODELS: tuple[str, ...] = _core.ALL_MODELS
#: Long names accepted for the models (``_`` or ``-``, any case).
MODEL_ALIASES: dict[str, str] = _core.MODEL_ALIASES
#: The fixed-step Runge-Kutta schemes.
SCHEMES: tuple[str, ...] = _core.SCHEMES
#: Usual names accepted for the schemes (any case).
SCHEME_ALIASES: dict[str, str] = _core.SCHEME_ALIASES
#: Nominal order of accuracy of each scheme.
ORDERS: dict[str, int] = _core.ORDERS
#: Integration engines: ``"auto"`` picks the fastest this CPU runs.
KERNELS: tuple[str, ...] = _core.KERNELS


@dataclass(frozen=True, eq=False)
class Sinusoid:
    """Per-rotor sinusoidal speeds ``u_i(t) = offset_i + amplitude_i sin(omega_i t + phase_i)``
    (rad/s), evaluated at every Runge-Kutta stage time. Scalars broadcast over rotors; the
    speed must stay >= 0 (``offset_i >= |amplitude_i|``)."""

    offset: Any
    amplitude: Any = 0.0
    omega: Any = 1.0
    phase: Any = 0.0

    def __post_init__(self) -> None:
        for f in ("offset", "amplitude", "omega", "phase"):
            arr = _checks.floats(f"Sinusoid.{f}", getattr(self, f))
            if arr.ndim > 1:
                raise _checks.shape_error(f"Sinusoid.{f}", "() or (n_rotors,)", arr)
            arr.setflags(write=False)
            object.__setattr__(self, f, arr)
        sizes = {a.size for a in self._fields() if a.ndim == 1}
        if len(sizes) > 1:
            raise ValueError(f"Sinusoid arguments must have one length (or be scalars), got lengths {sorted(sizes)}")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sinusoid):
            return NotImplemented
        return all(np.array_equal(a, b) for a, b in zip(self._fields(), other._fields()))

    __hash__ = None  # type: ignore[assignment]

    def _fields(self) -> tuple[np.ndarray, ...]:
        return (self.offset, self.amplitude, self.omega, self.phase)

    @property
    def n_rotors(self) -> int | None:
        """Number of rotors, or None when every argument is a scalar."""
        sizes = [a.size for a in self._fields() if a.ndim == 1]
        return sizes[0] if sizes else None

    def arrays(self, n_rotors: int) -> list[list[float]]:
        """offset, amplitude, omega, phase broadcast to ``n_rotors``."""
        if self.n_rotors not in (None, n_rotors):
            raise ValueError(
                f"u must have {n_rotors} rotor speeds (the vehicle's rotors), got a Sinusoid for {self.n_rotors}"
            )
        return [np.broadcast_to(a, (n_rotors,)).astype(float).tolist() for a in self._fields()]

    def __call__(self, t: Any) -> np.ndarray:
        """Speeds at times ``t``: (...) -> (..., n_rotors)."""
        o, a, w, p = (np.asarray(x) for x in self._fields())
        tt = _finite_times(t)
        with np.errstate(all="ignore"):
            speeds = o + a * np.sin(w * tt + p)
        return _checks.finite_result(speeds, "t and the Sinusoid's fields")

    def rate(self, t: Any) -> np.ndarray:
        """Time derivative of the speeds at ``t``, rad/s^2."""
        o, a, w, p = (np.asarray(x) for x in self._fields())
        tt = _finite_times(t)
        shape = np.broadcast_shapes(tt.shape, o.shape, a.shape, w.shape, p.shape)
        with np.errstate(all="ignore"):
            rates = np.broadcast_to(a * w * np.cos(w * tt + p), shape).copy()
        return _checks.finite_result(rates, "t and the Sinusoid's fields")

    @classmethod
    def paper(cls) -> Sinusoid:
        """The paper's inputs: ``u = [475.9 + 0.1 sin t, 476.2 + 0.1 sin t, 476, 476.1]`` rad/s."""
        return cls(offset=[475.9, 476.2, 476.0, 476.1], amplitude=[0.1, 0.1, 0.0, 0.0], omega=1.0)


_FLEET_FIELDS = (
    "mass",
    "inertia",
    "positions",
    "spins",
    "k_thrust",
    "k_drag",
    "rotor_inertia",
    "gravity",
    "motor_time_constant",
    "motor_speed_min",
    "motor_speed_max",
    "drag_linear",
    "drag_parasitic",
    "drag_rotor",
)
# The motor and drag fields: their trailing shape and their value when not given (ideal
# motors, no drag).
_EFFECT_FIELDS: dict[str, tuple[tuple[int, ...], float]] = {
    "motor_time_constant": ((), 0.0),
    "motor_speed_min": ((), 0.0),
    "motor_speed_max": ((), float("inf")),
    "drag_linear": ((3,), 0.0),
    "drag_parasitic": ((3,), 0.0),
    "drag_rotor": ((2,), 0.0),
}


def _finite_times(t: Any) -> np.ndarray:
    """Times ``t`` (...) as float64 (..., 1), a ``ValueError`` naming ``t`` unless finite."""
    tt = _checks.floats("t", t)
    if not np.isfinite(tt).all():
        raise ValueError(f"t must be finite, got {tt[~np.isfinite(tt)][0]}")
    return tt[..., None]


@dataclass(frozen=True, eq=False)
class VehicleBatch:
    """One vehicle per trajectory, as arrays with a leading batch axis ``B`` (domain
    randomization). Pass it as ``Simulator.rollout(..., vehicles=batch)``; trajectory ``b`` then
    flies vehicle ``b`` and equals, bit for bit, a rollout of ``batch.vehicle(b)`` alone. Every
    vehicle must have the simulator's number of rotors ``n``; each is validated (``ValueError``
    naming ``vehicles[b].field``).

    Fields (SI units as :class:`fastrotor.Vehicle`): ``mass`` (B,), ``inertia`` (B, 3, 3),
    ``positions`` (B, n, 3) rotor positions, ``spins`` (B, n), ``k_thrust`` (B,), ``k_drag`` (B,),
    ``rotor_inertia`` (B,), ``gravity`` (B,); the first-order motors and drag of
    :class:`fastrotor.Motor` and :class:`fastrotor.Drag` (optional: by default ideal motors and
    no drag): ``motor_time_constant``, ``motor_speed_min``, ``motor_speed_max`` (B,),
    ``drag_linear`` and ``drag_parasitic`` (B, 3), ``drag_rotor`` (B, 2) (``k_d``, ``k_z``); and
    ``gyroscopic_sum`` (``"signed"`` or ``"unsigned"``, :attr:`fastrotor.Vehicle.gyroscopic_sum`),
    one for the whole batch. One batch has first-order motors in every vehicle or in none. Build
    one with :meth:`stack` (a list of vehicles) or :meth:`around` (a base vehicle with some fields
    given per trajectory):

    >>> import fastrotor as fr, numpy as np
    >>> from fastrotor.simulator import VehicleBatch
    >>> base = fr.Vehicle.preset("paper")
    >>> batch = VehicleBatch.around(base, 3, mass=[1.1, 1.2, 1.3])
    >>> batch.size, batch.mass.tolist()
    (3, [1.1, 1.2, 1.3])
    """

    mass: np.ndarray
    inertia: np.ndarray
    positions: np.ndarray
    spins: np.ndarray
    k_thrust: np.ndarray
    k_drag: np.ndarray
    rotor_inertia: np.ndarray
    gravity: np.ndarray
    gyroscopic_sum: str = "signed"
    # Empty (the default): not given, i.e. ideal motors and no drag.
    motor_time_constant: np.ndarray = field(default_factory=lambda: np.empty(0))
    motor_speed_min: np.ndarray = field(default_factory=lambda: np.empty(0))
    motor_speed_max: np.ndarray = field(default_factory=lambda: np.empty(0))
    drag_linear: np.ndarray = field(default_factory=lambda: np.empty(0))
    drag_parasitic: np.ndarray = field(default_factory=lambda: np.empty(0))
    drag_rotor: np.ndarray = field(default_factory=lambda: np.empty(0))

    def __post_init__(self) -> None:
        from .vehicle import gyroscopic_sum_name

        object.__setattr__(self, "gyroscopic_sum", gyroscopic_sum_name(self.gyroscopic_sum))
        mass = _checks.floats("vehicles.mass", self.mass)
        if mass.ndim != 1:
            raise _checks.shape_error("vehicles.mass", "(B,)", mass)
        b = mass.size
        for f, (tail, default) in _EFFECT_FIELDS.items():
            value = getattr(self, f)
            if isinstance(value, np.ndarray) and value.size == 0 and value.shape == (0,):
                object.__setattr__(self, f, np.full((b,) + tail, default))
        spins = _checks.floats("vehicles.spins", self.spins)
        if spins.ndim != 2 or spins.shape[0] != b:
            raise _checks.shape_error("vehicles.spins", f"({b}, n_rotors)", spins)
        n = spins.shape[1]
        shapes: dict[str, tuple[int, ...]] = {"inertia": (b, 3, 3), "positions": (b, n, 3)}
        shapes.update({f: (b,) + tail for f, (tail, _) in _EFFECT_FIELDS.items()})
        for f in _FLEET_FIELDS:
            arr = _checks.floats(f"vehicles.{f}", getattr(self, f))
            want = shapes.get(f, (b, n) if f == "spins" else (b,))
            if arr.shape != want:
                raise _checks.shape_error(f"vehicles.{f}", str(want), arr)
            arr.setflags(write=False)
            object.__setattr__(self, f, arr)

    @property
    def size(self) -> int:
        """Number of vehicles B."""
        return int(self.mass.size)

    @property
    def n_rotors(self) -> int:
        """Number of rotors n of every vehicle."""
        return int(self.spins.shape[1])

    def fields(self) -> dict[str, np.ndarray]:
        """The per-trajectory fields by name, each with the batch axis first (read-only)."""
        return {f: getattr(self, f) for f in _FLEET_FIELDS}

    @classmethod
    def stack(cls, vehicles: Sequence[Vehicle]) -> VehicleBatch:
        """One row per vehicle of ``vehicles``."""
        if isinstance(vehicles, (str, bytes, Vehicle)) or not isinstance(vehicles, Iterable):
            raise TypeError(f"vehicles must be a sequence of fastrotor.Vehicle, got {type(vehicles).__name__}")
        vs = list(vehicles)
        for i, v in enumerate(vs):
            if not isinstance(v, Vehicle):
                raise TypeError(f"vehicles[{i}] must be a fastrotor.Vehicle, got {type(v).__name__}")
        if not vs:
            raise ValueError("vehicles must hold at least one fastrotor.Vehicle, got none")
        parts = [v._parts() for v in vs]
        n = vs[0].n_rotors
        for i, v in enumerate(vs):
            if v.n_rotors != n:
                raise ValueError(f"vehicles[{i}] must have {n} rotors (as vehicles[0]), got {v.n_rotors}")
            if v.gyroscopic_sum != vs[0].gyroscopic_sum:
                raise ValueError(
                    f"vehicles[{i}].gyroscopic_sum must be {vs[0].gyroscopic_sum!r} (as vehicles[0]: one for the "
                    f"whole batch), got {v.gyroscopic_sum!r}"
                )
        return cls(
            mass=np.array([p["mass"] for p in parts]),
            inertia=np.stack([p["inertia"].reshape(3, 3) for p in parts]),
            positions=np.stack([p["positions"].reshape(-1, 3) for p in parts]),
            spins=np.stack([p["spins"] for p in parts]),
            k_thrust=np.array([p["k_thrust"] for p in parts]),
            k_drag=np.array([p["k_drag"] for p in parts]),
            rotor_inertia=np.array([p["rotor_inertia"] for p in parts]),
            gravity=np.array([p["gravity"] for p in parts]),
            gyroscopic_sum=vs[0].gyroscopic_sum,
            motor_time_constant=np.array([v.motor.time_constant for v in vs]),
            motor_speed_min=np.array([v.motor.speed_min for v in vs]),
            motor_speed_max=np.array([v.motor.speed_max for v in vs]),
            drag_linear=np.array([v.drag.linear for v in vs], dtype=np.float64).reshape(-1, 3),
            drag_parasitic=np.array([v.drag.parasitic for v in vs], dtype=np.float64).reshape(-1, 3),
            drag_rotor=np.array([v.drag.rotor for v in vs], dtype=np.float64).reshape(-1, 2),
        )

    @classmethod
    def around(cls, base: Vehicle, size: int, **fields: Any) -> VehicleBatch:
        """``size`` copies of ``base``, with the given ``fields`` (names as the class fields)
        per trajectory: each an array whose leading axis is ``size`` (or broadcastable to it)."""
        if not isinstance(base, Vehicle):
            raise TypeError(f"base must be a fastrotor.Vehicle, got {type(base).__name__}")
        size = _checks.integer("size", size, minimum=1)
        unknown = set(fields) - set(_FLEET_FIELDS)
        if unknown:
            raise TypeError(f"unknown VehicleBatch fields {sorted(unknown)}; expected some of {_FLEET_FIELDS}")
        p = base._parts()
        row = {
            "mass": np.float64(p["mass"]),
            "inertia": p["inertia"].reshape(3, 3),
            "positions": p["positions"].reshape(-1, 3),
            "spins": p["spins"],
            "k_thrust": np.float64(p["k_thrust"]),
            "k_drag": np.float64(p["k_drag"]),
            "rotor_inertia": np.float64(p["rotor_inertia"]),
            "gravity": np.float64(p["gravity"]),
            "motor_time_constant": np.float64(base.motor.time_constant),
            "motor_speed_min": np.float64(base.motor.speed_min),
            "motor_speed_max": np.float64(base.motor.speed_max),
            "drag_linear": np.array(base.drag.linear, dtype=np.float64),
            "drag_parasitic": np.array(base.drag.parasitic, dtype=np.float64),
            "drag_rotor": np.array(base.drag.rotor, dtype=np.float64),
        }
        arrays = {}
        for f, default in row.items():
            value = _checks.floats(f"vehicles.{f}", fields[f]) if f in fields else default
            try:
                arrays[f] = np.ascontiguousarray(np.broadcast_to(value, (size,) + np.shape(default)))
            except ValueError:
                raise _checks.shape_error(
                    f"vehicles.{f}", str((size,) + np.shape(default)), np.asarray(value)
                ) from None
        return cls(**arrays, gyroscopic_sum=base.gyroscopic_sum)

    def vehicle(self, b: int) -> Vehicle:
        """Vehicle ``b`` as a :class:`fastrotor.Vehicle` (validated)."""
        from .vehicle import Drag, Motor, Rotor

        b = _checks.integer("b", b)
        if not -self.size <= b < self.size:
            raise IndexError(
                f"b must index one of the batch's {self.size} vehicles (-{self.size} <= b < {self.size}), got {b}"
            )
        return Vehicle(
            mass=float(self.mass[b]),
            inertia=self.inertia[b],
            rotors=tuple(Rotor(tuple(p), int(s)) for p, s in zip(self.positions[b], self.spins[b])),
            k_thrust=float(self.k_thrust[b]),
            k_drag=float(self.k_drag[b]),
            rotor_inertia=float(self.rotor_inertia[b]),
            gravity=float(self.gravity[b]),
            gyroscopic_sum=self.gyroscopic_sum,
            motor=Motor(
                time_constant=float(self.motor_time_constant[b]),
                speed_min=float(self.motor_speed_min[b]),
                speed_max=float(self.motor_speed_max[b]),
            ),
            drag=Drag(
                linear=(float(self.drag_linear[b, 0]), float(self.drag_linear[b, 1]), float(self.drag_linear[b, 2])),
                parasitic=(
                    float(self.drag_parasitic[b, 0]),
                    float(self.drag_parasitic[b, 1]),
                    float(self.drag_parasitic[b, 2]),
                ),
                rotor=(float(self.drag_rotor[b, 0]), float(self.drag_rotor[b, 1])),
            ),
        )

    @property
    def has_effects(self) -> bool:
        """Whether some vehicle has a first-order motor or drag (docs/design.md section 7)."""
        return bool(
            self.motor_time_constant.any()
            or self.drag_linear.any()
            or self.drag_parasitic.any()
            or self.drag_rotor.any()
        )

    @property
    def has_motor(self) -> bool:
        """Whether the vehicles have first-order motors (all of them or none may)."""
        return bool(self.motor_time_constant.size and self.motor_time_constant[0] != 0.0)


def _states(name: str, value: Any) -> np.ndarray:
    """Finite canonical states as a float64 C-contiguous (B, 12) array ((12,) is B = 1)."""
    x = _checks.floats(name, value)
    if x.shape[-1:] != (12,) or x.ndim not in (1, 2):
        raise _checks.shape_error(name, "(12,) or (B, 12)", x)
    if not np.isfinite(x).all():
        bad = np.argwhere(~np.isfinite(x))[0].tolist()
        raise ValueError(f"{name} must be finite, got {x[tuple(bad)]} at {name}{bad}")
    return np.ascontiguousarray(x.reshape(-1, 12))


class Simulator:
    """Fixed-step rollouts of one vehicle under one model.

    Parameters
    ----------
    vehicle : :class:`fastrotor.Vehicle`.
    model : ``"ne"`` (Newton-Euler), ``"el"`` (literature Euler-Lagrange), ``"rel"`` (revised
        Euler-Lagrange, default), ``"ne-quat"`` (Newton-Euler with a unit-quaternion attitude,
        renormalized after each step: it integrates through the Euler singularity and never
        raises :class:`fastrotor.SingularityError`; its output angles are the sequence's Euler
        angles continued along the trajectory, see docs/design.md section 7; every kernel);
        aliases ``"newton-euler"``, ``"euler-lagrange"``, ``"revised-euler-lagrange"``,
        ``"newton-euler-quaternion"``.
    scheme : ``"ode1"`` .. ``"ode5"`` (default ``"ode3"``, Bogacki-Shampine); aliases
        ``"euler"``, ``"heun"``, ``"bs3"``, ``"rk4"``, ``"dp5"``.
    dt : step, s (default 0.01).
    sequence : Euler sequence of eta, one of ``fastrotor.SEQUENCES`` (default ``"zyx"``).
    gyroscopic : include the rotor gyroscopic torque ``-Jr (omega x e3) sum s_i u_i``
        (default True; ``sum u_i`` for a vehicle with ``gyroscopic_sum="unsigned"``, see
        :class:`fastrotor.Vehicle`).
    rotor_acceleration : include the rotor-acceleration reaction ``-Jr sum s_i u_dot_i e3``
        (default False, as the paper; ``u_dot`` is exact for :class:`Sinusoid` inputs and 0 for
        held arrays).
    singularity_tolerance : a sample closer than this (rad) to the singular middle angle
        stops its trajectory with :class:`fastrotor.SingularityError` (default 1e-6).
    record_every : keep every k-th sample (steps 0, k, 2k, ...; steps must be a multiple).
    record : ``"all"`` (default) or ``"final"`` (the final state only). With ``"final"`` or a
        large ``record_every`` a rollout's memory is O(B) whatever the number of steps (use a
        :class:`Sinusoid` or a shared (N, n_rotors) array for the inputs).
    kernel : the integration engine, one of ``KERNELS``: ``"auto"`` (default: ``"avx512"``
        where the CPU has AVX-512 F, DQ and VL, else ``"avx2"`` with AVX2 + FMA, else
        ``"reference"``; both fast kernels also need AVX, BMI1, BMI2 and POPCNT),
        ``"reference"`` (the scalar reference path of the Rust models), ``"avx2"`` /
        ``"avx512"`` (4 / 8 trajectories per vector instruction). The fast kernels agree with
        the reference to rounding (a few ulp per step) and with each other bit for bit; the
        resolved choice is :attr:`kernel`.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        model: str = "rel",
        scheme: str = "ode3",
        dt: float = 0.01,
        sequence: str = "zyx",
        gyroscopic: bool = True,
        rotor_acceleration: bool = False,
        singularity_tolerance: float = 1e-6,
        record_every: int = 1,
        record: Literal["all", "final"] = "all",
        kernel: str = "auto",
    ) -> None:
        if not isinstance(vehicle, Vehicle):
            raise TypeError(f"vehicle must be a fastrotor.Vehicle, got {type(vehicle).__name__}")
        self.vehicle = vehicle
        self.dt = _checks.real("dt", dt)
        self.gyroscopic = _checks.boolean("gyroscopic", gyroscopic)
        self.rotor_acceleration = _checks.boolean("rotor_acceleration", rotor_acceleration)
        self.singularity_tolerance = _checks.real("singularity_tolerance", singularity_tolerance)
        self.record_every = _checks.integer("record_every", record_every, minimum=1)
        self.record = _checks.string("record", record)
        # The names are checked, and their aliases resolved, by the Rust core.
        config = _core.SimConfig(
            model=_checks.string("model", model),
            scheme=_checks.string("scheme", scheme),
            dt=self.dt,
            sequence=_checks.string("sequence", sequence),
            gyroscopic=self.gyroscopic,
            rotor_acceleration=self.rotor_acceleration,
            singularity_tolerance=self.singularity_tolerance,
            record_every=self.record_every,
            record=self.record,
        )
        self._core = _core.Simulator(vehicle, config, _checks.string("kernel", kernel))
        self.model: str = config.model
        self.scheme: str = config.scheme
        self.sequence: str = config.sequence

    def __repr__(self) -> str:
        return (
            f"Simulator(model={self.model!r}, scheme={self.scheme!r}, dt={self.dt}, "
            f"sequence={self.sequence!r}, gyroscopic={self.gyroscopic}, "
            f"rotor_acceleration={self.rotor_acceleration}, vehicle={self.vehicle.name or 'custom'})"
        )

    @property
    def kernel(self) -> str:
        """The engine rollouts run on: ``"avx512"``, ``"avx2"`` or ``"reference"``."""
        return self._core.kernel

    @property
    def order(self) -> int:
        """Nominal order of the scheme."""
        return self._core.config.order

    def steps_for(self, duration: float) -> int:
        """The integer number of steps covering ``duration`` s (must be a multiple of dt)."""
        return _checks.steps_covering(duration, self.dt, f"dt = {self.dt:.6g} s")

    def times(self, steps: int) -> np.ndarray:
        """Sample times (s) of a rollout of ``steps`` steps, as recorded."""
        steps = _checks.integer("steps", steps, minimum=0)
        if self.record == "final":
            return np.array([steps * self.dt])
        samples = self._core.samples(steps)  # ValueError naming steps unless record_every divides it
        try:
            times = np.arange(0, steps + 1, self.record_every) * self.dt
        except MemoryError:
            times = None
        if times is None or times.size != samples:
            raise ValueError(f"steps must give sample times that fit in memory, got {_checks.number(steps)}")
        return times

    def _fleet(self, vehicles: VehicleBatch | Sequence[Vehicle] | None, batch: int) -> VehicleBatch | None:
        """``vehicles`` as a VehicleBatch of ``batch`` vehicles with this simulator's rotor count."""
        if vehicles is None:
            return None
        if not isinstance(vehicles, VehicleBatch):
            if isinstance(vehicles, (str, bytes, Vehicle)) or not hasattr(vehicles, "__len__"):
                raise TypeError(
                    f"vehicles must be a fastrotor VehicleBatch or a sequence of Vehicle, got {type(vehicles).__name__}"
                )
            vehicles = VehicleBatch.stack(vehicles)
        if vehicles.size != batch:
            raise ValueError(f"vehicles must hold one vehicle per trajectory ({batch}), got {vehicles.size}")
        n = self.vehicle.n_rotors
        if vehicles.n_rotors != n:
            raise ValueError(f"vehicles must have {n} rotors (as the simulator's vehicle), got {vehicles.n_rotors}")
        return vehicles

    def stepper(
        self,
        q0: Any,
        rotor_speeds0: Any = None,
        vehicles: VehicleBatch | Sequence[Vehicle] | None = None,
        wind: Any = None,
    ) -> Stepper:
        """A :class:`fastrotor.Stepper` of B trajectories from ``q0`` ((12,) or (B, 12), finite):
        the state stays in Rust between calls and :meth:`Stepper.step` advances it under speeds
        chosen from the current state. ``vehicles``: one vehicle per trajectory, as in
        :meth:`rollout`. Motors, drag and wind as in :meth:`rollout` (docs/design.md section
        7): with first-order motors ``rotor_speeds0`` ((n_rotors,) or (B, n_rotors) rad/s,
        finite, >= 0) is the motor state at t = 0 (None: the first step's commands clamped to
        the motor's bounds, as a rollout's default); ``wind`` a constant wind in the world frame,
        m/s, (3,) for every trajectory or (B, 3) one each (a rollout's wind may also vary in
        time; a stepper's is constant per trajectory)."""
        x0 = _states("q0", q0)
        batch = x0.shape[0]
        fleet = self._fleet(vehicles, batch)
        u0 = None
        if rotor_speeds0 is not None:
            u0 = _checks.floats("rotor_speeds0", rotor_speeds0)
            n = self.vehicle.n_rotors
            if u0.shape == (n,):
                u0 = np.broadcast_to(u0, (batch, n))
            if u0.shape != (batch, n):
                raise _checks.shape_error("rotor_speeds0", f"({n},) or ({batch}, {n})", u0)
            u0 = np.ascontiguousarray(u0)
        w = None
        if wind is not None:
            w = _checks.floats("wind", wind)
            if w.shape == (3,):
                w = np.broadcast_to(w, (batch, 3))
            if w.shape != (batch, 3):
                raise _checks.shape_error("wind", f"(3,) or ({batch}, 3)", w)
            w = np.ascontiguousarray(w)
        return Stepper(self._core.stepper(x0, fleet, u0, w), self)

    def rollout(
        self,
        q0: Any,
        u: Any,
        steps: int | None = None,
        *,
        threads: int | None = None,
        on_error: Literal["raise", "nan"] = "raise",
        vehicles: VehicleBatch | Sequence[Vehicle] | None = None,
        out: np.ndarray | None = None,
        rotor_speeds0: Any = None,
        wind: Any = None,
        return_rotor_speeds: bool = False,
        cost: QuadraticCost | None = None,
    ) -> Any:
        """Integrate from ``q0`` under rotor speeds ``u`` (rad/s).

        ``q0``: (12,) for one trajectory or (B, 12) for a batch. ``u``: an array (N, n_rotors)
        (held over each step; shared by the batch) or (B, N, n_rotors), or a :class:`Sinusoid`
        (evaluated at every stage time) with ``steps=N``. Returns float64 (N+1, 12) or
        (B, N+1, 12) of canonical q (fewer samples with ``record_every`` / ``record``). The GIL
        is released while integrating; ``threads`` sets the thread count (default: all cores).
        A (B, N, n_rotors) ``u`` is read in place when it is C-contiguous or time-major, the
        ``transpose(1, 0, 2)`` of a C-contiguous (N, B, n_rotors) array (any other layout is
        copied first); time-major puts a step's rows of neighbouring trajectories side by side,
        as the kernels read them.

        A trajectory that reaches a singular or non-finite state raises
        :class:`fastrotor.SingularityError` / :class:`fastrotor.IntegrationError` naming the
        trajectory, step and time (``on_error="raise"``, default), or is returned NaN from that
        sample on (``on_error="nan"``).

        ``vehicles``: one vehicle per trajectory (a :class:`VehicleBatch`, or a sequence of B
        :class:`fastrotor.Vehicle` with the simulator's number of rotors) instead of the
        simulator's vehicle, e.g. for domain randomization; trajectory ``b`` equals a rollout of
        vehicle ``b`` alone, bit for bit, and runs as fast as a shared vehicle.

        ``out``: write the samples into this float64 C-contiguous array of the result's shape
        (and return it) instead of a new one. Reusing one buffer across calls saves the
        operating system's zeroing of fresh pages, which for a large stored batch costs more
        than the integration. A call that raises may have written into it.

        Every speed in ``u`` must be finite and >= 0, else ``ValueError`` names the first bad one
        (``u[b, step, rotor]``). A (B, N, n) ``u`` is checked as the kernels read it, not in a
        pass of its own (docs/design.md section 6, *Inputs checked as read*).

        The inputs are read in place while the GIL is released: writing into ``u`` (or into a
        ``VehicleBatch``'s arrays) from another thread during a rollout changes its result.

        Motors, drag and wind (docs/design.md section 7; the vehicle's :class:`fastrotor.Motor`
        and :class:`fastrotor.Drag`): ``rotor_speeds0`` the motor speeds at t = 0, (n,) or
        (B, n) (only with a first-order motor; default the first command, clamped to the
        motor's bounds); ``wind`` the wind in the world frame, m/s: (3,) constant, (N, 3) or
        (B, N, 3) held over each step, or a :class:`Sinusoid` of 3 components evaluated at every
        stage time; ``return_rotor_speeds=True`` returns ``(q, u)`` with the motor speeds
        ``u`` (N+1, n) / (B, N+1, n) at the samples of ``q`` (a first-order motor only). These
        rollouts run on the simulator's kernel as every other (the fast kernels carry every
        effect per trajectory), with ``vehicles`` (a :class:`VehicleBatch` carries the motor and
        drag of each vehicle), ``out`` and ``threads`` as above.

        ``cost``: a :class:`fastrotor.QuadraticCost`; the rollout then returns its value per
        trajectory, (B,) (a float for a (12,) ``q0``), accumulated in Rust step by step (no
        trajectory is stored; ``out``, ``rotor_speeds0`` and ``wind`` must be None).
        """
        if cost is not None:
            for arg, value in (("out", out), ("rotor_speeds0", rotor_speeds0), ("wind", wind)):
                if value is not None:
                    raise ValueError(f"{arg} must be None with cost=, got {type(value).__name__}")
            return cost._rollout(self, q0, u, steps, threads, on_error, vehicles)
        x0 = _checks.floats("q0", q0, copy=False)
        single = x0.ndim == 1
        if x0.shape[-1:] != (12,) or x0.ndim not in (1, 2):
            raise _checks.shape_error("q0", "(12,) or (B, 12)", x0)
        if not np.isfinite(x0).all():
            raise ValueError(
                f"q0 must be finite, got {x0[~np.isfinite(x0)][0]} at q0{np.argwhere(~np.isfinite(x0))[0].tolist()}"
            )
        x0 = np.ascontiguousarray(x0.reshape(-1, 12))
        batch = x0.shape[0]
        n = self.vehicle.n_rotors
        return_rotor_speeds = _checks.boolean("return_rotor_speeds", return_rotor_speeds)
        if threads is not None:
            threads = _checks.integer("threads", threads, minimum=1)
        if on_error not in ("raise", "nan"):
            raise ValueError(f"on_error must be 'raise' or 'nan', got {on_error!r}")
        fleet = self._fleet(vehicles, batch)
        target = None
        if out is not None:
            if not isinstance(out, np.ndarray):
                raise TypeError(f"out must be a numpy.ndarray, got {type(out).__name__}")
            if out.dtype != np.float64 or not out.flags.c_contiguous or not out.flags.writeable:
                raise ValueError(
                    f"out must be a writable C-contiguous float64 array, got dtype {out.dtype}, "
                    f"C-contiguous {out.flags.c_contiguous}, writable {out.flags.writeable}"
                )
            if not out.flags.aligned:
                raise ValueError("out must be an aligned float64 array (8-byte aligned data), got a misaligned one")
            if out.ndim != (2 if single else 3):
                want = "(samples, 12)" if single else "(B, samples, 12)"
                raise ValueError(f"out must have shape {want}, got shape {out.shape} ({out.ndim} dimensions)")
            target = out.reshape((1,) + out.shape) if single and out.ndim == 2 else out
        effects = self.vehicle.has_effects if fleet is None else fleet.has_effects
        if effects or rotor_speeds0 is not None or wind is not None or return_rotor_speeds:
            q, speeds = self._rollout_effects(
                x0, single, u, steps, rotor_speeds0, wind, return_rotor_speeds, on_error, threads, fleet, target
            )
            if out is not None:
                q = out
            return (q, speeds) if return_rotor_speeds else q
        if isinstance(u, Sinusoid):
            if steps is None:
                raise ValueError("steps must be given (an int >= 0) when u is a Sinusoid, got None")
            steps = _checks.integer("steps", steps, minimum=0)
            off, amp, om, ph = u.arrays(n)
            result, failures = self._core.rollout_sinusoid(x0, off, amp, om, ph, steps, threads, fleet, target)
        else:
            if callable(u):
                raise TypeError(
                    "u must be an array of rotor speeds or a fastrotor.Sinusoid; "
                    f"arbitrary Python callables are not supported, got {type(u).__name__}"
                )
            speeds = _checks.held_speeds("u", u)
            shared = speeds.ndim == 2 and speeds.shape[1] == n
            if not shared and not (speeds.ndim == 3 and speeds.shape[0] == batch and speeds.shape[2] == n):
                expected = f"(N, {n})" + ("" if single else f" or ({batch}, N, {n})")
                raise _checks.shape_error("u", expected, speeds)
            rows = speeds.shape[-2]
            if steps is not None:
                steps = _checks.integer("steps", steps, minimum=0)
                if steps != rows:
                    raise ValueError(f"steps must equal the number of input rows N = {rows}, got {steps}")
            if shared:
                # One (N, n) array for the whole batch: not copied per trajectory.
                result, failures = self._core.rollout_held_shared(x0, speeds, threads, fleet, target)
            else:
                result, failures = self._core.rollout_held(x0, speeds, threads, fleet, target)
        if failures and on_error == "raise":
            # Raised without a reference cycle (exception -> traceback -> this frame -> failures
            # -> exception) that would keep the result buffer alive until the cyclic collector runs.
            err = failures[0][1]
            del failures, result, target
            try:
                raise err
            finally:
                del err
        if out is not None:
            return out
        return result[0] if single else result

    def _rollout_effects(
        self,
        x0: np.ndarray,
        single: bool,
        u: Any,
        steps: int | None,
        rotor_speeds0: Any,
        wind: Any,
        return_rotor_speeds: bool,
        on_error: str,
        threads: int | None = None,
        fleet: VehicleBatch | None = None,
        target: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The rollout of :meth:`rollout` with motors, drag or wind."""
        batch = x0.shape[0]
        n = self.vehicle.n_rotors
        motor = not self.vehicle.motor.is_ideal if fleet is None else fleet.has_motor
        kwargs: dict[str, Any] = {}
        if isinstance(u, Sinusoid):
            if steps is None:
                raise ValueError("steps must be given (an int >= 0) when u is a Sinusoid, got None")
            steps = _checks.integer("steps", steps, minimum=0)
            kwargs["u_sine"] = u.arrays(n)
        else:
            if callable(u):
                raise TypeError(
                    "u must be an array of rotor speeds or a fastrotor.Sinusoid; "
                    f"arbitrary Python callables are not supported, got {type(u).__name__}"
                )
            commands = _checks.held_speeds("u", u)
            if commands.ndim == 2 and commands.shape[1] == n:
                kwargs["u_shared"] = commands
            elif commands.ndim == 3 and commands.shape[0] == batch and commands.shape[2] == n:
                kwargs["u_held"] = commands
            else:
                expected = f"(N, {n})" + ("" if single else f" or ({batch}, N, {n})")
                raise _checks.shape_error("u", expected, commands)
            rows = commands.shape[-2]
            if steps is not None and _checks.integer("steps", steps, minimum=0) != rows:
                raise ValueError(f"steps must equal the number of input rows N = {rows}, got {steps}")
            steps = rows
        described = f"motor={self.vehicle.motor!r}" if fleet is None else "vehicles.motor_time_constant = 0"
        if return_rotor_speeds and not motor:
            raise ValueError(
                "return_rotor_speeds=True needs a vehicle with a first-order motor "
                f"(motor.time_constant > 0), got {described}"
            )
        if rotor_speeds0 is not None:
            if not motor:
                raise ValueError(
                    "rotor_speeds0 must be None for a vehicle without a first-order motor "
                    f"(motor.time_constant = 0), got an array; {described}"
                )
            u0 = _checks.floats("rotor_speeds0", rotor_speeds0)
            if u0.shape == (n,):
                u0 = np.broadcast_to(u0, (batch, n))
            elif u0.shape != (batch, n):
                raise _checks.shape_error("rotor_speeds0", f"({n},) or ({batch}, {n})", u0)
            kwargs["rotor_speeds0"] = np.ascontiguousarray(u0)
        if isinstance(wind, Sinusoid):
            kwargs["wind_sine"] = wind.arrays(3)
        elif wind is not None:
            w = _checks.floats("wind", wind)
            if w.shape == (3,):
                w = np.broadcast_to(w, (batch, 1, 3))
            elif w.shape == (steps, 3):
                w = np.broadcast_to(w, (batch, steps, 3))
            elif w.shape != (batch, steps, 3) or single:
                expected = f"(3,), ({steps}, 3)" + ("" if single else f" or ({batch}, {steps}, 3)")
                raise _checks.shape_error("wind", expected, w)
            kwargs["wind_held"] = np.ascontiguousarray(w)
        q, speeds, failures = self._core.rollout_effects(
            x0, steps, threads=threads, vehicles=fleet, out=target, return_speeds=return_rotor_speeds, **kwargs
        )
        if failures and on_error == "raise":
            err = failures[0][1]
            del failures, q, target
            try:
                raise err
            finally:
                del err
        if single:
            return q[0], None if speeds is None else speeds[0]
        return q, speeds

    def derivative(self, q: Any, u: Any, u_dot: Any = None, *, rotor_speeds: Any = None, wind: Any = None) -> Any:
        """Time derivative of canonical ``q`` (..., 12) at rotor speeds ``u`` (..., n_rotors)
        (and rotor accelerations ``u_dot``, used with ``rotor_acceleration=True``), whatever
        the model's native coordinates.

        With a first-order motor, ``u`` is the command, the rotors turn at ``rotor_speeds``
        (..., n) (default: the command clamped to the motor's bounds) and the result is
        ``(q_dot, u_dot)`` with the motor's ``u_dot = (clamp(u) - rotor_speeds) / tau_m``.
        ``wind`` (..., 3), m/s in the world frame, acts through the drag."""
        motor = not self.vehicle.motor.is_ideal
        if motor or rotor_speeds is not None or wind is not None or not self.vehicle.drag.is_zero:
            return self._derivative_effects(q, u, u_dot, rotor_speeds, wind, motor)
        x = _checks.floats("q", q, copy=False)
        if x.ndim == 0 or x.shape[-1] != 12:
            raise _checks.shape_error("q", "(..., 12)", x)
        if not np.isfinite(x).all():
            bad = np.argwhere(~np.isfinite(x))[0].tolist()
            raise ValueError(f"q must be finite, got {x[tuple(bad)]} at q{bad}")
        lead = x.shape[:-1]
        n = self.vehicle.n_rotors
        speeds = _checks.floats("u", u, copy=False)
        if speeds.ndim == 0 or speeds.shape[-1] != n:
            raise _checks.shape_error("u", f"(..., {n})", speeds)
        try:
            speeds = np.broadcast_to(speeds, lead + (n,))
        except ValueError:
            raise _checks.shape_error("u", f"{lead + (n,)} (broadcastable to q's leading axes)", speeds) from None
        rates = None
        if u_dot is not None:
            rates = _checks.floats("u_dot", u_dot, copy=False)
            try:
                rates = np.ascontiguousarray(np.broadcast_to(rates, lead + (n,)).reshape(-1, n))
            except ValueError:
                raise _checks.shape_error("u_dot", f"{lead + (n,)}", rates) from None
        if rates is not None and not np.isfinite(rates).all():
            bad = np.argwhere(~np.isfinite(rates))[0].tolist()
            raise ValueError(f"u_dot must be finite, got {rates[tuple(bad)]} at u_dot{bad}")
        out = np.asarray(
            self._core.derivative(
                np.ascontiguousarray(x.reshape(-1, 12)), np.ascontiguousarray(speeds.reshape(-1, n)), rates
            )
        )
        if not np.isfinite(out).all():
            row = int(np.argwhere(~np.isfinite(out))[0][0])
            raise ValueError(
                "q, u and u_dot must give a finite derivative for this vehicle (they overflow double precision), "
                f"got a non-finite derivative at sample {row}: max |q| = {_checks.number(np.abs(x.reshape(-1, 12)[row]).max())}, "
                f"max |u| = {_checks.number(np.abs(speeds.reshape(-1, n)[row]).max())}"
            )
        return out.reshape(lead + (12,))

    def _derivative_effects(self, q: Any, u: Any, u_dot: Any, rotor_speeds: Any, wind: Any, motor: bool) -> Any:
        """:meth:`derivative` with motors, drag or wind."""
        x = _checks.floats("q", q)
        if x.ndim == 0 or x.shape[-1] != 12:
            raise _checks.shape_error("q", "(..., 12)", x)
        if not np.isfinite(x).all():
            bad = np.argwhere(~np.isfinite(x))[0].tolist()
            raise ValueError(f"q must be finite, got {x[tuple(bad)]} at q{bad}")
        lead = x.shape[:-1]
        n = self.vehicle.n_rotors

        def rows(name: str, value: Any, width: int) -> np.ndarray | None:
            if value is None:
                return None
            arr = _checks.floats(name, value)
            try:
                return np.ascontiguousarray(np.broadcast_to(arr, lead + (width,)).reshape(-1, width))
            except ValueError:
                raise _checks.shape_error(name, f"{lead + (width,)} (broadcastable)", arr) from None

        commands = rows("u", u, n)
        if commands is None:
            raise TypeError("u must be an array of rotor speeds (..., n_rotors), got None")
        q_dot, rates = self._core.derivative_effects(
            np.ascontiguousarray(x.reshape(-1, 12)),
            commands,
            rows("rotor_speeds", rotor_speeds, n),
            rows("u_dot", u_dot, n),
            rows("wind", wind, 3),
        )
        q_dot = np.asarray(q_dot).reshape(lead + (12,))
        if not np.isfinite(q_dot).all():
            raise ValueError(
                "q, u, rotor_speeds and wind must give a finite derivative for this vehicle (they overflow "
                "double precision), got a non-finite derivative"
            )
        if motor:
            return q_dot, np.asarray(rates).reshape(lead + (n,))
        return q_dot

    # ---- linearization (docs/design.md section 8) -------------------------------------------

    def jacobian(self, q: Any, u: Any, rotor_speeds: Any = None, wind: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """The exact Jacobians ``(A, B)`` of the continuous dynamics ``z_dot = f(z, u)`` in
        canonical coordinates at ``q`` (..., 12) and rotor commands ``u`` (..., n_rotors),
        by forward-mode automatic differentiation through the same Rust model code (dual
        numbers; no finite differences, no hand-derived copy).

        ``z = q`` (A (..., 12, 12), B (..., 12, n)) with the ideal motor; with a first-order
        motor the rotor speeds join the state, ``z = [q, rotor_speeds]`` (A (..., 12 + n,
        12 + n), B (..., 12 + n, n) with respect to the command), the rotors turning at
        ``rotor_speeds`` (default: the command clamped to the motor's bounds). ``wind``
        (3,) or (..., 3), m/s in the world frame, is held as given. The leading axes batch
        (rayon, GIL released)."""
        return self._linearize("continuous", q, u, rotor_speeds, wind)

    def step_jacobian(
        self, q: Any, u: Any, rotor_speeds: Any = None, wind: Any = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The exact Jacobians ``(A_d, B_d)`` of one step of this simulator's scheme,
        ``z_next = F(z, u)`` with the command held over the step (the rollouts' step: the
        model's native coordinates, the scheme's stages, back to ``q``); shapes and arguments
        as :meth:`jacobian`."""
        return self._linearize("step", q, u, rotor_speeds, wind)

    def _linearize(self, kind: str, q: Any, u: Any, rotor_speeds: Any, wind: Any) -> tuple[np.ndarray, np.ndarray]:
        x = _checks.floats("q", q)
        if x.ndim == 0 or x.shape[-1] != 12:
            raise _checks.shape_error("q", "(..., 12)", x)
        lead = x.shape[:-1]
        n = self.vehicle.n_rotors

        def rows(name: str, value: Any, width: int) -> np.ndarray | None:
            if value is None:
                return None
            arr = _checks.floats(name, value)
            try:
                return np.ascontiguousarray(np.broadcast_to(arr, lead + (width,)).reshape(-1, width))
            except ValueError:
                raise _checks.shape_error(name, f"{lead + (width,)} (broadcastable to q's leading axes)", arr) from None

        commands = rows("u", u, n)
        if commands is None:
            raise TypeError("u must be an array of rotor commands (..., n_rotors), got None")
        _, a, b = self._core_linearize(kind, x, commands, rows("rotor_speeds", rotor_speeds, n), rows("wind", wind, 3))
        nz = a.shape[-1]
        return a.reshape(lead + (nz, nz)), b.reshape(lead + (nz, n))

    def _core_linearize(
        self, kind: str, x: np.ndarray, u: np.ndarray, speeds: np.ndarray | None, wind: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _core.linearize(self._core, kind, np.ascontiguousarray(x.reshape(-1, 12)), u, speeds, wind)


@dataclass(frozen=True)
class Trim:
    """A steady flight condition (:func:`trim`)."""

    #: Canonical ``q = [0, eta, velocity, eta_dot]`` (12,).
    q: np.ndarray
    #: The rotor speeds, which are also the commands, rad/s (n,).
    rotor_speeds: np.ndarray
    #: Newton iterations taken.
    iterations: int
    #: ``max |residual|`` of ``p_ddot`` and ``eta_ddot`` at the solution.
    residual: float
    #: The simulator the condition was trimmed for (its model, sequence, vehicle).
    simulator: Simulator


def trim(
    vehicle: Vehicle,
    velocity: Any = (0.0, 0.0, 0.0),
    yaw_rate: float = 0.0,
    model: str = "rel",
    *,
    wind: Any = (0.0, 0.0, 0.0),
    **simulator: Any,
) -> Trim:
    """The attitude and rotor speeds of steady flight at the world ``velocity`` (m/s, heading
    0) turning at ``yaw_rate`` (rad/s) about the world vertical, for ``model`` (and any other
    :class:`Simulator` argument: ``sequence``, ``gyroscopic``, ...): hover, a steady climb
    or descent, forward flight against the drag, a level turn. Solved in Rust by Newton's
    method on the exact Jacobian (docs/design.md section 8).

    Raises ValueError naming the argument when no trim exists (a velocity the rotors cannot
    sustain against the drag or within the motor's speed limits, a turn with a sequence whose
    first axis is not z), or when the allocation matrix is singular."""
    sim = Simulator(vehicle, model=model, **simulator)
    v = _checks.floats("velocity", velocity)
    if v.shape != (3,):
        raise _checks.shape_error("velocity", "(3,)", v)
    w = _checks.floats("wind", wind)
    if w.shape != (3,):
        raise _checks.shape_error("wind", "(3,)", w)
    rate = _checks.real("yaw_rate", yaw_rate)
    q, speeds, iterations, residual = _core.trim(sim._core, v.tolist(), rate, w.tolist())
    return Trim(np.asarray(q), np.asarray(speeds), int(iterations), float(residual), sim)
