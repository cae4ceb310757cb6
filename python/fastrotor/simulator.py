"""Simulation: :class:`Simulator` (batched rollouts, derivatives) and :class:`Sinusoid` inputs.

The canonical state is ``q = [p (3), eta (3), p_dot (3), eta_dot (3)]`` (world-frame position
and velocity, Euler angles of the chosen sequence and their rates). Every model is integrated
in its own native coordinates by the Rust core; ``q`` is what goes in and comes out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from . import _checks, _core
from .vehicle import Vehicle

MODELS = ("ne", "el", "rel")
MODEL_ALIASES = {"newton-euler": "ne", "euler-lagrange": "el", "revised-euler-lagrange": "rel"}
SCHEMES = ("ode1", "ode2", "ode3", "ode4", "ode5")
SCHEME_ALIASES = {"euler": "ode1", "heun": "ode2", "bs3": "ode3", "rk4": "ode4", "dp5": "ode5"}
#: Nominal order of accuracy of each scheme.
ORDERS = {"ode1": 1, "ode2": 2, "ode3": 3, "ode4": 4, "ode5": 5}


def _canonical(name: str, value: Any, table: tuple[str, ...], aliases: dict[str, str]) -> str:
    key = _checks.string(name, value).lower().replace("_", "-")
    key = aliases.get(key, key)
    if key not in table:
        allowed = ", ".join(repr(x) for x in table + tuple(aliases))
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return key


@dataclass(frozen=True)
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

    def _fields(self) -> tuple[np.ndarray, ...]:
        return (self.offset, self.amplitude, self.omega, self.phase)  # type: ignore[return-value]

    @property
    def n_rotors(self) -> int | None:
        """Number of rotors, or None when every argument is a scalar."""
        sizes = [a.size for a in self._fields() if a.ndim == 1]
        return sizes[0] if sizes else None

    def arrays(self, n_rotors: int) -> list[list[float]]:
        """offset, amplitude, omega, phase broadcast to ``n_rotors``."""
        if self.n_rotors not in (None, n_rotors):
            raise ValueError(f"u must have {n_rotors} rotor speeds (the vehicle's rotors), got a Sinusoid for {self.n_rotors}")
        return [np.broadcast_to(a, (n_rotors,)).astype(float).tolist() for a in self._fields()]

    def __call__(self, t: Any) -> np.ndarray:
        """Speeds at times ``t``: (...) -> (..., n_rotors)."""
        o, a, w, p = (np.asarray(x) for x in self._fields())
        tt = np.asarray(t, dtype=float)[..., None]
        return o + a * np.sin(w * tt + p)

    def rate(self, t: Any) -> np.ndarray:
        """Time derivative of the speeds at ``t``, rad/s^2."""
        o, a, w, p = (np.asarray(x) for x in self._fields())
        tt = np.asarray(t, dtype=float)[..., None]
        shape = np.broadcast_shapes(tt.shape, o.shape, a.shape, w.shape, p.shape)
        return np.broadcast_to(a * w * np.cos(w * tt + p), shape).copy()

    @classmethod
    def paper(cls) -> "Sinusoid":
        """The paper's inputs: ``u = [475.9 + 0.1 sin t, 476.2 + 0.1 sin t, 476, 476.1]`` rad/s."""
        return cls(offset=[475.9, 476.2, 476.0, 476.1], amplitude=[0.1, 0.1, 0.0, 0.0], omega=1.0)


