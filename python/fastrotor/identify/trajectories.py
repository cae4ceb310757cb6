"""Fit vehicle parameters to measured trajectories: :func:`fit_trajectories`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .. import _checks
from ..errors import IntegrationError
from ..metrics import BLOCKS
from ..simulator import Simulator, Sinusoid, VehicleBatch
from .parameters import Parametrization
from .solve import CHUNK_BYTES, Counter, FitResult, solve


@dataclass(frozen=True, eq=False)
class TrajectoryFitResult(FitResult):
    """A :class:`FitResult` of :func:`fit_trajectories`, plus ``predicted``: each flight's
    simulated trajectory (rows, 12) with the fitted vehicle, and ``errors``: predicted minus
    measured where a sample was fitted (NaN elsewhere)."""

    predicted: tuple[np.ndarray, ...]
    errors: tuple[np.ndarray, ...]


@dataclass
class _Flight:
    q0: np.ndarray
    u: Any  # (N, n) array or Sinusoid
    steps: int
    measured: np.ndarray  # (rows, 12)
    used: np.ndarray  # flat indices into measured.ravel()
    weight: np.ndarray  # weights of the used entries
    at: slice  # where its residuals go


@dataclass
class _Group:
    """Flights simulated in one rollout call (one input kind: all array inputs, or one
    Sinusoid)."""

    flights: list[int]
    q0: np.ndarray  # (F_g, 12)
    u: Any  # Sinusoid, shared (N, n) array, or (F_g, N, n)
    steps: int


def _per_flight(value: Any, count: int, multi: bool, array_dims: int | None = None) -> list[Any]:
    """``value`` given once for all flights, or one per flight: a list/tuple of ``count``
    entries (when ``array_dims`` is given, entries must be arrays of that many dimensions,
    so that a per-state list of numbers stays one value), or an array with one more
    dimension than ``array_dims``."""
    if multi and isinstance(value, (list, tuple)) and len(value) == count:
        if array_dims is None or all(np.ndim(x) == array_dims for x in value):
            return list(value)
    if multi and array_dims is not None and isinstance(value, np.ndarray) and value.ndim == array_dims + 1:
        return list(value)
    return [value] * count


def _state_mask(states: Any) -> np.ndarray:
    """``states`` -> a (12,) boolean mask: None (all), block names, indices, or a mask."""
    if states is None:
        return np.ones(12, bool)
    if isinstance(states, str):
        states = [states]
    arr = np.asarray(states)
    if arr.dtype == bool:
        if arr.shape != (12,):
            raise _checks.shape_error("states", "(12,) when a boolean mask", arr)
        return arr.copy()
    mask = np.zeros(12, bool)
    for s in states:
        if isinstance(s, str):
            if s not in BLOCKS:
                raise ValueError(f"states: unknown block {s!r}; expected one of {list(BLOCKS)} or state indices 0..11")
            mask[BLOCKS[s]] = True
        elif isinstance(s, (int, np.integer)) and not isinstance(s, bool):
            if not 0 <= int(s) < 12:
                raise ValueError(f"states: index {s} out of range 0..11")
            mask[int(s)] = True
        else:
            raise TypeError(f"states entries must be block names ({list(BLOCKS)}) or state indices, got {s!r}")
    if not mask.any():
        raise ValueError("states must select at least one state, got none")
    return mask


def _flights(sim: Simulator, q0: Any, u: Any, q_measured: Any, steps: Any, states: Any, weights: Any) -> list[_Flight]:
    multi = isinstance(q_measured, (list, tuple)) or (isinstance(q_measured, np.ndarray) and q_measured.ndim == 3)
    measured = [
        _checks.floats(f"q_measured[{i}]" if multi else "q_measured", m)
        for i, m in enumerate(q_measured if multi else [q_measured])
    ]
    count = len(measured)
    if count == 0:
        raise ValueError("q_measured must hold at least one flight, got none")
    n = sim.vehicle.n_rotors
    x0 = _checks.floats("q0", q0) if not (multi and isinstance(q0, (list, tuple))) else None
    if x0 is not None and x0.ndim == 2 and multi:
        q0s = list(x0)
    elif x0 is not None:
        q0s = [x0] * count
    else:
        q0s = [_checks.floats(f"q0[{i}]", x) for i, x in enumerate(q0)]
    if len(q0s) != count:
        raise ValueError(f"q0 must give one initial state per flight ({count}), got {len(q0s)}")
    for i, x in enumerate(q0s):
        if x.shape != (12,):
            raise _checks.shape_error(f"q0[{i}]" if multi else "q0", "(12,)", x)
    us: list[Any]
    if isinstance(u, Sinusoid):
        us = [u] * count
    elif (
        multi
        and isinstance(u, (list, tuple))
        and len(u) == count
        and all(isinstance(x, Sinusoid) or np.ndim(x) == 2 for x in u)
    ):
        us = list(u)
    else:
        arr = _checks.floats("u", u)
        if arr.ndim == 2:
            us = [arr] * count
        elif arr.ndim == 3 and multi and arr.shape[0] == count:
            us = list(arr)
        else:
            raise _checks.shape_error(
                "u",
                f"(N, {n})" + (f", ({count}, N, {n}) or a list of {count} inputs" if multi else " or a Sinusoid"),
                arr,
            )
    step_list = _per_flight(steps, count, multi)
    state_list = _per_flight(states, count, multi, array_dims=2)
    weight_list = _per_flight(weights, count, multi, array_dims=2)
    flights = []
    at = 0
    for i in range(count):
        label = f"[{i}]" if multi else ""
        ui = us[i]
        if isinstance(ui, Sinusoid):
            if ui.n_rotors not in (None, n):
                raise ValueError(f"u{label} must be for {n} rotors (the vehicle's), got a Sinusoid for {ui.n_rotors}")
            st = step_list[i]
            if st is None:
                if sim.record != "all":
                    raise ValueError(
                        f"steps{label} must be given when u is a Sinusoid and the simulator records {sim.record!r}"
                    )
                st = (measured[i].shape[0] - 1) * sim.record_every
            st = _checks.integer(f"steps{label}", st, minimum=1)
        else:
            ui = _checks.floats(f"u{label}", ui)
            if ui.ndim != 2 or ui.shape[1] != n or ui.shape[0] < 1:
                raise _checks.shape_error(f"u{label}", f"(N, {n})", ui)
            if not np.isfinite(ui).all() or (ui < 0).any():
                raise ValueError(f"u{label} must hold finite rotor speeds >= 0 (rad/s)")
            st = ui.shape[0]
            if step_list[i] is not None and step_list[i] != st:
                raise ValueError(f"steps{label} must equal the number of input rows {st}, got {step_list[i]}")
        if sim.record == "all" and st % sim.record_every:
            raise ValueError(
                f"steps{label} must be a multiple of the simulator's record_every = {sim.record_every}, got {st}"
            )
        rows = len(sim.times(st))
        meas = measured[i]
        if meas.shape != (rows, 12):
            raise ValueError(
                f"q_measured{label} must have shape ({rows}, 12) (the {rows} samples a rollout of {st} steps records), got shape {meas.shape}"
            )
        st_i = state_list[i]
        if isinstance(st_i, np.ndarray) and st_i.ndim == 2:
            if st_i.dtype != bool or st_i.shape != meas.shape:
                raise ValueError(
                    f"states{label} must be a boolean mask of shape {meas.shape} when an array of 2 dimensions, "
                    f"got {st_i.dtype} of shape {st_i.shape}"
                )
            used = st_i.copy()
        else:
            used = np.broadcast_to(_state_mask(st_i), meas.shape).copy()
        used &= np.isfinite(meas)
        w = weight_list[i]
        if w is None:
            warr = np.ones(meas.shape)
        else:
            warr = _checks.floats(f"weights{label}", w)
            try:
                warr = np.broadcast_to(warr, meas.shape)
            except ValueError:
                raise _checks.shape_error(f"weights{label}", f"(), (12,) or {meas.shape}", warr) from None
            if not np.isfinite(warr).all() or (warr < 0).any():
                raise ValueError(f"weights{label} must be finite and >= 0")
        flat = np.flatnonzero(used.ravel())
        flights.append(_Flight(q0s[i], ui, st, meas, flat, warr.ravel()[flat], slice(at, at + flat.size)))
        at += flat.size
    if at == 0:
        raise ValueError("no measured sample is selected (check states and NaNs in q_measured)")
    return flights


def _groups(sim: Simulator, flights: list[_Flight]) -> list[_Group]:
    keyed: dict[Any, list[int]] = {}
    sinusoids: list[Sinusoid] = []
    for i, f in enumerate(flights):
        if isinstance(f.u, Sinusoid):
            k = next((j for j, s in enumerate(sinusoids) if s == f.u), None)
            if k is None:
                sinusoids.append(f.u)
                k = len(sinusoids) - 1
            key: tuple[Any, ...] = ("sinusoid", k)
        else:
            key = ("array",)
        if sim.record != "all":
            key += (f.steps,)
        keyed.setdefault(key, []).append(i)
    groups = []
    for key, idx in keyed.items():
        steps = max(flights[i].steps for i in idx)
        q0 = np.stack([flights[i].q0 for i in idx])
        if key[0] == "sinusoid":
            groups.append(_Group(idx, q0, sinusoids[key[1]], steps))
            continue
        arrays = [flights[i].u for i in idx]
        if all(a.shape == arrays[0].shape and np.array_equal(a, arrays[0]) for a in arrays):
            u = arrays[0]  # one (N, n) array shared by the whole batch
        else:  # per trajectory, the shorter flights padded with their last input (samples beyond are not used)
            u = np.stack([np.concatenate([a, np.repeat(a[-1:], steps - a.shape[0], axis=0)]) for a in arrays])
        groups.append(_Group(idx, q0, u, steps))
    return groups


class _TrajectoryProblem:
    def __init__(self, sim: Simulator, param: Parametrization, flights: list[_Flight], threads: int | None) -> None:
        self.sim = sim
        self.param = param
        self.flights = flights
        self.groups = _groups(sim, flights)
        self.threads = threads
        self.size = flights[-1].at.stop
        self.counter = Counter()
        n = sim.vehicle.n_rotors
        self.bytes_per_candidate = sum(
            len(g.flights)
            * 8
            * ((len(sim.times(g.steps)) * 12) + (0 if isinstance(g.u, Sinusoid) or g.u.ndim == 2 else g.steps * n))
            for g in self.groups
        )

    def simulate(self, z: np.ndarray, on_error: Literal["raise", "nan"] = "nan") -> tuple[list[np.ndarray], np.ndarray]:
        """Each flight's trajectories (C, rows, 12) for candidates ``z`` (C, size), and which
        candidates are valid vehicles."""
        theta = self.param.physical(z)
        fields, valid = self.param.fields(theta)
        c = z.shape[0]
        out: list[np.ndarray] = [np.empty(0)] * len(self.flights)
        for g in self.groups:
            fg = len(g.flights)
            batch = VehicleBatch.around(
                self.param.base, c * fg, **{k: np.repeat(v, fg, axis=0) for k, v in fields.items()}
            )
            u = g.u if isinstance(g.u, Sinusoid) or g.u.ndim == 2 else np.tile(g.u, (c, 1, 1))
            traj = self.sim.rollout(
                np.tile(g.q0, (c, 1)),
                u,
                g.steps,
                vehicles=batch,
                on_error=on_error,
                threads=self.threads,
            )
            self.counter.rollouts += 1
            self.counter.trajectories += c * fg
            traj = traj.reshape((c, fg) + traj.shape[1:])
            for j, f in enumerate(g.flights):
                out[f] = traj[:, j, : self.flights[f].measured.shape[0]]
        return out, valid

    def evaluate(self, z: np.ndarray) -> np.ndarray:
        traj, valid = self.simulate(z)
        r = np.empty((z.shape[0], self.size))
        for f, t in zip(self.flights, traj):
            r[:, f.at] = (t.reshape(t.shape[0], -1)[:, f.used] - f.measured.ravel()[f.used]) * f.weight
        r[~valid] = np.nan
        return r

    def describe_failure(self) -> str:
        try:
            self.simulate(self.param.z_start[None], on_error="raise")
        except IntegrationError as exc:
            return f": {exc}"
        return ""


def fit_trajectories(
    sim: Simulator,
    q0: Any,
    u: Any,
    q_measured: Any,
    params: Any,
    *,
    steps: Any = None,
    states: Any = None,
    weights: Any = None,
    bounds: Mapping[str, Any] | None = None,
    x0: Mapping[str, Any] | None = None,
    jacobian: str = "forward",
    diff_step: float = 1e-6,
    max_evaluations: int | None = None,
    ftol: float = 1e-10,
    xtol: float = 1e-10,
    gtol: float = 1e-10,
    absolute_sigma: bool = False,
    rcond: float = 1e-6,
    max_relative_error: float = 1.0,
    search: int = 0,
    restarts: int = 1,
    search_factor: float = 4.0,
    seed: int = 0,
    threads: int | None = None,
) -> TrajectoryFitResult:
    """Fit parameters of ``sim.vehicle`` so that ``sim``'s rollouts match measured flights.

    Minimises ``sum over flights, samples k and selected states j of
    (w_kj (q_sim,kj - q_measured,kj))^2`` with :func:`scipy.optimize.least_squares` (``trf``,
    bounds) in scaled internal coordinates (see :mod:`fastrotor.identify.parameters`).

    Parameters
    ----------
    sim : the model, scheme, step, sequence and options to fit with; ``sim.vehicle`` is the
        starting point and supplies every parameter that is not fitted.
    q0, u, q_measured : one flight: ``q0`` (12,), ``u`` rotor speeds (N, n_rotors) held over
        each step or a :class:`fastrotor.Sinusoid`, ``q_measured`` (rows, 12) sampled as
        ``sim.rollout`` records (``rows = N + 1`` by default). Several flights: ``q_measured``
        a list (or a (F, rows, 12) array), and ``q0``, ``u`` either one for all or lists of F.
        Canonical states; Euler angles compared unwrapped; NaN entries of ``q_measured`` are
        missing samples.
    params : names to fit (``fastrotor.identify.PARAMETERS``), a tuple of names for one tied
        value, e.g. ``["mass", ("inertia.xx", "inertia.yy"), "inertia.zz"]``.
    steps : for :class:`Sinusoid` inputs, steps per flight (default: from ``q_measured``).
    states : measured states: None (all), block names (``"p", "eta", "pdot", "etadot"``),
        state indices, a (12,) boolean mask, or boolean arrays of ``q_measured``'s shape.
    weights : residual weights (ideally 1/sigma of the noise): a scalar, (12,), or per flight
        an array of ``q_measured``'s shape.
    bounds : ``{name: (lower, upper)}`` in physical units, inside the physical range.
    x0 : ``{name: value}`` starting values (default: ``sim.vehicle``'s).
    jacobian : ``"forward"`` (P candidates per Jacobian) or ``"central"`` (2 P).
    diff_step : finite-difference step in internal coordinates (relative for |z| > 1).
    max_evaluations, ftol, xtol, gtol : passed to ``least_squares`` (``max_nfev``, ...).
    absolute_sigma : take the weights as exact 1/sigma (residual variance 1) instead of
        estimating the variance from the residuals.
    rcond, max_relative_error : identifiability thresholds (see :mod:`fastrotor.identify.solve`).
    search, restarts, search_factor, seed : a global stage for rugged costs: ``search``
        candidates drawn uniformly (seeded by ``seed``) in the bounds where they are finite, else
        within ``search_factor`` of the start (log coordinates) or ``(search_factor - 1)`` times
        the start's magnitude (scaled ones), all simulated in batches; local fits then start
        from ``x0`` and from the ``restarts - 1`` lowest-cost candidates; the best fit is
        returned (``local_fits`` lists them all, the one from ``x0`` first).
    threads : rollout threads.

    Every residual or Jacobian evaluation simulates all its candidates (and all flights) as
    one rollout per input kind: one for all held-array flights, one per distinct Sinusoid.
    Returns a :class:`TrajectoryFitResult`; warns :class:`IdentifiabilityWarning` when some
    parameters are not determined by the data.
    """
    if not isinstance(sim, Simulator):
        raise TypeError(f"sim must be a fastrotor.Simulator, got {type(sim).__name__}")
    if threads is not None:
        threads = _checks.integer("threads", threads, minimum=1)
    _checks.boolean("absolute_sigma", absolute_sigma)
    flights = _flights(sim, q0, u, q_measured, steps, states, weights)
    param = Parametrization(sim.vehicle, params, bounds, x0)
    problem = _TrajectoryProblem(sim, param, flights, threads)
    fields, theta, z = solve(
        param,
        problem.evaluate,
        problem.counter,
        jacobian=jacobian,
        diff_step=diff_step,
        max_evaluations=max_evaluations,
        ftol=ftol,
        xtol=xtol,
        gtol=gtol,
        absolute_sigma=absolute_sigma,
        rcond=rcond,
        max_relative_error=max_relative_error,
        search=search,
        restarts=restarts,
        search_factor=search_factor,
        seed=seed,
        chunk=CHUNK_BYTES // problem.bytes_per_candidate,
        describe_failure=problem.describe_failure,
    )
    vehicle = param.vehicle(theta)
    traj, _ = problem.simulate(z[None])
    predicted = tuple(t[0].copy() for t in traj)
    errors = []
    for f, t in zip(flights, predicted):
        e = np.full(t.size, np.nan)
        e[f.used] = (t.ravel() - f.measured.ravel())[f.used]
        errors.append(e.reshape(t.shape))
    fields["trajectories"] = problem.counter.trajectories
    fields["rollouts"] = problem.counter.rollouts
    return TrajectoryFitResult(vehicle=vehicle, predicted=predicted, errors=tuple(errors), **fields)


__all__: Sequence[str] = ("TrajectoryFitResult", "fit_trajectories")
