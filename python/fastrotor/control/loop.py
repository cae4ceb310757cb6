"""The closed loop: :class:`ClosedLoop` (runs, batches, margins, sessions), MuJoCo closed
loops side by side (:class:`Job`, :func:`run_together`), allocation and the attitude torque."""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .. import _checks, _core
from ..vehicle import Motor, Vehicle
from .gains import Gains, _choice, _vector
from .references import _Reference, _reference

#: Compensation models of the attitude inversion (from the Rust core's table).
COMPENSATIONS: tuple[str, ...] = _core.COMPENSATIONS
#: Plants a :class:`ClosedLoop` can fly: the Rust models and the MuJoCo multibody plant.
PLANTS: tuple[str, ...] = _core.MODELS + ("mujoco",)
#: Gain scalings of a margin search: all attitude gains together, or the attitude Ki alone.
SCALINGS: tuple[str, ...] = _core.SCALINGS


# ------------------------------------------------------------------------ criterion, results


@dataclass(frozen=True)
class Criterion:
    """When a closed-loop trajectory counts as unstable (module docs): attitude error
    ``max_i |e_i|`` at or above ``max_attitude_error`` (rad), a rotor saturated at or after the
    transient (``saturation_after_transient``), a non-finite state or the middle Euler angle
    within ``singularity_tolerance`` (rad) of (or across) its singular value.
    ``stop_on_violation`` stops the trajectory at its first violation (else it runs on until
    the state is non-finite or singular, to show the divergence)."""

    max_attitude_error: float = 0.5
    saturation_after_transient: bool = True
    stop_on_violation: bool = True
    singularity_tolerance: float = 1e-6

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_attitude_error", _checks.real("max_attitude_error", self.max_attitude_error))
        object.__setattr__(
            self, "singularity_tolerance", _checks.real("singularity_tolerance", self.singularity_tolerance)
        )
        for f in ("saturation_after_transient", "stop_on_violation"):
            object.__setattr__(self, f, _checks.boolean(f, getattr(self, f)))


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """One closed-loop trajectory.

    ``status``: ``"bounded"`` (stable), ``"attitude_limit"``, ``"saturated"``, ``"non_finite"``
    or ``"singularity"``; ``violation_time``: when (s, None if bounded). ``position_rmse`` (m)
    and ``attitude_rmse`` (rad) over the control samples at or after the transient;
    ``max_attitude_error`` (rad) over the run; ``saturated_samples`` of ``control_samples``.
    Records (None without ``record_every``), one row per recorded control sample, NaN after a
    stop: ``t`` (S,), ``q`` (S, 12), ``p_ref`` (S, 3), ``eta_ref`` (S, 3), ``attitude_error``
    (S, 3), ``u`` (S, n_rotors) the speeds commanded at ``t`` and held for one period,
    ``saturated`` (S,) rotors clipped.
    """

    status: str
    violation_time: float | None
    position_rmse: float
    attitude_rmse: float
    max_attitude_error: float
    saturated_samples: int
    control_samples: int
    t: np.ndarray | None = None
    q: np.ndarray | None = None
    p_ref: np.ndarray | None = None
    eta_ref: np.ndarray | None = None
    attitude_error: np.ndarray | None = None
    u: np.ndarray | None = None
    saturated: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        return self.status == "bounded"

    @property
    def position_error(self) -> np.ndarray | None:
        """``p_ref - p`` (S, 3), m."""
        if self.q is None or self.p_ref is None:
            return None
        return self.p_ref - self.q[:, 0:3]

    @classmethod
    def _of(cls, out: Any, extra: dict[str, Any] | None = None) -> ClosedLoopResult:
        """From a ``fastrotor._core.Outcome``."""
        s, rec = out.summary, out.records
        records: dict[str, Any] = {}
        if rec is not None:
            records = dict(
                t=rec.t,
                q=rec.q,
                p_ref=rec.p_ref,
                eta_ref=rec.eta_ref,
                attitude_error=rec.attitude_error,
                u=rec.u,
                saturated=rec.saturated,
            )
        return cls(
            status=s.status,
            violation_time=s.time,
            position_rmse=s.position_rmse,
            attitude_rmse=s.attitude_rmse,
            max_attitude_error=s.max_attitude_error,
            saturated_samples=s.saturated_samples,
            control_samples=s.control_samples,
            extra=dict(extra or {}),
            **records,
        )

    def summary(self) -> dict[str, Any]:
        """The scalar results, JSON-ready."""
        d = {
            "status": self.status,
            "stable": self.stable,
            "violation_time": self.violation_time,
            "position_rmse": _finite_or_none(self.position_rmse),
            "attitude_rmse": _finite_or_none(self.attitude_rmse),
            "max_attitude_error": _finite_or_none(self.max_attitude_error),
            "saturated_samples": self.saturated_samples,
            "control_samples": self.control_samples,
        }
        d.update(self.extra)
        return d


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class Margin:
    """A stability margin: ``margin`` is the largest stable scale found, ``unstable`` the
    smallest unstable one above it (``inf`` if none up to ``max_scale``), after
    ``evaluations`` trajectories in ``batches`` batches; ``monotone`` is False if a stable scale
    was found above an unstable one."""

    margin: float
    unstable: float
    evaluations: int
    batches: int
    monotone: bool
    scaling: str
    wall_time: float

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["unstable"] = _finite_or_none(self.unstable)
        return d


