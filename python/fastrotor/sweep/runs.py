"""What one sweep point is: an open-loop rollout (:class:`OpenLoopRun`) or a closed loop
(:class:`ClosedLoopRun`), and how a chunk of points becomes batched Rust calls.

A chunk is cut into *groups* of points that share everything the Rust call shares and into the
fewest calls whose records fit :data:`RECORD_BUDGET`; a group is one batched call:

- open loop: vehicles (:class:`fastrotor.VehicleBatch`), initial states and held inputs are per
  trajectory, so a chunk is one group; a :class:`fastrotor.Sinusoid` is one per call, so points
  that differ in a ``u.*`` axis of a sinusoidal input form one group per distinct sinusoid;
- closed loop: the gains are per trajectory (:meth:`fastrotor.ClosedLoop.run_batch`); points
  that differ in the vehicle, the initial state or the reference form one group each.

Every trajectory of a batch equals, bit for bit, the same trajectory alone (the core's
guarantee), so the results do not depend on the chunking.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from .. import _checks
from ..control import PID, ClosedLoop, Gains, References, reference_state
from ..errors import IntegrationError, SingularityError
from ..simulator import Simulator, Sinusoid, VehicleBatch
from ..vehicle import Drag, Motor, Rotor, Vehicle
from .axes import INERTIA, LOOPS, TERMS, Axis

#: Point status codes (the ``status`` variable; CF ``flag_values`` / ``flag_meanings``).
STATUS = ("ok", "singularity", "non_finite", "attitude_limit", "saturated")
#: Statuses that mean the point failed: its reduced values are masked (NaN).
FAILED = ("singularity", "non_finite")
#: Records (stored samples of all trajectories of one Rust call) are kept below this many
#: bytes: a chunk whose records would exceed it is run as several batched calls.
RECORD_BUDGET = 64 * 2**20


def _sha(arr: np.ndarray) -> str:
    import hashlib

    return hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest()[:16]


def _vehicle_from(d: dict[str, Any]) -> Vehicle:
    """The vehicle of :meth:`Vehicle.to_dict`'s ``d``, every field (motor, drag and
    gyroscopic sum included: a run rebuilt on a worker flies the vehicle it was built with)."""
    return Vehicle(
        mass=d["mass"],
        inertia=d["inertia"],
        rotors=tuple(Rotor(tuple(r["position"]), r["spin"]) for r in d["rotors"]),
        k_thrust=d["k_thrust"],
        k_drag=d["k_drag"],
        rotor_inertia=d["rotor_inertia"],
        gravity=d["gravity"],
        name=d["name"],
        motor=Motor(**d["motor"]),
        drag=Drag(**{k: tuple(v) for k, v in d["drag"].items()}),
        gyroscopic_sum=d["gyroscopic_sum"],
    )


def _fresh(x: Any) -> Any:
    """A copy in freshly allocated memory: Dask's pickle-5 transport can hand arrays back in
    unaligned buffers, which the Rust boundary rejects."""
    if isinstance(x, np.ndarray):
        y = np.array(x, copy=True)
        y.setflags(write=x.flags.writeable)
        return y
    if isinstance(x, Sinusoid):
        return Sinusoid(*(np.array(a) for a in x._fields()))
    return x


def _rebuild(cls: type, state: dict[str, Any]) -> Any:
    """Unpickle a run without validating it again (it was validated where it was built)."""
    obj: Any = object.__new__(cls)
    for k, v in state.items():
        object.__setattr__(obj, k, v)
    return obj


# ------------------------------------------------------------------------------ open loop


@dataclass(frozen=True, eq=False)
class OpenLoopRun:
    """An open-loop rollout per point: ``vehicle`` under inputs ``u`` (a
    :class:`fastrotor.Sinusoid`, evaluated at every stage time, or an ``(N, n_rotors)`` array
    held over each step) for ``steps`` steps of ``dt`` s from ``q0`` (12,) (default 0), with
    ``model``, ``scheme``, ``sequence``, ``gyroscopic``, ``rotor_acceleration``,
    ``singularity_tolerance`` and ``kernel`` as in :class:`fastrotor.Simulator`."""

    vehicle: Vehicle
    u: Any
    steps: int | None = None
    model: str = "rel"
    scheme: str = "ode3"
    dt: float = 0.01
    q0: Any = None
    sequence: str = "zyx"
    gyroscopic: bool = True
    rotor_acceleration: bool = False
    singularity_tolerance: float = 1e-6
    kernel: str = "auto"

    def __post_init__(self) -> None:
        sim = self.simulator()  # validates the settings (ValueError / TypeError naming them)
        object.__setattr__(self, "model", sim.model)
        object.__setattr__(self, "scheme", sim.scheme)
        object.__setattr__(self, "dt", sim.dt)
        object.__setattr__(self, "sequence", sim.sequence)
        q0 = np.zeros(12) if self.q0 is None else _checks.floats("q0", self.q0)
        if q0.shape != (12,):
            raise _checks.shape_error("q0", "(12,)", q0)
        if not np.isfinite(q0).all():
            raise ValueError(f"q0 must be finite, got {q0.tolist()}")
        q0.setflags(write=False)
        object.__setattr__(self, "q0", q0)
        n = self.vehicle.n_rotors
        if isinstance(self.u, Sinusoid):
            if self.steps is None:
                raise ValueError("steps must be given (an int >= 0) when u is a Sinusoid, got None")
            object.__setattr__(self, "steps", _checks.integer("steps", self.steps, minimum=0))
            self.u.arrays(n)  # checks the rotor count
        else:
            if callable(self.u):
                raise TypeError(f"u must be a fastrotor.Sinusoid or an (N, {n}) array, got {type(self.u).__name__}")
            u = _checks.floats("u", self.u)
            if u.ndim != 2 or u.shape[1] != n:
                raise _checks.shape_error("u", f"(N, {n}) (shared by every point)", u)
            if self.steps is not None and _checks.integer("steps", self.steps, minimum=0) != u.shape[0]:
                raise ValueError(f"steps must equal the number of input rows N = {u.shape[0]}, got {self.steps}")
            u.setflags(write=False)
            object.__setattr__(self, "u", u)
            object.__setattr__(self, "steps", u.shape[0])
        sim.rollout(self.q0, self.u, self.steps if isinstance(self.u, Sinusoid) else None, on_error="nan")

    def __reduce__(self) -> Any:
        state = {f.name: _fresh(getattr(self, f.name)) for f in dataclasses.fields(self)}
        state["vehicle"] = self.vehicle.to_dict()
        return (_rebuild_open, (state,))

    @property
    def sinusoidal(self) -> bool:
        return isinstance(self.u, Sinusoid)

    @property
    def kind(self) -> str:
        return "open_loop"

    def simulator(
        self,
        record_every: int | None = None,
        model: str | None = None,
        scheme: str | None = None,
        vehicle: Vehicle | None = None,
    ) -> Simulator:
        """The simulator of this run; ``record_every=None`` keeps the final state only."""
        return Simulator(
            self.vehicle if vehicle is None else vehicle,
            model=self.model if model is None else model,
            scheme=self.scheme if scheme is None else scheme,
            dt=self.dt,
            sequence=self.sequence,
            gyroscopic=self.gyroscopic,
            rotor_acceleration=self.rotor_acceleration,
            singularity_tolerance=self.singularity_tolerance,
            record_every=1 if record_every is None else record_every,
            record="final" if record_every is None else "all",
            kernel=self.kernel,
        )

    def times(self, every: int) -> np.ndarray:
        return np.arange(0, cast(int, self.steps) + 1, every) * self.dt

    def describe(self) -> dict[str, Any]:
        if self.sinusoidal:
            u: Any = {
                "kind": "sinusoid",
                **{f: getattr(self.u, f).tolist() for f in ("offset", "amplitude", "omega", "phase")},
            }
        else:
            u = {
                "kind": "held",
                "shape": list(self.u.shape),
                "sha256_16": _sha(self.u),
                "mean": self.u.mean(axis=0).tolist(),
            }
        return {
            "kind": "open_loop",
            "vehicle": self.vehicle.to_dict(),
            "u": u,
            "steps": self.steps,
            "model": self.model,
            "scheme": self.scheme,
            "dt": self.dt,
            "q0": self.q0.tolist(),
            "sequence": self.sequence,
            "gyroscopic": self.gyroscopic,
            "rotor_acceleration": self.rotor_acceleration,
            "singularity_tolerance": self.singularity_tolerance,
        }

    def description(self) -> str:
        u = "sinusoidal inputs" if self.sinusoidal else "held inputs"
        return (
            f"open-loop rollouts: model {self.model}, scheme {self.scheme}, dt {self.dt:g} s, {self.steps} steps, "
            f"{u}, vehicle {self.vehicle.name or 'custom'}, sequence {self.sequence}"
        )

    # -- a chunk ------------------------------------------------------------------------------

    def check(self, values: dict[str, np.ndarray], axes: Sequence[Axis]) -> None:
        """Raise ValueError if these points are not valid inputs (runs them, final state only)."""
        b = self.batch(values, axes)
        for idx, u in b.groups:
            b.rollout(idx, u, None, None)

    def batch(self, values: dict[str, np.ndarray], axes: Sequence[Axis]) -> OpenLoopBatch:
        """The chunk's inputs: per-point vehicles, initial states and inputs."""
        size = len(next(iter(values.values()))) if values else 1
        vehicles = _vehicles(self.vehicle, size, values, axes)
        q0 = _states(self.q0, size, values, axes)
        groups: list[tuple[np.ndarray, Any]] = []
        u_axes = [a for a in axes if a.group in ("sinusoid", "held")]
        if not u_axes:
            groups.append((np.arange(size), self.u))
        elif self.sinusoidal:
            n = self.vehicle.n_rotors
            rows = np.broadcast_to(np.stack([np.broadcast_to(a, (n,)) for a in self.u.arrays(n)]), (size, 4, n)).copy()
            slot = {"offset": 0, "amplitude": 1, "omega": 2, "phase": 3}
            for a in u_axes:
                col = slice(None) if a.index is None else a.index
                rows[:, slot[a.field], col] = values[a.name][:, None] if a.index is None else values[a.name]
            flat = rows.reshape(size, -1)
            uniq, inverse = np.unique(flat, axis=0, return_inverse=True)
            for g, row in enumerate(uniq):
                r = row.reshape(4, n)
                groups.append((np.flatnonzero(inverse.reshape(-1) == g), Sinusoid(r[0], r[1], r[2], r[3])))
        else:
            n = self.vehicle.n_rotors
            add = np.zeros((size, n))
            scale = np.ones((size, n))
            for a in u_axes:
                target = add if a.field == "add" else scale
                col = slice(None) if a.index is None else a.index
                target[:, col] = values[a.name][:, None] if a.index is None else values[a.name]
            groups.append((np.arange(size), _HeldInputs(self.u, scale, add)))
        return OpenLoopBatch(self, size, q0, vehicles, groups)


