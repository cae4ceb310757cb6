"""Model-vs-model error tables (the paper's Tables 1-2) for batches of vehicles, and fitting
vehicle parameters to given table values: :func:`error_tables`, :func:`fit_tables`.

A table cell is the block RMSE (:func:`fastrotor.block_rmse`) between the trajectories of
``model`` and of the ``reference`` model (N-E by default) of one vehicle on one scenario (initial
state, :class:`fastrotor.Sinusoid` input, duration), at one step ``dt`` (key ``repr(dt)``:
``"0.01"``, ``"0.001"``). Tables are nested dicts ``{dt_key: {model: {block: value}}}``, the
layout of ``fastrotor.experiments.scenario.PUBLISHED["model_vs_model"]``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _checks
from ..metrics import BLOCKS
from ..simulator import MODELS, Simulator, Sinusoid, VehicleBatch
from ..vehicle import Vehicle
from .parameters import Parametrization
from .solve import CHUNK_BYTES, Counter, FitResult, solve

#: The paper's scenario length, s.
DURATION = 60.0


def _dt_key(key: Any) -> str:
    try:
        dt = float(key)
    except (TypeError, ValueError):
        raise ValueError(f"table keys must be steps dt (s), e.g. '0.01', got {key!r}") from None
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"table keys must be steps dt > 0 (s), got {key!r}")
    return repr(dt)


def _model(name: Any, what: str) -> str:
    if name not in MODELS:
        raise ValueError(f"{what} must be one of {list(MODELS)}, got {name!r}")
    return str(name)


class _Scenario:
    """Simulators for each (dt, model) needed, on one scenario."""

    def __init__(
        self,
        base: Vehicle,
        dts: Sequence[str],
        models: Sequence[str],
        reference: str,
        scheme: str,
        sequence: str,
        u: Any,
        q0: Any,
        duration: float,
        simulator_options: Mapping[str, Any] | None,
        threads: int | None,
    ) -> None:
        self.u = Sinusoid.paper() if u is None else u
        if not isinstance(self.u, Sinusoid):
            raise TypeError(
                f"u must be a fastrotor.Sinusoid (a scenario defined at every step size), got {type(u).__name__}"
            )
        self.q0 = np.zeros(12) if q0 is None else _checks.floats("q0", q0)
        if self.q0.shape != (12,):
            raise _checks.shape_error("q0", "(12,)", self.q0)
        options = dict(simulator_options or {})
        for k in ("model", "dt", "scheme", "sequence", "vehicle"):
            if k in options:
                raise ValueError(f"simulator_options must not set {k!r} (an argument of its own), got {options!r}")
        self.reference = reference
        self.models = [m for m in models if m != reference]
        self.sims = {
            dt: {
                m: Simulator(base, model=m, scheme=scheme, dt=float(dt), sequence=sequence, **options)
                for m in [reference, *self.models]
            }
            for dt in dts
        }
        duration = _checks.real("duration", duration)
        self.steps = {dt: self.sims[dt][reference].steps_for(duration) for dt in dts}
        for dt, st in self.steps.items():
            if st < 1:
                raise ValueError(f"duration must cover at least one step of {dt} s, got {duration}")
        self.base = base
        self.threads = threads
        self.counter = Counter()
        # The reference's and one model's trajectories are alive at a time, per candidate.
        self.bytes_per_candidate = max(2 * 8 * 12 * (st + 1) for st in self.steps.values())

    def values(self, fields: Mapping[str, np.ndarray], c: int) -> dict[tuple[str, str], dict[str, np.ndarray]]:
        """``{(dt, model): {block: (c,) RMSE}}`` for ``c`` vehicles given by batched fields."""
        batch = VehicleBatch.around(self.base, c, **fields)
        q0 = np.tile(self.q0, (c, 1))
        out: dict[tuple[str, str], dict[str, np.ndarray]] = {}
        for dt, sims in self.sims.items():
            ref = sims[self.reference].rollout(
                q0, self.u, self.steps[dt], vehicles=batch, on_error="nan", threads=self.threads
            )
            for m in self.models:
                traj = sims[m].rollout(q0, self.u, self.steps[dt], vehicles=batch, on_error="nan", threads=self.threads)
                out[(dt, m)] = _batch_block_rmse(traj, ref)
            self.counter.rollouts += 1 + len(self.models)
            self.counter.trajectories += c * (1 + len(self.models))
        return out


def _batch_block_rmse(a: np.ndarray, b: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`fastrotor.block_rmse` of each pair of trajectories ``a[i]``, ``b[i]`` (C, N, 12),
    as (C,) arrays: NaN where either trajectory failed (``on_error="nan"``), inf where one
    diverged past overflow (a candidate's residual is then non-finite, which the fit rejects)."""
    with np.errstate(over="ignore", invalid="ignore"):
        d = a - b
        return {k: np.sqrt(np.mean(np.sum(d[:, :, s] * d[:, :, s], axis=2), axis=1)) for k, s in BLOCKS.items()}