# ------------------------------------------------------------------------------ closed loop


class ClosedLoop:
    """A vehicle flown by the tracking controller on a plant.

    Parameters
    ----------
    vehicle : :class:`fastrotor.Vehicle`.
    plant : ``"ne"`` (Newton-Euler, Rust; default), ``"el"``, ``"rel"`` (the other Rust models)
        or ``"mujoco"`` (the multibody plant of :mod:`fastrotor.mujoco`, stepped from Python).
    compensation : ``"el"``, ``"rel"`` (default) or ``"none"``: the attitude model inverted.
    dt : plant step, s (default 1e-3; MuJoCo's time step for ``"mujoco"``).
    control_every : plant steps per control period (default 2: 500 Hz).
    scheme : Runge-Kutta scheme of the Rust plants (default ``"ode3"``).
    sequence : Euler sequence of ``eta`` (default ``"zyx"``).
    gyroscopic : the plant's gyroscopic torque (Rust plants; MuJoCo always has it).
    rotor_acceleration : the plant's rotor-acceleration reaction ``-Jr sum s_i u_dot_i e3``
        (Rust plants, default False; it acts with a first-order motor, whose speeds change
        within a period; MuJoCo always has it through its rotor servos).
    speed_limits : ``(u_min, u_max)`` rad/s (default ``(0, 2 u_hover)``).
    max_tilt : largest desired tilt, rad, in (0, pi/2) (default 0.8).
    gyroscopic_compensation : remove ``M_g`` in ``el`` and ``rel`` (default True).
    anti_windup : conditional integration while saturated (default True).
    transient : RMSE and the saturation criterion start at this time, s (default 5).
    criterion : :class:`Criterion`.
    attitude_hold : ``None`` (default: the cascade) or angles ``eta_h`` (3,) rad: the attitude loop
        alone. The position loop is off, the attitude reference is ``eta_h`` held (no
        feed-forward) and the thrust balances the weight along the vertical
        (``T = m g / (R(eta) e3)_z``); the reference given to :meth:`run` only sets the recorded
        position error. With r-E-L on a Rust plant and the control period going to zero the loop
        is exactly ``eta_ddot = Kp e + Ki int(e) + Kd e_dot`` at every attitude, stable iff
        ``ki < kp kd`` per axis (Routh-Hurwitz).
    motor_lead : ``None`` (default) or a time constant ``tau_l`` s > 0, for a vehicle with a
        first-order motor: the lead on the command. The controller runs the motor model on its
        own commands and commands ``c = u_hat + K (u_des - u_hat)``, ``K = (1 - exp(-T / tau_l))
        / (1 - exp(-T / tau_m))``, so that at the samples the motor follows the allocated speeds
        ``u_des`` with time constant ``tau_l`` instead of ``tau_m`` (the lead-lag
        ``(1 + tau_m s) / (1 + tau_l s)``); clipped commands count as saturated rotors.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        *,
        plant: str = "ne",
        compensation: str = "rel",
        dt: float = 1e-3,
        control_every: int = 2,
        scheme: str = "ode3",
        sequence: str = "zyx",
        gyroscopic: bool = True,
        rotor_acceleration: bool = False,
        speed_limits: Any = None,
        max_tilt: float = 0.8,
        gyroscopic_compensation: bool = True,
        anti_windup: bool = True,
        transient: float = 5.0,
        criterion: Criterion | None = None,
        attitude_hold: Any = None,
        motor_lead: float | None = None,
    ) -> None:
        if not isinstance(vehicle, Vehicle):
            raise TypeError(f"vehicle must be a fastrotor.Vehicle, got {type(vehicle).__name__}")
        self.vehicle = vehicle
        self.plant = _choice("plant", plant, PLANTS)
        self.dt = _checks.real("dt", dt)
        self.control_every = _checks.integer("control_every", control_every, minimum=1)
        self.gyroscopic = _checks.boolean("gyroscopic", gyroscopic)
        self.rotor_acceleration = _checks.boolean("rotor_acceleration", rotor_acceleration)
        limits = None
        if speed_limits is not None:
            lim = _checks.floats("speed_limits", speed_limits)
            if lim.shape != (2,):
                raise _checks.shape_error("speed_limits", "(2,) = (u_min, u_max)", lim)
            limits = (float(lim[0]), float(lim[1]))
        self.max_tilt = _checks.real("max_tilt", max_tilt)
        self.gyroscopic_compensation = _checks.boolean("gyroscopic_compensation", gyroscopic_compensation)
        self.anti_windup = _checks.boolean("anti_windup", anti_windup)
        self.transient = _checks.real("transient", transient)
        if criterion is None:
            criterion = Criterion()
        if not isinstance(criterion, Criterion):
            raise TypeError(f"criterion must be a fastrotor.control.Criterion, got {type(criterion).__name__}")
        self.criterion = criterion
        self.attitude_hold: np.ndarray | None = (
            None if attitude_hold is None else _vector("attitude_hold", attitude_hold)
        )
        # The Rust core checks the names (and resolves aliases), the speed limits (default
        # (0, 2 u_hover)) and every value.
        self._controller = _core.ControllerConfig(
            vehicle,
            compensation=_checks.string("compensation", compensation),
            speed_limits=limits,
            max_tilt=self.max_tilt,
            gyroscopic=self.gyroscopic_compensation,
            anti_windup=self.anti_windup,
            attitude_hold=None if self.attitude_hold is None else tuple(self.attitude_hold.tolist()),
            motor_lead=None if motor_lead is None else _checks.real("motor_lead", motor_lead),
        )
        self.motor_lead: float | None = self._controller.motor_lead
        self.compensation: str = self._controller.compensation
        self.speed_limits: tuple[float, float] = self._controller.speed_limits
        config = self._config(_checks.string("scheme", scheme), _checks.string("sequence", sequence), criterion)
        self.scheme: str = config.scheme
        self.sequence: str = config.sequence
        self._period: float = config.period
        self._cores: dict[Criterion, Any] = {criterion: _core.ClosedLoop(vehicle, config, self._controller)}
        self._mj: Any = None

    # -- construction helpers ------------------------------------------------------------

    def _config(self, scheme: str, sequence: str, criterion: Criterion) -> Any:
        """The plant settings, as ``fastrotor._core.ClosedLoopConfig`` (the MuJoCo plant runs
        the Rust controller with an N-E configuration it never integrates)."""
        return _core.ClosedLoopConfig(
            plant="ne" if self.plant == "mujoco" else self.plant,
            scheme=scheme,
            dt=self.dt,
            sequence=sequence,
            gyroscopic=self.gyroscopic,
            control_every=self.control_every,
            transient=self.transient,
            criterion=criterion,
            rotor_acceleration=self.rotor_acceleration,
        )

    def _core(self, criterion: Criterion) -> Any:
        """The Rust closed loop with ``criterion`` (``fastrotor._core.ClosedLoop``)."""
        if criterion not in self._cores:
            config = self._config(self.scheme, self.sequence, criterion)
            self._cores[criterion] = _core.ClosedLoop(self.vehicle, config, self._controller)
        return self._cores[criterion]

    @property
    def period(self) -> float:
        """The control period ``control_every dt``, s."""
        return self._period

    def replace(self, **changes: Any) -> ClosedLoop:
        """A copy with some settings changed."""
        kw: dict[str, Any] = dict(
            plant=self.plant,
            compensation=self.compensation,
            dt=self.dt,
            control_every=self.control_every,
            scheme=self.scheme,
            sequence=self.sequence,
            gyroscopic=self.gyroscopic,
            rotor_acceleration=self.rotor_acceleration,
            speed_limits=self.speed_limits,
            max_tilt=self.max_tilt,
            gyroscopic_compensation=self.gyroscopic_compensation,
            anti_windup=self.anti_windup,
            transient=self.transient,
            criterion=self.criterion,
            attitude_hold=self.attitude_hold,
            motor_lead=self.motor_lead,
        )
        kw.update(changes)
        return ClosedLoop(self.vehicle, **kw)

    def steps_for(self, duration: float) -> int:
        """Plant steps covering ``duration`` s (a multiple of the control period)."""
        n = _checks.steps_covering(duration, self.period, f"the control period {self.period:.6g} s")
        return _checks.integer("steps", n * self.control_every)

    def _steps(self, duration: Any, steps: Any) -> int:
        if (duration is None) == (steps is None):
            raise ValueError("give exactly one of duration (s) and steps (plant steps)")
        if steps is not None:
            return _checks.integer("steps", steps, minimum=0)
        return self.steps_for(duration)

    def _q0(self, q0: Any) -> np.ndarray:
        x = _checks.floats("q0", q0)
        if x.shape != (12,):
            raise _checks.shape_error("q0", "(12,)", x)
        return np.ascontiguousarray(x)

    @staticmethod
    def _gains(gains: Any, name: str = "gains") -> Gains:
        if not isinstance(gains, Gains):
            raise TypeError(f"{name} must be a fastrotor.control.Gains, got {type(gains).__name__}")
        return gains

    # -- rollouts ----------------------------------------------------------------------------

    def run(
        self,
        q0: Any,
        reference: Any,
        gains: Gains,
        *,
        duration: float | None = None,
        steps: int | None = None,
        record_every: int | None = 1,
        criterion: Criterion | None = None,
    ) -> ClosedLoopResult:
        """Fly one trajectory from ``q0`` (12,) tracking ``reference`` with ``gains`` for
        ``duration`` s (or ``steps`` plant steps); record every ``record_every``-th control
        sample (None: summary only). A diverging trajectory is reported in the result's
        ``status``, never raised."""
        x0 = self._q0(q0)
        ref = _reference(reference)
        g = self._gains(gains)
        n = self._steps(duration, steps)
        crit = self.criterion if criterion is None else criterion
        if record_every is not None:
            record_every = _checks.integer("record_every", record_every, minimum=1)
        if self.plant == "mujoco":
            return self._run_mujoco(x0, ref, g, n, record_every, crit)
        out = self._core(crit).run(x0, ref, g, n, record_every)
        return ClosedLoopResult._of(out)

    def run_batch(
        self,
        q0: Any,
        reference: Any,
        gains: Sequence[Gains],
        *,
        duration: float | None = None,
        steps: int | None = None,
        record_every: int | None = None,
        threads: int | None = None,
        criterion: Criterion | None = None,
    ) -> list[ClosedLoopResult]:
        """One trajectory per gain set, all from ``q0`` on ``reference``: in parallel in Rust
        with the GIL released (Rust plants; ``threads`` as in :meth:`fastrotor.Simulator.rollout`),
        side by side on a :class:`~fastrotor.mujoco.MujocoPlantBatch` for MuJoCo (:func:`run_together`).
        Equal to one-by-one :meth:`run` calls."""
        x0 = self._q0(q0)
        ref = _reference(reference)
        if isinstance(gains, Gains) or not isinstance(gains, Iterable):
            raise TypeError(f"gains must be a sequence of fastrotor.control.Gains, got {type(gains).__name__}")
        gs = [self._gains(g, f"gains[{i}]") for i, g in enumerate(gains)]
        n = self._steps(duration, steps)
        crit = self.criterion if criterion is None else criterion
        if record_every is not None:
            record_every = _checks.integer("record_every", record_every, minimum=1)
        if threads is not None:
            threads = _checks.integer("threads", threads, minimum=1)
        if self.plant == "mujoco":
            return run_together([Job(self, x0, ref, g) for g in gs], steps=n, record_every=record_every, criterion=crit)
        outs = self._core(crit).run_batch(x0, ref, gs, n, record_every, threads)
        return [ClosedLoopResult._of(o) for o in outs]

    def margin(
        self,
        q0: Any,
        reference: Any,
        gains: Gains,
        *,
        scaling: str = "attitude",
        duration: float | None = None,
        steps: int | None = None,
        start: float = 1.0,
        growth: float = 2.0,
        max_scale: float = 1e4,
        min_scale: float = 1e-4,
        rel_tol: float = 1e-3,
        points: int | None = None,
        threads: int | None = None,
    ) -> Margin:
        """The stability margin: the largest scale of the attitude gains (``scaling="attitude"``:
        kp, ki and kd together; ``"ki"``: ki alone) about ``gains`` at which the trajectory from
        ``q0`` on ``reference`` stays stable (:class:`Criterion`) for the run. Found by
        bracketing (scales ``start growth^j``) and refinement to ``rel_tol``, ``points`` scales
        per batch (default 8 for the Rust plants, run in parallel; 1 — bisection — for MuJoCo,
        whose batches fly side by side, :func:`run_together`).
        """
        x0 = self._q0(q0)
        ref = _reference(reference)
        g = self._gains(gains)
        sc = _core.scaling_name(_checks.string("scaling", scaling))
        n = self._steps(duration, steps)
        if points is None:
            points = 1 if self.plant == "mujoco" else 8
        search = _core.MarginSearch(
            start=_checks.real("start", start),
            growth=_checks.real("growth", growth),
            max_scale=_checks.real("max_scale", max_scale),
            min_scale=_checks.real("min_scale", min_scale),
            rel_tol=_checks.real("rel_tol", rel_tol),
            points=_checks.integer("points", points, minimum=1),
        )
        if threads is not None:
            threads = _checks.integer("threads", threads, minimum=1)
        tic = time.perf_counter()
        if self.plant == "mujoco":

            def evaluate(scales: list[float]) -> list[bool]:
                jobs = [Job(self, x0, ref, _scale(g, sc, s)) for s in scales]
                return [r.stable for r in run_together(jobs, steps=n, record_every=None, criterion=self.criterion)]

            m = _core.search_margin(evaluate, search)
        else:
            m = self._core(self.criterion).margin(x0, ref, g, sc, n, search, threads)
        return Margin(
            margin=m.margin,
            unstable=m.unstable,
            evaluations=m.evaluations,
            batches=m.batches,
            monotone=m.monotone,
            scaling=sc,
            wall_time=time.perf_counter() - tic,
        )

    # -- MuJoCo --------------------------------------------------------------------------

    def _mujoco_plant(self) -> Any:
        if self._mj is None:
            from ..mujoco import MujocoPlant

            self._mj = MujocoPlant(self.vehicle, dt=self.period, sequence=self.sequence, substeps=self.control_every)
        return self._mj

    def session(
        self,
        q0: Any,
        reference: Any,
        gains: Gains,
        *,
        steps: int,
        record_every: int | None = 1,
        criterion: Criterion | None = None,
    ) -> ControlSession:
        """The controller side of one trajectory, for an external plant (see
        :class:`ControlSession`)."""
        return ControlSession(self, q0, reference, gains, steps=steps, record_every=record_every, criterion=criterion)

    def _run_mujoco(
        self, q0: np.ndarray, ref: _Reference, gains: Gains, steps: int, record_every: int | None, crit: Criterion
    ) -> ClosedLoopResult:
        import mujoco

        plant = self._mujoco_plant()
        sess = self.session(q0, ref, gains, steps=steps, record_every=record_every, criterion=crit)
        periods = steps // self.control_every
        u = sess.update(q0)
        q = plant.reset(q0, self._plant_start(u))
        bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        for _ in range(periods):
            if sess.stopped:
                break
            t_next = sess.time
            try:
                q = plant.step(u)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                sess.fail_non_finite(t_next)
                break
            if plant.data.warning[bad_qacc].number > 0:  # MuJoCo reset the simulation
                sess.fail_non_finite(t_next)
                break
            u = sess.update(q)
        return sess.result(extra={"max_rotor_speed_deviation": float(plant.max_rotor_speed_deviation)})

    def _plant_start(self, first: np.ndarray) -> np.ndarray:
        """The rotor speeds a MuJoCo run starts from, as the Rust plants do: the first command
        (ideal actuators), or with a first-order motor the controller's start, the hover speeds
        (``allocate(m g, 0)``), from which the motor then follows the first command."""
        if self.vehicle.motor.is_ideal:
            return first
        weight = self.vehicle.mass * self.vehicle.gravity
        return allocate(self.vehicle, weight, np.zeros(3), speed_limits=self.speed_limits)[0]


@dataclass(frozen=True, eq=False)
class Job:
    """One closed-loop trajectory to fly: ``loop`` from ``q0`` (12,) on ``reference`` with
    ``gains`` (for :func:`run_together`)."""

    loop: ClosedLoop
    q0: Any
    reference: Any
    gains: Gains

    def __post_init__(self) -> None:
        if not isinstance(self.loop, ClosedLoop):
            raise TypeError(f"Job.loop must be a fastrotor.control.ClosedLoop, got {type(self.loop).__name__}")
        object.__setattr__(self, "q0", self.loop._q0(self.q0))
        object.__setattr__(self, "reference", _reference(self.reference))
        object.__setattr__(self, "gains", ClosedLoop._gains(self.gains, "Job.gains"))


def run_together(
    jobs: Sequence[Job],
    *,
    steps: int | Sequence[int],
    record_every: int | None = None,
    criterion: Criterion | None = None,
) -> list[ClosedLoopResult]:
    """Fly ``jobs`` for ``steps`` plant steps each (one count for all, or one per job) and
    return their results in order (each equal to its loop's :meth:`ClosedLoop.run`;
    ``criterion`` default: each loop's own).

    Rust plants: one :meth:`ClosedLoop.run` per job. MuJoCo: every job in lockstep on one
    :class:`~fastrotor.mujoco.MujocoPlantBatch` (one control update per job and one plant
    sample per still-running job each period; a job stops at its criterion's violation), so
    the Python overhead of a period and the state conversions are shared by the batch. The
    MuJoCo jobs must share the vehicle apart from its motor, the plant step, the control period
    and the sequence (their motors, compensation, gains, references, starts, attitude holds and
    motor leads may differ).
    """
    if isinstance(jobs, Job) or not isinstance(jobs, Iterable):
        raise TypeError(f"jobs must be a sequence of fastrotor.control.Job, got {type(jobs).__name__}")
    jobs = list(jobs)
    for i, j in enumerate(jobs):
        if not isinstance(j, Job):
            raise TypeError(f"jobs[{i}] must be a fastrotor.control.Job, got {type(j).__name__}")
    if isinstance(steps, Iterable):
        ns = [_checks.integer(f"steps[{i}]", x, minimum=0) for i, x in enumerate(steps)]
        if len(ns) != len(jobs):
            raise ValueError(f"steps must be one count or one per job ({len(jobs)}), got {len(ns)} counts")
    else:
        ns = [_checks.integer("steps", steps, minimum=0)] * len(jobs)
    if record_every is not None:
        record_every = _checks.integer("record_every", record_every, minimum=1)
    mj = [i for i, j in enumerate(jobs) if j.loop.plant == "mujoco"]
    out: list[ClosedLoopResult | None] = [None] * len(jobs)
    for i, j in enumerate(jobs):
        if j.loop.plant != "mujoco":
            out[i] = j.loop.run(j.q0, j.reference, j.gains, steps=ns[i], record_every=record_every, criterion=criterion)
    if mj:
        first = jobs[mj[0]].loop

        def plant_of(lp: ClosedLoop) -> tuple[Any, ...]:
            return (lp.vehicle.replace(motor=Motor()).to_dict(), lp.dt, lp.control_every, lp.sequence)

        for i in mj:
            if plant_of(jobs[i].loop) != plant_of(first):
                raise ValueError(
                    f"jobs[{i}] must share the vehicle (apart from its motor), dt, control_every and sequence of "
                    f"jobs[{mj[0]}] to fly side by side on MuJoCo"
                )
        results = _run_mujoco_together([jobs[i] for i in mj], [ns[i] for i in mj], record_every, criterion)
        for i, r in zip(mj, results):
            out[i] = r
    return [r for r in out if r is not None]


def _run_mujoco_together(
    jobs: list[Job], steps: list[int], record_every: int | None, criterion: Criterion | None
) -> list[ClosedLoopResult]:
    from ..mujoco import MujocoPlantBatch

    loop = jobs[0].loop
    batch = MujocoPlantBatch(loop._mujoco_plant(), len(jobs), motors=[j.loop.vehicle.motor for j in jobs])
    sessions = [
        j.loop.session(
            j.q0,
            j.reference,
            j.gains,
            steps=n,
            record_every=record_every,
            criterion=j.loop.criterion if criterion is None else criterion,
        )
        for j, n in zip(jobs, steps)
    ]
    periods = np.array([n // loop.control_every for n in steps])
    q0 = np.stack([j.q0 for j in jobs])
    u = np.stack([s.update(q0[i]) for i, s in enumerate(sessions)])
    batch.reset(q0, np.stack([j.loop._plant_start(u[i]) for i, j in enumerate(jobs)]))
    for k in range(int(periods.max(initial=0))):
        active = np.array([not s.stopped for s in sessions]) & (k < periods)
        if not active.any():
            break
        q = batch.step(u, active)
        finite = np.isfinite(q).all(axis=1)
        for i in np.flatnonzero(active):
            if not finite[i]:
                # the plant failed over the period that started at the session's time
                sessions[i].fail_non_finite(sessions[i].time)
                continue
            u[i] = sessions[i].update(q[i])
    return [
        s.result(extra={"max_rotor_speed_deviation": float(batch.max_rotor_speed_deviation[i])})
        for i, s in enumerate(sessions)
    ]


def _scale(g: Gains, scaling: str, s: float) -> Gains:
    return g.scaled(attitude=s) if scaling == "attitude" else g.scaled(ki=s)


class ControlSession:
    """The controller side of one closed-loop trajectory on a plant stepped from Python: the
    Rust controller with its state, the stability monitor and the record.

    Call :meth:`update` with the plant's canonical state ``q`` at ``t = 0, T_c, 2 T_c, ...``
    (:attr:`time` is the time of the next update), hold the returned rotor speeds over one
    control period, stop when :attr:`stopped`; then :meth:`result`. ``steps`` (plant steps)
    sizes the record.
    """

    def __init__(
        self,
        loop: ClosedLoop,
        q0: Any,
        reference: Any,
        gains: Gains,
        *,
        steps: int,
        record_every: int | None = 1,
        criterion: Criterion | None = None,
    ) -> None:
        if not isinstance(loop, ClosedLoop):
            raise TypeError(f"loop must be a fastrotor.control.ClosedLoop, got {type(loop).__name__}")
        x0 = loop._q0(q0)
        ref = _reference(reference)
        g = ClosedLoop._gains(gains)
        steps = _checks.integer("steps", steps, minimum=0)
        if record_every is not None:
            record_every = _checks.integer("record_every", record_every, minimum=1)
        crit = loop.criterion if criterion is None else criterion
        # The Rust core checks steps and record_every against the control period.
        self._inner = _core.ControlSession(loop._core(crit), x0, ref, g, steps, record_every)

    def update(self, q: Any) -> np.ndarray:
        """Rotor speeds (n_rotors,) rad/s for the plant state ``q`` (12,) at :attr:`time`."""
        x = _checks.floats("q", q, copy=False)
        if x.shape != (12,):
            raise _checks.shape_error("q", "(12,)", x)
        return self._inner.update(x)

    def fail_non_finite(self, time: float) -> None:
        """Mark the trajectory failed (non-finite) at ``time`` s, e.g. when the plant broke."""
        self._inner.fail_non_finite(_checks.real("time", time))

    @property
    def time(self) -> float:
        return float(self._inner.time)

    @property
    def stopped(self) -> bool:
        return bool(self._inner.stopped)

    def result(self, extra: dict[str, Any] | None = None) -> ClosedLoopResult:
        return ClosedLoopResult._of(self._inner.outcome(), extra)


# --------------------------------------------------------------------- small public helpers


def allocate(vehicle: Vehicle, thrust: Any, torque: Any, *, speed_limits: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Rotor speeds (..., n) rad/s for thrust (...) N and rotor moment (..., 3) N m through the
    vehicle's allocation matrix (pseudo-inverse beyond four rotors), clipped to
    ``speed_limits`` (default ``(0, 2 u_hover)``); and the number of clipped rotors (...)."""
    if not isinstance(vehicle, Vehicle):
        raise TypeError(f"vehicle must be a fastrotor.Vehicle, got {type(vehicle).__name__}")
    t = _checks.floats("thrust", thrust)
    m = _checks.floats("torque", torque)
    if m.shape != t.shape + (3,):
        raise _checks.shape_error("torque", f"{t.shape + (3,)} (thrust's shape + (3,))", m)
    limits = None  # the Rust core's default, (0, 2 u_hover)
    if speed_limits is not None:
        lim = _checks.floats("speed_limits", speed_limits)
        if lim.shape != (2,):
            raise _checks.shape_error("speed_limits", "(2,) = (u_min, u_max)", lim)
        limits = (float(lim[0]), float(lim[1]))
    u, sat = _core.allocate(
        vehicle, limits, np.ascontiguousarray(t.reshape(-1)), np.ascontiguousarray(m.reshape(-1, 3))
    )
    n = vehicle.n_rotors
    return np.asarray(u).reshape(t.shape + (n,)), np.asarray(sat).astype(int).reshape(t.shape)


def attitude_torque(
    compensation: str, vehicle: Vehicle, eta: Any, eta_dot: Any, eta_ddot_cmd: Any, *, sequence: str = "zyx"
) -> np.ndarray:
    """The total body torque ``M + M_g`` (..., 3) N m that ``compensation`` commands for
    ``eta_ddot_cmd`` at ``(eta, eta_dot)`` (..., 3): ``el`` ``J_R a + C eta_dot``, ``rel``
    ``W^-T (J_R a + C eta_dot)``, ``none`` ``J W a``."""
    comp = _checks.string("compensation", compensation)
    if not isinstance(vehicle, Vehicle):
        raise TypeError(f"vehicle must be a fastrotor.Vehicle, got {type(vehicle).__name__}")
    arrs = []
    for name, v in (("eta", eta), ("eta_dot", eta_dot), ("eta_ddot_cmd", eta_ddot_cmd)):
        a = _checks.floats(name, v)
        if a.ndim == 0 or a.shape[-1] != 3:
            raise _checks.shape_error(name, "(..., 3)", a)
        arrs.append(a)
    shape = np.broadcast_shapes(*(a.shape for a in arrs))
    flat = [np.ascontiguousarray(np.broadcast_to(a, shape).reshape(-1, 3)) for a in arrs]
    inertia = np.ascontiguousarray(vehicle.inertia)
    out = _core.attitude_torque(comp, inertia, flat[0], flat[1], flat[2], _checks.string("sequence", sequence))
    return _checks.finite_result(out, "eta, eta_dot and eta_ddot_cmd").reshape(shape)