def _rebuild_open(state: dict[str, Any]) -> OpenLoopRun:
    state = {k: _fresh(v) for k, v in state.items()}
    state["vehicle"] = _vehicle_from(state["vehicle"])
    return _rebuild(OpenLoopRun, state)


@dataclass(frozen=True, eq=False)
class _HeldInputs:
    """Per-point held inputs ``base * scale[b] + add[b]`` (built per call, not per chunk)."""

    base: np.ndarray
    scale: np.ndarray
    add: np.ndarray

    def take(self, idx: np.ndarray) -> np.ndarray:
        u = self.base[None, :, :] * self.scale[idx, None, :] + self.add[idx, None, :]
        if not (np.isfinite(u).all() and (u >= 0).all()):
            b, k, i = np.argwhere(~(np.isfinite(u) & (u >= 0)))[0]
            raise ValueError(
                f"u.add / u.scale give rotor {i} a speed of {u[b, k, i]!r} rad/s at step {k}; speeds must be finite and >= 0"
            )
        return u


def _vehicles(base: Vehicle, size: int, values: dict[str, np.ndarray], axes: Sequence[Axis]) -> VehicleBatch | None:
    vaxes = [a for a in axes if a.group in ("vehicle", "inertia", "rotor")]
    if not vaxes:
        return None
    fields: dict[str, np.ndarray] = {}
    p = base._parts()
    for a in vaxes:
        v = values[a.name]
        if a.group == "vehicle":
            fields[a.field] = v
        elif a.group == "inertia":
            j = fields.setdefault("inertia", np.broadcast_to(p["inertia"].reshape(3, 3), (size, 3, 3)).copy())
            r, c = INERTIA[a.field]
            j[:, r, c] = v
            j[:, c, r] = v
        elif a.field == "spin":
            s = fields.setdefault("spins", np.broadcast_to(p["spins"], (size, base.n_rotors)).copy())
            s[:, a.index] = v
        else:
            pos = fields.setdefault(
                "positions", np.broadcast_to(p["positions"].reshape(-1, 3), (size, base.n_rotors, 3)).copy()
            )
            pos[:, a.index, "xyz".index(a.field)] = v
    return VehicleBatch.around(base, size, **fields)