def _nested(values: dict[tuple[str, str], dict[str, np.ndarray]], pick: Any) -> dict[str, dict[str, dict[str, Any]]]:
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for (dt, m), blocks in values.items():
        out.setdefault(dt, {})[m] = {b: pick(v) for b, v in blocks.items()}
    return out


def error_tables(
    vehicles: Vehicle | VehicleBatch | Sequence[Vehicle],
    dts: Sequence[float] = (0.01,),
    *,
    models: Sequence[str] = ("el", "rel"),
    reference: str = "ne",
    scheme: str = "ode3",
    sequence: str = "zyx",
    u: Sinusoid | None = None,
    q0: Any = None,
    duration: float = DURATION,
    simulator_options: Mapping[str, Any] | None = None,
    threads: int | None = None,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Block RMSE of each of ``models`` against ``reference`` per step ``dt``, for one vehicle
    (floats) or a batch (``(B,)`` arrays), all vehicles simulated in one rollout per (dt, model).
    Default scenario: the paper's (``q0 = 0``, :meth:`Sinusoid.paper`, 60 s). NaN where a
    trajectory fails. ``simulator_options``: further :class:`fastrotor.Simulator` arguments
    (e.g. ``gyroscopic``, ``rotor_acceleration``)."""
    single = isinstance(vehicles, Vehicle)
    if single:
        batch = VehicleBatch.stack([vehicles])  # type: ignore[list-item]
    elif isinstance(vehicles, VehicleBatch):
        batch = vehicles
    else:
        if isinstance(vehicles, (str, bytes)) or not isinstance(vehicles, Sequence):
            raise TypeError(
                f"vehicles must be a fastrotor.Vehicle, VehicleBatch or a sequence of Vehicle, got {type(vehicles).__name__}"
            )
        batch = VehicleBatch.stack(vehicles)
    if isinstance(dts, (int, float)):
        dts = (dts,)
    keys = [_dt_key(d) for d in dts]
    if not keys:
        raise ValueError("dts must hold at least one step, got none")
    reference = _model(reference, "reference")
    models = [_model(m, "models") for m in models]
    if reference in models:
        raise ValueError(f"models must not contain the reference model {reference!r}, got {models}")
    scenario = _Scenario(
        batch.vehicle(0), keys, models, reference, scheme, sequence, u, q0, duration, simulator_options, threads
    )
    values = scenario.values(batch.fields(), batch.size)
    return _nested(values, (lambda v: float(v[0])) if single else (lambda v: v))


@dataclass(frozen=True, eq=False)
class TableFitResult(FitResult):
    """A :class:`FitResult` of :func:`fit_tables`, plus ``targets`` (as given, keys
    normalised), ``tables`` (every block of every model at every step of the targets, with the
    fitted vehicle) and ``ratios`` (fitted / target for each target cell), nested as the
    targets."""

    targets: dict[str, dict[str, dict[str, float]]]
    tables: dict[str, dict[str, dict[str, float]]]
    ratios: dict[str, dict[str, dict[str, float]]]


def _targets(targets: Any, reference: str) -> tuple[dict[str, dict[str, dict[str, float]]], list[tuple[str, str, str]]]:
    if not isinstance(targets, Mapping) or not targets:
        raise TypeError(f"targets must be a non-empty dict {{dt: {{model: {{block: value}}}}}}, got {targets!r}")
    clean: dict[str, dict[str, dict[str, float]]] = {}
    cells = []
    for dt, models in targets.items():
        key = _dt_key(dt)
        if not isinstance(models, Mapping) or not models:
            raise TypeError(f"targets[{dt!r}] must be a non-empty dict {{model: {{block: value}}}}, got {models!r}")
        for m, blocks in models.items():
            m = _model(m, f"targets[{dt!r}] keys")
            if m == reference:
                raise ValueError(
                    f"targets[{dt!r}] must not have the reference model {reference!r} (it is compared with itself)"
                )
            if not isinstance(blocks, Mapping) or not blocks:
                raise TypeError(f"targets[{dt!r}][{m!r}] must be a non-empty dict {{block: value}}, got {blocks!r}")
            for b, v in blocks.items():
                if b not in BLOCKS:
                    raise ValueError(f"targets[{dt!r}][{m!r}]: unknown block {b!r}; expected some of {list(BLOCKS)}")
                val = _checks.real(f"targets[{dt!r}][{m!r}][{b!r}]", v)
                if not (math.isfinite(val) and val > 0):
                    raise ValueError(
                        f"targets[{dt!r}][{m!r}][{b!r}] must be finite and > 0 (residuals are log ratios), got {val}"
                    )
                clean.setdefault(key, {}).setdefault(m, {})[b] = val
                cells.append((key, m, b))
    return clean, cells


def fit_tables(
    vehicle: Vehicle,
    targets: Mapping[Any, Mapping[str, Mapping[str, float]]],
    params: Any,
    *,
    reference: str = "ne",
    scheme: str = "ode3",
    sequence: str = "zyx",
    u: Sinusoid | None = None,
    q0: Any = None,
    duration: float = DURATION,
    simulator_options: Mapping[str, Any] | None = None,
    weights: Mapping[Any, Mapping[str, Mapping[str, float]]] | float | None = None,
    bounds: Mapping[str, Any] | None = None,
    x0: Mapping[str, Any] | None = None,
    jacobian: str = "central",
    diff_step: float = 1e-3,
    max_evaluations: int | None = None,
    ftol: float = 1e-10,
    xtol: float = 1e-10,
    gtol: float = 1e-10,
    rcond: float = 1e-6,
    max_relative_error: float = 1.0,
    search: int = 0,
    restarts: int = 1,
    search_factor: float = 4.0,
    seed: int = 0,
    threads: int | None = None,
) -> TableFitResult:
    """Fit parameters of ``vehicle`` so that its model-vs-model error tables match
    ``targets``.

    Residuals are log ratios ``w_c log(value_c / target_c)``, one per target cell ``c =
    (dt, model, block)``: every cell counts by its relative error whatever its magnitude.
    Each residual or Jacobian evaluation simulates all candidates as one batched rollout per
    (dt, model) (the reference's and each target model's). ``targets`` as
    ``fastrotor.experiments.scenario.PUBLISHED["model_vs_model"]`` or a subset (e.g. only ``"0.01"``: the
    paper's Table 1). ``weights``: a scalar or nested as ``targets``. The other arguments as
    :func:`error_tables` and :func:`fastrotor.identify.fit_trajectories` (``simulator_options``
    carries further :class:`fastrotor.Simulator` switches into every model's simulator).
    The covariance uses the residual variance of the log ratios (``sigma2 = 2 cost / (m - P)``).
    ``search``, ``restarts``, ``search_factor``, ``seed``: the global stage of
    :func:`fastrotor.identify.fit_trajectories` (costs of error tables are rugged: a vehicle
    that tumbles is far from one that does not). The Jacobian is central with a larger step
    than for trajectories (1e-3): a table value such as r-E-L vs N-E is a difference of two
    nearly equal trajectories, with round-off of ~1e-7 of it, and some parameters (``Jr``)
    move it by only ~1e-3 per unit of log: a step of 1e-6 would see round-off.
    """
    reference = _model(reference, "reference")
    goal, cells = _targets(targets, reference)
    w = np.ones(len(cells))
    if weights is not None:
        if isinstance(weights, Mapping):
            for i, (dt, m, b) in enumerate(cells):
                try:
                    node = {_dt_key(k): v for k, v in weights.items()}[dt][m][b]
                except (KeyError, TypeError):
                    raise ValueError(
                        f"weights must give a weight for every target cell, missing [{dt!r}][{m!r}][{b!r}]"
                    ) from None
                w[i] = _checks.real(f"weights[{dt!r}][{m!r}][{b!r}]", node)
        else:
            w[:] = _checks.real("weights", weights)
        if not (np.isfinite(w).all() and (w >= 0).all()):
            raise ValueError("weights must be finite and >= 0")
    if threads is not None:
        threads = _checks.integer("threads", threads, minimum=1)
    models = sorted({m for _, m, _ in cells}, key=MODELS.index)
    param = Parametrization(vehicle, params, bounds, x0)
    scenario = _Scenario(
        vehicle, list(goal), models, reference, scheme, sequence, u, q0, duration, simulator_options, threads
    )
    target = np.array([goal[dt][m][b] for dt, m, b in cells])

    def evaluate(z: np.ndarray) -> np.ndarray:
        fields, valid = param.fields(param.physical(z))
        values = scenario.values(fields, z.shape[0])
        got = np.stack([values[(dt, m)][b] for dt, m, b in cells], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = w * np.log(got / target)
        r[~valid] = np.nan
        return np.where(np.isfinite(r), r, np.nan)

    fields, theta, z = solve(
        param,
        evaluate,
        scenario.counter,
        jacobian=jacobian,
        diff_step=diff_step,
        max_evaluations=max_evaluations,
        ftol=ftol,
        xtol=xtol,
        gtol=gtol,
        rcond=rcond,
        max_relative_error=max_relative_error,
        search=search,
        restarts=restarts,
        search_factor=search_factor,
        seed=seed,
        chunk=CHUNK_BYTES // scenario.bytes_per_candidate,
    )
    fitted = param.vehicle(theta)
    tables = _nested(scenario.values(param.fields(theta[None])[0], 1), lambda v: float(v[0]))
    ratios: dict[str, dict[str, dict[str, float]]] = {}
    for dt, m, b in cells:
        ratios.setdefault(dt, {}).setdefault(m, {})[b] = tables[dt][m][b] / goal[dt][m][b]
    fields["trajectories"] = scenario.counter.trajectories
    fields["rollouts"] = scenario.counter.rollouts
    return TableFitResult(vehicle=fitted, targets=goal, tables=tables, ratios=ratios, **fields)