class Simulator:
    """Fixed-step rollouts of one vehicle under one model.

    Parameters
    ----------
    vehicle : :class:`fastrotor.Vehicle`.
    model : ``"ne"`` (Newton-Euler), ``"el"`` (literature Euler-Lagrange), ``"rel"`` (revised
        Euler-Lagrange, default); aliases ``"newton-euler"``, ``"euler-lagrange"``,
        ``"revised-euler-lagrange"``.
    scheme : ``"ode1"`` .. ``"ode5"`` (default ``"ode3"``, Bogacki-Shampine); aliases
        ``"euler"``, ``"heun"``, ``"bs3"``, ``"rk4"``, ``"dp5"``.
    dt : step, s (default 0.01).
    sequence : Euler sequence of eta, one of ``fastrotor.SEQUENCES`` (default ``"zyx"``).
    gyroscopic : include the rotor gyroscopic torque ``-Jr (omega x e3) sum s_i u_i``
        (default True).
    rotor_acceleration : include the rotor-acceleration reaction ``-Jr sum s_i u_dot_i e3``
        (default False, as the paper; ``u_dot`` is exact for :class:`Sinusoid` inputs and 0 for
        held arrays).
    singularity_tolerance : a sample closer than this (rad) to the singular middle angle
        stops its trajectory with :class:`fastrotor.SingularityError` (default 1e-6).
    record_every : keep every k-th sample (steps 0, k, 2k, ...; steps must be a multiple).
    record : ``"all"`` (default) or ``"final"`` (the final state only).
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
    ) -> None:
        if not isinstance(vehicle, Vehicle):
            raise TypeError(f"vehicle must be a fastrotor.Vehicle, got {type(vehicle).__name__}")
        self.vehicle = vehicle
        self.model = _canonical("model", model, MODELS, MODEL_ALIASES)
        self.scheme = _canonical("scheme", scheme, SCHEMES, SCHEME_ALIASES)
        self.dt = _checks.real("dt", dt)
        self.sequence = _checks.string("sequence", sequence).lower()
        self.gyroscopic = _checks.boolean("gyroscopic", gyroscopic)
        self.rotor_acceleration = _checks.boolean("rotor_acceleration", rotor_acceleration)
        self.singularity_tolerance = _checks.real("singularity_tolerance", singularity_tolerance)
        self.record_every = _checks.integer("record_every", record_every, minimum=1)
        self.record = _checks.string("record", record)
        if self.record not in ("all", "final"):
            raise ValueError(f"record must be 'all' or 'final', got {record!r}")
        self._core = _core.Simulator(
            vehicle._parts(),
            self.model,
            self.scheme,
            self.dt,
            self.sequence,
            self.gyroscopic,
            self.rotor_acceleration,
            self.singularity_tolerance,
            self.record_every,
            self.record == "final",
        )

    def __repr__(self) -> str:
        return (
            f"Simulator(model={self.model!r}, scheme={self.scheme!r}, dt={self.dt}, "
            f"sequence={self.sequence!r}, gyroscopic={self.gyroscopic}, "
            f"rotor_acceleration={self.rotor_acceleration}, vehicle={self.vehicle.name or 'custom'})"
        )

    @property
    def order(self) -> int:
        """Nominal order of the scheme."""
        return ORDERS[self.scheme]

    def steps_for(self, duration: float) -> int:
        """The integer number of steps covering ``duration`` s (must be a multiple of dt)."""
        d = _checks.real("duration", duration)
        n = int(round(d / self.dt))
        if n < 0 or abs(n * self.dt - d) > 1e-9 * max(1.0, abs(d)):
            raise ValueError(f"duration must be a non-negative multiple of dt = {self.dt} s, got {duration!r}")
        return n

    def times(self, steps: int) -> np.ndarray:
        """Sample times (s) of a rollout of ``steps`` steps, as recorded."""
        steps = _checks.integer("steps", steps, minimum=0)
        if self.record == "final":
            return np.array([steps * self.dt])
        return np.arange(0, steps + 1, self.record_every) * self.dt

    def rollout(
        self,
        q0: Any,
        u: Any,
        steps: int | None = None,
        *,
        threads: int | None = None,
        on_error: Literal["raise", "nan"] = "raise",
    ) -> np.ndarray:
        """Integrate from ``q0`` under rotor speeds ``u`` (rad/s).

        ``q0``: (12,) for one trajectory or (B, 12) for a batch. ``u``: an array (N, n_rotors)
        (held over each step; shared by the batch) or (B, N, n_rotors), or a :class:`Sinusoid`
        (evaluated at every stage time) with ``steps=N``. Returns float64 (N+1, 12) or
        (B, N+1, 12) of canonical q (fewer samples with ``record_every`` / ``record``). The GIL
        is released while integrating; ``threads`` sets the thread count (default: all cores).

        A trajectory that reaches a singular or non-finite state raises
        :class:`fastrotor.SingularityError` / :class:`fastrotor.IntegrationError` naming the
        trajectory, step and time (``on_error="raise"``, default), or is returned NaN from that
        sample on (``on_error="nan"``).
        """
        x0 = _checks.floats("q0", q0)
        single = x0.ndim == 1
        if x0.shape[-1:] != (12,) or x0.ndim not in (1, 2):
            raise _checks.shape_error("q0", "(12,) or (B, 12)", x0)
        if not np.isfinite(x0).all():
            raise ValueError(f"q0 must be finite, got {x0[~np.isfinite(x0)][0]} at q0{np.argwhere(~np.isfinite(x0))[0].tolist()}")
        x0 = np.ascontiguousarray(x0.reshape(-1, 12))
        batch = x0.shape[0]
        n = self.vehicle.n_rotors
        if threads is not None:
            threads = _checks.integer("threads", threads, minimum=1)
        if on_error not in ("raise", "nan"):
            raise ValueError(f"on_error must be 'raise' or 'nan', got {on_error!r}")
        if isinstance(u, Sinusoid):
            if steps is None:
                raise ValueError("steps must be given (an int >= 0) when u is a Sinusoid, got None")
            steps = _checks.integer("steps", steps, minimum=0)
            off, amp, om, ph = u.arrays(n)
            out, failures = self._core.rollout_sinusoid(x0, off, amp, om, ph, steps, threads)
        else:
            if callable(u):
                raise TypeError(
                    "u must be an array of rotor speeds or a fastrotor.Sinusoid; "
                    f"arbitrary Python callables are not supported, got {type(u).__name__}"
                )
            speeds = _checks.floats("u", u)
            if speeds.ndim == 2 and speeds.shape[1] == n:
                speeds = np.broadcast_to(speeds, (batch,) + speeds.shape)
            elif not (speeds.ndim == 3 and speeds.shape[0] == batch and speeds.shape[2] == n):
                expected = f"(N, {n})" + ("" if single else f" or ({batch}, N, {n})")
                raise _checks.shape_error("u", expected, speeds)
            if steps is not None:
                steps = _checks.integer("steps", steps, minimum=0)
                if steps != speeds.shape[1]:
                    raise ValueError(f"steps must equal the number of input rows N = {speeds.shape[1]}, got {steps}")
            out, failures = self._core.rollout_held(x0, np.ascontiguousarray(speeds), threads)
        if failures and on_error == "raise":
            raise failures[0][1]
        return out[0] if single else out

    def derivative(self, q: Any, u: Any, u_dot: Any = None) -> np.ndarray:
        """Time derivative of canonical ``q`` (..., 12) at rotor speeds ``u`` (..., n_rotors)
        (and rotor accelerations ``u_dot``, used with ``rotor_acceleration=True``), whatever
        the model's native coordinates."""
        x = _checks.floats("q", q)
        if x.ndim == 0 or x.shape[-1] != 12:
            raise _checks.shape_error("q", "(..., 12)", x)
        lead = x.shape[:-1]
        n = self.vehicle.n_rotors
        speeds = _checks.floats("u", u)
        if speeds.ndim == 0 or speeds.shape[-1] != n:
            raise _checks.shape_error("u", f"(..., {n})", speeds)
        try:
            speeds = np.broadcast_to(speeds, lead + (n,))
        except ValueError:
            raise _checks.shape_error("u", f"{lead + (n,)} (broadcastable to q's leading axes)", speeds) from None
        rates = None
        if u_dot is not None:
            rates = _checks.floats("u_dot", u_dot)
            try:
                rates = np.ascontiguousarray(np.broadcast_to(rates, lead + (n,)).reshape(-1, n))
            except ValueError:
                raise _checks.shape_error("u_dot", f"{lead + (n,)}", rates) from None
        out = self._core.derivative(
            np.ascontiguousarray(x.reshape(-1, 12)), np.ascontiguousarray(speeds.reshape(-1, n)), rates
        )
        return np.asarray(out).reshape(lead + (12,))