def _states(base: np.ndarray, size: int, values: dict[str, np.ndarray], axes: Sequence[Axis]) -> np.ndarray:
    q0 = np.broadcast_to(base, (size, 12)).copy()
    for a in axes:
        if a.group == "q0":
            q0[:, a.index] = values[a.name]
    return q0


def _take(vehicles: VehicleBatch | None, idx: np.ndarray) -> VehicleBatch | None:
    if vehicles is None:
        return None
    return VehicleBatch(**{f: getattr(vehicles, f)[idx] for f in vehicles.fields()})


def slices(idx: np.ndarray, per_point_bytes: int) -> Iterator[np.ndarray]:
    """``idx`` cut into the fewest equal runs whose records fit :data:`RECORD_BUDGET`."""
    most = max(1, RECORD_BUDGET // max(1, per_point_bytes))
    parts = max(1, math.ceil(idx.size / most))
    yield from (s for s in np.array_split(idx, parts) if s.size)


@dataclass
class Outcome:
    """What one batched call returned, for the reducers: ``q`` (b, S, 12) the recorded samples
    every ``every`` steps (open loop) or control periods (closed loop), None when no reducer
    needs records; ``final`` (b, 12); ``results`` (closed loop) the :class:`ClosedLoopResult`
    list; ``reference`` a callable giving the same points' full trajectories under another
    model (open loop)."""

    run: Any
    idx: np.ndarray
    q: np.ndarray | None
    every: int | None
    final: np.ndarray | None = None
    results: list[Any] | None = None
    reference: Any = None
    batch: Any = None
    group: Any = None
    threads: int | None = None


@dataclass(frozen=True, eq=False)
class OpenLoopBatch:
    run: OpenLoopRun
    size: int
    q0: np.ndarray
    vehicles: VehicleBatch | None
    groups: list[tuple[np.ndarray, Any]]

    def rollout(
        self,
        idx: np.ndarray,
        u: Any,
        every: int | None,
        threads: int | None,
        model: str | None = None,
        scheme: str | None = None,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        sim = self.run.simulator(every, model=model, scheme=scheme)
        inputs = u.take(idx) if isinstance(u, _HeldInputs) else u
        return sim.rollout(
            self.q0[idx],
            inputs,
            self.run.steps if isinstance(u, Sinusoid) else None,
            threads=threads,
            on_error="nan",
            vehicles=_take(self.vehicles, idx),
            out=out,
        )

    def failure(self, b: int, u: Any) -> tuple[str, int, float]:
        """Status, step and time of point ``b``'s failure, from its rollout alone (bit for bit
        its trajectory in the batch)."""
        idx = np.array([b])
        vehicle = self.run.vehicle if self.vehicles is None else self.vehicles.vehicle(b)
        sim = self.run.simulator(None, vehicle=vehicle)
        inputs = u.take(idx)[0] if isinstance(u, _HeldInputs) else u
        try:
            sim.rollout(self.q0[b], inputs, self.run.steps if isinstance(u, Sinusoid) else None)
        except SingularityError as exc:
            return "singularity", int(exc.step), float(exc.time)
        except IntegrationError as exc:
            return "non_finite", int(exc.step), float(exc.time)
        raise RuntimeError(f"point {b} failed in its batch but not alone")  # pragma: no cover - core guarantee

    def execute(
        self, reducers: Sequence[Any], every: int | None, threads: int | None
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        out = _allocate(reducers, self.run, self.size)
        status = _status_arrays(self.size)
        samples = 1 if every is None else cast(int, self.run.steps) // every + 1
        per_point = samples * 12 * 8
        if any(isinstance(u, _HeldInputs) for _, u in self.groups):
            per_point += self.run.u.nbytes  # the per-point inputs of a call
        buffer: np.ndarray | None = None
        for idx, u in self.groups:
            for part in slices(idx, per_point):
                shape = (part.size, samples, 12)
                if buffer is None or buffer.shape[0] < part.size:
                    buffer = np.empty(shape)
                q = self.rollout(part, u, every, threads, out=buffer[: part.size])
                final = q[:, -1, :]
                bad = np.flatnonzero(~np.isfinite(final).all(axis=1))
                for k in bad:
                    name, step, time = self.failure(int(part[k]), u)
                    status["status"][part[k]] = STATUS.index(name)
                    status["status_step"][part[k]] = step
                    status["status_time"][part[k]] = time

                def reference(model: str, scheme: str | None, part: np.ndarray = part, u: Any = u) -> np.ndarray:
                    return self.rollout(part, u, 1, threads, model=model, scheme=scheme)

                o = Outcome(
                    self.run,
                    part,
                    q if every is not None else None,
                    every,
                    final=final,
                    reference=reference,
                    batch=self,
                    threads=threads,
                )
                for r in reducers:
                    for k, v in r.reduce(o).items():
                        out[k][part] = v
        return out, status


# ---------------------------------------------------------------------------- closed loop


def _loop_settings(loop: ClosedLoop) -> dict[str, Any]:
    return dict(
        plant=loop.plant,
        compensation=loop.compensation,
        dt=loop.dt,
        control_every=loop.control_every,
        scheme=loop.scheme,
        sequence=loop.sequence,
        gyroscopic=loop.gyroscopic,
        speed_limits=loop.speed_limits,
        max_tilt=loop.max_tilt,
        gyroscopic_compensation=loop.gyroscopic_compensation,
        anti_windup=loop.anti_windup,
        transient=loop.transient,
        criterion=loop.criterion,
    )


_GAIN_SLOTS = {(loop, term): 9 * li + 3 * ti for li, loop in enumerate(LOOPS) for ti, term in enumerate(TERMS)}


def _gains_of(row: np.ndarray) -> Gains:
    return Gains(PID(row[0:3], row[3:6], row[6:9]), PID(row[9:12], row[12:15], row[15:18]))


def _flat_gains(g: Gains) -> np.ndarray:
    """The 18 gains in the order of :func:`_gains_of` (position kp, ki, kd; attitude kp, ki, kd)."""
    p, a = g.position, g.attitude
    return np.concatenate([p.kp, p.ki, p.kd, a.kp, a.ki, a.kd]).astype(np.float64)


@dataclass(frozen=True, eq=False)
class ClosedLoopRun:
    """A closed loop per point: ``loop`` (a :class:`fastrotor.ClosedLoop`: vehicle, plant,
    compensation, rates, criterion) tracking ``reference`` with ``gains`` from ``q0`` (12,)
    (default: on the reference at t = 0, :func:`fastrotor.control.reference_state`) for
    ``duration`` s or ``steps`` plant steps. Axes may set the gains and their scales (per
    trajectory in one batched call), the vehicle, the initial state and numeric fields of the
    reference (a batched call per distinct value). The loop's speed limits stay those of
    ``loop`` when a vehicle axis changes the hover speed."""

    loop: ClosedLoop
    reference: Any
    gains: Gains
    q0: Any = None
    steps: int | None = None
    duration: float | None = None
    settings: dict[str, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.loop, ClosedLoop):
            raise TypeError(f"loop must be a fastrotor.ClosedLoop, got {type(self.loop).__name__}")
        if not isinstance(self.reference, References):
            raise TypeError(
                f"reference must be a fastrotor.control Hover, Step, Helix or SampledTrajectory, got {type(self.reference).__name__}"
            )
        if not isinstance(self.gains, Gains):
            raise TypeError(f"gains must be a fastrotor.Gains, got {type(self.gains).__name__}")
        steps = self.loop._steps(self.duration, self.steps)
        if steps % self.loop.control_every:
            raise ValueError(f"steps must be a multiple of control_every = {self.loop.control_every}, got {steps}")
        object.__setattr__(self, "steps", steps)
        object.__setattr__(self, "duration", None)
        q0 = (
            reference_state(self.reference, self.loop.vehicle, sequence=self.loop.sequence, max_tilt=self.loop.max_tilt)
            if self.q0 is None
            else self.q0
        )
        object.__setattr__(self, "q0", self.loop._q0(q0))
        self.q0.setflags(write=False)
        object.__setattr__(self, "settings", _loop_settings(self.loop))

    def __reduce__(self) -> Any:
        # A ClosedLoop holds compiled cores: ship its settings and rebuild it where it runs.
        return (
            _rebuild_closed,
            (self.loop.vehicle.to_dict(), self.settings, self.reference, _flat_gains(self.gains), self.q0, self.steps),
        )

    @property
    def vehicle(self) -> Vehicle:
        return self.loop.vehicle

    @property
    def kind(self) -> str:
        return "closed_loop"

    @property
    def periods(self) -> int:
        return cast(int, self.steps) // self.loop.control_every

    def times(self, every: int) -> np.ndarray:
        return np.arange(0, self.periods + 1, every) * self.loop.period

    def describe(self) -> dict[str, Any]:
        settings = {k: v for k, v in self.settings.items() if k != "criterion"}
        settings["speed_limits"] = list(settings["speed_limits"])
        ref = {"kind": type(self.reference).__name__}
        for f in dataclasses.fields(self.reference):
            v = getattr(self.reference, f.name)
            ref[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return {
            "kind": "closed_loop",
            "vehicle": self.vehicle.to_dict(),
            "loop": settings,
            "criterion": dataclasses.asdict(self.loop.criterion),
            "reference": ref,
            "gains": self.gains.to_dict(),
            "q0": self.q0.tolist(),
            "steps": self.steps,
        }

    def description(self) -> str:
        return (
            f"closed loops: plant {self.loop.plant}, compensation {self.loop.compensation}, dt {self.loop.dt:g} s, "
            f"control every {self.loop.control_every} steps, {self.steps} steps, reference {type(self.reference).__name__}, "
            f"vehicle {self.vehicle.name or 'custom'}"
        )

    def check(self, values: dict[str, np.ndarray], axes: Sequence[Axis]) -> None:
        """Raise ValueError if these points are not valid (builds their gains, vehicles,
        references and loops, each validated on construction)."""
        b = self.batch(values, axes)
        for _, vehicle, _, _ in b.groups:
            b.loop(vehicle)

    def batch(self, values: dict[str, np.ndarray], axes: Sequence[Axis]) -> ClosedLoopBatch:
        size = len(next(iter(values.values()))) if values else 1
        flat = np.broadcast_to(_flat_gains(self.gains), (size, 18)).copy()
        for a in axes:
            if a.group == "gains":
                s = _GAIN_SLOTS[(a.field, cast(str, a.term))]
                cols = slice(s, s + 3) if a.index is None else s + a.index
                flat[:, cols] = values[a.name][:, None] if a.index is None else values[a.name]
        for a in axes:
            if a.group == "scale":
                terms = TERMS if a.term is None else (a.term,)
                for t in terms:
                    s = _GAIN_SLOTS[(a.field, t)]
                    flat[:, s : s + 3] *= values[a.name][:, None]
        gains = [_gains_of(row) for row in flat]
        vehicles = _vehicles(self.vehicle, size, values, axes)
        q0 = _states(self.q0, size, values, axes)
        raxes = [a for a in axes if a.group == "reference"]
        key_cols = [q0]
        if vehicles is not None:
            key_cols += [np.asarray(getattr(vehicles, f)).reshape(size, -1) for f in vehicles.fields()]
        key_cols += [values[a.name][:, None] for a in raxes]
        uniq, inverse = np.unique(np.concatenate(key_cols, axis=1), axis=0, return_inverse=True)
        groups = []
        inverse = inverse.reshape(-1)
        for g in range(len(uniq)):
            idx = np.flatnonzero(inverse == g)
            b = int(idx[0])
            vehicle = self.vehicle if vehicles is None else vehicles.vehicle(b)
            ref = self.reference
            if raxes:
                ref = dataclasses.replace(ref, **{a.field: float(values[a.name][b]) for a in raxes})
            groups.append((idx, vehicle, ref, q0[b]))
        return ClosedLoopBatch(self, size, gains, groups)


def _rebuild_closed(
    vehicle: dict[str, Any], settings: dict[str, Any], reference: Any, gains: np.ndarray, q0: np.ndarray, steps: int
) -> ClosedLoopRun:
    loop = ClosedLoop(_vehicle_from(vehicle), **settings)
    # replace() validates and copies the reference's arrays (fresh, aligned memory).
    return ClosedLoopRun(loop, dataclasses.replace(reference), _gains_of(np.array(gains)), q0=np.array(q0), steps=steps)


@dataclass(frozen=True, eq=False)
class ClosedLoopBatch:
    run: ClosedLoopRun
    size: int
    gains: list[Gains]
    groups: list[tuple[np.ndarray, Vehicle, Any, np.ndarray]]

    def loop(self, vehicle: Vehicle) -> ClosedLoop:
        return self.run.loop if vehicle is self.run.vehicle else ClosedLoop(vehicle, **self.run.settings)

    def execute(
        self, reducers: Sequence[Any], every: int | None, threads: int | None
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        out = _allocate(reducers, self.run, self.size)
        status = _status_arrays(self.size)
        rows = 1 if every is None else self.run.periods // every + 1
        per_point = rows * (12 + 3 + 3 + 3 + 2 * self.run.vehicle.n_rotors + 1) * 8
        dt = self.run.loop.dt
        for idx, vehicle, ref, q0 in self.groups:
            loop = self.loop(vehicle)
            for part in slices(idx, per_point):
                results = loop.run_batch(
                    q0, ref, [self.gains[b] for b in part], steps=self.run.steps, record_every=every, threads=threads
                )
                for k, r in zip(part, results):
                    code = "ok" if r.status == "bounded" else r.status
                    status["status"][k] = STATUS.index(code)
                    if r.violation_time is not None:
                        status["status_time"][k] = r.violation_time
                        status["status_step"][k] = int(round(r.violation_time / dt))
                q = np.stack([cast(np.ndarray, r.q) for r in results]) if every is not None else None
                o = Outcome(
                    self.run,
                    part,
                    q,
                    every,
                    final=None if q is None else q[:, -1, :],
                    results=results,
                    batch=self,
                    group=(loop, ref, q0),
                    threads=threads,
                )
                for red in reducers:
                    for k, v in red.reduce(o).items():
                        out[k][part] = v
        return out, status


# ----------------------------------------------------------------------------------- shared


def _allocate(reducers: Sequence[Any], run: Any, size: int) -> dict[str, np.ndarray]:
    out = {}
    for r in reducers:
        for v in r.variables(run):
            fill = np.nan if np.dtype(v.dtype).kind == "f" else 0
            out[v.name] = np.full((size,) + v.shape, fill, dtype=v.dtype)
    return out


def _status_arrays(size: int) -> dict[str, np.ndarray]:
    return {
        "status": np.zeros(size, dtype=np.int8),
        "status_step": np.full(size, -1, dtype=np.int64),
        "status_time": np.full(size, np.nan),
    }


def run_chunk(
    job: Any, start: int, stop: int, values: dict[str, np.ndarray] | None, threads: Any
) -> dict[str, np.ndarray]:
    """One chunk, where it runs (in-process or on a Dask worker): the reduced values and the
    status of points ``start..stop``. ``values`` are the points' axis values (sampled sweeps)
    or None (a grid: computed from the flat index). ``threads``: the Rust threads, or a
    ``{host: task slots}`` mapping from which a worker takes its share of the host's cores."""
    if values is None:
        values = job.points.slice(start, stop)
    values = {k: np.array(v, dtype=np.float64) for k, v in values.items()}  # fresh, aligned memory
    try:
        batch = job.run.batch(values, job.points.axes)
        out, status = batch.execute(job.reducers, job.every, _threads(threads))
    except (ValueError, TypeError) as exc:
        # Indices in the message (e.g. vehicles[b]) count from the chunk's first point.
        raise type(exc)(f"sweep points {start}..{stop - 1} (indices below count from point {start}): {exc}") from None
    failed = np.isin(status["status"], [STATUS.index(s) for s in FAILED])
    if failed.any():
        for v in out.values():
            if v.dtype.kind == "f":
                v[failed] = np.nan
            elif v.dtype.kind == "b":
                v[failed] = False
    out.update(status)
    return out


def _threads(threads: Any) -> int | None:
    if not isinstance(threads, dict):
        return threads
    import os

    try:
        from distributed import get_worker

        host = get_worker().address.split("://")[-1].rsplit(":", 1)[0]
    except (ImportError, ValueError):
        return None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, cores // max(1, threads.get(host, cores)))


def to_json(obj: Any) -> str:
    def default(x: Any) -> Any:
        if isinstance(x, (np.floating, np.integer)):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
        raise TypeError(f"not JSON serializable: {type(x).__name__}")

    return json.dumps(obj, default=default, sort_keys=True)


__all__ = ["FAILED", "RECORD_BUDGET", "STATUS", "ClosedLoopRun", "OpenLoopRun", "run_chunk"]
