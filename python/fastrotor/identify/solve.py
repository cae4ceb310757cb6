"""The least-squares driver shared by the fits: batched Jacobians, uncertainty, identifiability.

Every evaluation goes through ``evaluate(Z) -> R``: candidate internal coordinates ``Z``
(C, size) to residuals ``R`` (C, m) (NaN rows for candidates that fail), computed by the
caller with one batched rollout per model and input (a :class:`fastrotor.VehicleBatch` of all
C candidates). The Jacobian's columns are finite differences of candidates evaluated in one
such call: forward ``(r(z + h_j e_j) - r(z)) / h_j`` (``size`` candidates) or central
``(r(z + h_j e_j) - r(z - h_j e_j)) / (2 h_j)`` (``2 size``), with ``h_j = step max(1, |z_j|)``
and the step turned around at a bound.

Uncertainty (the Gauss-Newton approximation at the optimum, internal coordinates z, physical
values x(z) with ``G = dx/dz``):

    cov_z = s^2 (J^T J)^-1,   cov_x = G cov_z G^T,   s^2 = 2 cost / (m - P)

(``s^2 = 1`` with ``absolute_sigma=True``, for weights that are 1/sigma of the measurement
noise). Identifiability: a coordinate whose Jacobian column is below ``rcond`` times the
largest column (the coordinates are scaled alike: log or value / magnitude) has no effect on
the data; with the other columns scaled to unit norm, ``Jn = J D^-1``, a parameter that takes
part (|component| > 0.1 of the direction in relative physical units) in a right singular
vector of Jn whose singular value is below ``rcond`` times the largest is not identifiable
from these data either; nor is one whose standard error exceeds ``max_relative_error`` times
its magnitude. Its standard error is reported as inf, and :class:`IdentifiabilityWarning` names it
and the directions.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .. import _checks
from ..vehicle import Vehicle
from .parameters import Parametrization

#: Memory for one batched evaluation's trajectories (candidates are evaluated in chunks of it).
CHUNK_BYTES = 256 * 2**20


class IdentifiabilityWarning(UserWarning):
    """Some fitted parameters are not determined by the data (see ``FitResult.identifiable``)."""


def _least_squares() -> Callable[..., Any]:
    try:
        from scipy.optimize import least_squares
    except ImportError as exc:  # pragma: no cover - scipy is in the test environment
        raise ImportError(
            "fastrotor.identify needs scipy >= 1.10 for its fits: pip install scipy "
            "(the 'test' extra of fastrotor includes it)"
        ) from exc
    return least_squares


@dataclass(frozen=True, eq=False)
class FitResult:
    """The outcome of a fit.

    ``vehicle``: the fitted :class:`fastrotor.Vehicle`. ``names``: the fitted parameters'
    labels (a tie's names joined by ``=``). ``values`` / ``stderr``: by label, physical units
    (``inf`` for a parameter that is not identifiable; NaN when there are no more residuals
    than parameters to estimate the residual variance from and ``absolute_sigma`` is off). ``covariance`` / ``correlation``:
    (P, P) in the order of ``names`` (NaN rows for unidentifiable parameters).
    ``identifiable``: by label; ``unidentifiable_directions``: for each near-null direction of
    the Jacobian, ``{label: component}`` (components relative to each parameter's magnitude,
    unit norm). ``at_bound``: by label, whether the value sits at a bound (its standard error
    then describes the unconstrained problem). ``start``: the starting values.
    ``residuals``: the weighted residual vector at the optimum; ``cost = sum(residuals**2)/2``;
    ``sigma2``: the residual variance used for the covariance. ``iterations``: Jacobian
    evaluations of the best local fit (one per accepted trust-region step, plus the first);
    ``evaluations``: candidate vehicles evaluated (residual vectors, Jacobian columns and
    screened candidates included); ``trajectories``: simulated trajectories in all; ``rollouts``: calls of
    ``Simulator.rollout``; ``wall_time``: s. ``searched``: candidates screened before the
    local fits; ``local_fits``: (start values, start cost, final cost) of each local fit (the
    best is the result). ``success``, ``status``, ``message``: as
    :func:`scipy.optimize.least_squares` reports them for the best local fit.
    """

    vehicle: Vehicle
    names: tuple[str, ...]
    values: dict[str, float]
    stderr: dict[str, float]
    covariance: np.ndarray
    correlation: np.ndarray
    identifiable: dict[str, bool]
    unidentifiable_directions: tuple[dict[str, float], ...]
    at_bound: dict[str, bool]
    start: dict[str, float]
    residuals: np.ndarray
    cost: float
    sigma2: float
    iterations: int
    evaluations: int
    trajectories: int
    rollouts: int
    wall_time: float
    searched: int
    local_fits: tuple[tuple[dict[str, float], float, float], ...]
    success: bool
    status: int
    message: str

    @property
    def all_identifiable(self) -> bool:
        return all(self.identifiable.values())

    def summary(self) -> str:
        """A plain-text table: value, standard error, start, flags."""
        width = max(len(n) for n in self.names)
        lines = [f"{'parameter':<{width}}  {'value':>12}  {'stderr':>10}  {'start':>12}  notes"]
        for n in self.names:
            notes = []
            if not self.identifiable[n]:
                notes.append("NOT IDENTIFIABLE")
            if self.at_bound[n]:
                notes.append("at bound")
            lines.append(
                f"{n:<{width}}  {self.values[n]:>12.5g}  {self.stderr[n]:>10.3g}  {self.start[n]:>12.5g}  {', '.join(notes)}"
            )
        lines.append(
            f"cost {self.cost:.6g}, {self.iterations} iterations, {self.evaluations} evaluations, "
            f"{self.trajectories} trajectories in {self.rollouts} rollouts, {self.wall_time:.3g} s: {self.message}"
        )
        return "\n".join(lines)


@dataclass
class Counter:
    """Work done by an evaluator (the callers increment it)."""

    trajectories: int = 0
    rollouts: int = 0
    evaluations: int = 0


def _screen(
    param: Parametrization,
    evaluate: Callable[[np.ndarray], np.ndarray],
    n: int,
    keep: int,
    factor: float,
    seed: int,
) -> list[np.ndarray]:
    """The start, then the ``keep - 1`` lowest-cost of ``n`` candidates drawn uniformly
    (seeded) in the search box: each internal coordinate's bounds where both are finite, else
    the start's neighbourhood (``Parametrization.search_box``) clipped to the bounds. The start
    is always refined: a low starting cost is a poor guide on a rugged cost (a screened point
    below the start's cost may sit in a worse basin), so the global stage never does worse than
    the local fit from the start."""
    lo, hi = param.search_box(factor)
    z = np.random.default_rng(seed).uniform(lo, hi, (n, lo.size))
    r = evaluate(z)
    with np.errstate(over="ignore", invalid="ignore"):
        cost = np.where(np.isfinite(r).all(axis=1), 0.5 * np.einsum("ij,ij->i", r, r), np.inf)
    order = np.argsort(cost, kind="stable")[: keep - 1]
    return [param.z_start] + [z[i] for i in order if np.isfinite(cost[i])]


def solve(
    param: Parametrization,
    evaluate: Callable[[np.ndarray], np.ndarray],
    counter: Counter,
    *,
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
    chunk: int = 256,
    describe_failure: Callable[[], str] = lambda: "",
) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """Minimise ``|evaluate(z)|^2 / 2`` over the box; return the :class:`FitResult` fields
    (without ``vehicle``), the optimum's physical values and its internal coordinates."""
    least_squares = _least_squares()
    if jacobian not in ("forward", "central"):
        raise ValueError(f"jacobian must be 'forward' or 'central', got {jacobian!r}")
    if not (isinstance(diff_step, (int, float)) and 0 < diff_step < 1):
        raise ValueError(f"diff_step must be a number in (0, 1), got {diff_step!r}")
    if max_evaluations is not None and (
        isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int) or max_evaluations < 1
    ):
        raise ValueError(f"max_evaluations must be an int >= 1 or None, got {max_evaluations!r}")
    search = _checks.integer("search", search, minimum=0)
    restarts = _checks.integer("restarts", restarts, minimum=1)
    seed = _checks.integer("seed", seed, minimum=0)
    search_factor = _checks.real("search_factor", search_factor)
    if not search_factor > 1:
        raise ValueError(f"search_factor must be > 1, got {search_factor}")
    t0 = time.perf_counter()
    lower, upper = param.lower, param.upper
    cache: dict[bytes, np.ndarray] = {}
    evaluate_batch = evaluate
    chunk = max(1, int(chunk))

    def evaluate(z: np.ndarray) -> np.ndarray:  # type: ignore[no-redef]
        counter.evaluations += z.shape[0]
        return np.concatenate([evaluate_batch(z[i : i + chunk]) for i in range(0, z.shape[0], chunk)])

    def remember(z: np.ndarray, r: np.ndarray) -> None:
        if len(cache) > 64:
            cache.clear()
        cache[np.ascontiguousarray(z).tobytes()] = r

    def fun(z: np.ndarray) -> np.ndarray:
        key = np.ascontiguousarray(z).tobytes()
        if key not in cache:
            remember(z, evaluate(z[None])[0])
        return cache[key]

    def steps(z: np.ndarray) -> np.ndarray:
        h = diff_step * np.maximum(1.0, np.abs(z))
        return np.where(z + h > upper, -h, h)

    def jac(z: np.ndarray) -> np.ndarray:
        p = z.size
        h = steps(z)
        key = np.ascontiguousarray(z).tobytes()
        need_base = key not in cache
        eye = np.eye(p)
        if jacobian == "forward":
            cands = z + eye * h[:, None]
        else:
            hp = np.where(z + np.abs(h) <= upper, np.abs(h), 0.0)  # each side stays in the box
            hm = np.where(z - np.abs(h) >= lower, np.abs(h), 0.0)
            cands = np.concatenate([z + eye * hp[:, None], z - eye * hm[:, None]])
        r = evaluate(np.concatenate([z[None], cands]) if need_base else cands)
        if need_base:
            remember(z, r[0])
            r = r[1:]
        f0 = cache[key]
        if jacobian == "forward":
            out = (r - f0) / h[:, None]
            bad = np.flatnonzero(~np.isfinite(out).all(axis=1))
            if bad.size:  # a perturbed candidate failed: the other side, once
                hb = -h[bad]
                rb = evaluate(z + eye[bad] * hb[:, None])
                out[bad] = (rb - f0) / hb[:, None]
        else:
            plus, minus = r[:p], r[p:]
            with np.errstate(invalid="ignore", divide="ignore"):
                out = (plus - minus) / (hp + hm)[:, None]
                one_plus = (plus - f0) / hp[:, None]
                one_minus = (f0 - minus) / hm[:, None]
            for j in np.flatnonzero(~np.isfinite(out).all(axis=1)):  # one side failed or was out of the box
                out[j] = one_plus[j] if np.isfinite(one_plus[j]).all() else one_minus[j]
        out[~np.isfinite(out).all(axis=1)] = 0.0  # both sides fail: no information in this column
        return out.T

    r0 = fun(param.z_start)
    if not np.isfinite(r0).all():
        raise ValueError(
            f"the simulation at the starting parameters fails or gives non-finite residuals{describe_failure()}"
        )
    starts = [param.z_start]
    if search:
        starts = _screen(param, evaluate, search, restarts, search_factor, seed)
    elif restarts > 1:
        raise ValueError(
            f"restarts > 1 needs search > 0 (the restarts beyond the first start from the best searched candidates), got restarts={restarts}"
        )
    fits = [
        least_squares(
            fun,
            z_begin,
            jac=jac,
            bounds=(lower, upper),
            method="trf",
            x_scale=1.0,
            ftol=ftol,
            xtol=xtol,
            gtol=gtol,
            max_nfev=max_evaluations,
        )
        for z_begin in starts
    ]
    local_fits = [
        (
            dict(zip(param.labels, param.physical(z_begin[None])[0].tolist())),
            float(0.5 * np.dot(fun(z_begin), fun(z_begin))),
            float(fit.cost),
        )
        for z_begin, fit in zip(starts, fits)
    ]
    res = min(fits, key=lambda fit: float(fit.cost))
    z = res.x
    jz = np.asarray(res.jac)
    r = np.asarray(res.fun)
    cost = float(res.cost)
    # trf stays strictly inside the box and creeps towards an active bound: put coordinates that
    # end within 1e-4 (scaled) of a bound on it when that costs no more.
    near_lo = np.isfinite(lower) & (z - lower <= 1e-4 * np.maximum(1, np.abs(lower)))
    near_hi = np.isfinite(upper) & (upper - z <= 1e-4 * np.maximum(1, np.abs(upper)))
    at_edge = near_lo | near_hi
    if at_edge.any():
        snapped = np.where(near_lo, lower, np.where(near_hi, upper, z))
        r_snap = fun(snapped)
        cost_snap = 0.5 * float(np.dot(r_snap, r_snap)) if np.isfinite(r_snap).all() else np.inf
        if cost_snap <= cost:
            z, r, cost = snapped, r_snap, cost_snap
            jz = jac(z)
    theta = param.physical(z[None])[0]
    g = param.derivative(z)
    m, p = jz.shape
    sigma2 = 1.0 if absolute_sigma else (2 * cost / (m - p) if m > p else float("nan"))
    # Identifiability in column-scaled internal coordinates.
    norms = np.linalg.norm(jz, axis=0)
    scale = param.scales(theta)
    # A column below rcond of the largest (coordinates are scaled alike) is round-off, not information.
    live = norms > rcond * norms.max() if norms.max() > 0 else np.zeros(p, bool)
    null_dirs: list[np.ndarray] = []
    dead = ~live
    if live.any():
        jn = jz[:, live] / norms[live]
        _, sv, vt = np.linalg.svd(jn, full_matrices=False)
        small = sv < rcond * sv[0]
        if jn.shape[1] > jn.shape[0]:  # fewer residuals than parameters: the rest is null too
            extra = np.linalg.svd(jn, full_matrices=True)[2][jn.shape[0] :]
            vt = np.concatenate([vt, extra])
            small = np.concatenate([small, np.ones(extra.shape[0], bool)])
        for v in vt[small]:
            dz = np.zeros(p)
            dz[live] = v / norms[live]
            null_dirs.append(dz)
    for j in np.flatnonzero(dead):
        dz = np.zeros(p)
        dz[j] = 1.0
        null_dirs.append(dz)
    directions = []
    involved = np.zeros(param.n_params, bool)
    for dz in null_dirs:
        dx = (g @ dz) / scale
        nrm = np.linalg.norm(dx)
        if nrm == 0:
            continue
        dx /= nrm
        involved |= np.abs(dx) > 0.1
        directions.append({param.labels[i]: float(dx[i]) for i in np.flatnonzero(np.abs(dx) > 1e-3)})
    # Covariance on the identifiable subspace.
    with np.errstate(invalid="ignore", divide="ignore"):
        if live.any():
            jl = jz[:, live] / norms[live]
            u_, sv, vt = np.linalg.svd(jl, full_matrices=False)
            keep = sv >= rcond * sv[0]
            inv = (vt[keep].T / sv[keep] ** 2) @ vt[keep]
            cov_z = np.zeros((p, p))
            cov_z[np.ix_(live, live)] = inv / np.outer(norms[live], norms[live])
        else:
            cov_z = np.zeros((p, p))
        cov_z *= sigma2
        cov = g @ cov_z @ g.T
        err = np.sqrt(np.clip(np.diag(cov), 0, None))
        # (no residual degrees of freedom and absolute_sigma off: no variance, stderr NaN)
        ident = ~involved & ((err <= max_relative_error * scale) | np.isnan(sigma2))
        err = np.where(ident, err, np.inf)
        cov[~ident, :] = np.nan
        cov[:, ~ident] = np.nan
        cov[~ident, ~ident] = np.inf
        corr = cov / np.outer(err, err)
        corr[~ident, :] = np.nan
        corr[:, ~ident] = np.nan
    labels = param.labels
    at_bound = np.zeros(param.n_params, bool)
    for k in np.flatnonzero(at_edge):
        at_bound[param._label_of_coordinate(int(k))] = True
    if not ident.all():
        bad = [labels[i] for i in np.flatnonzero(~ident)]
        text = "; ".join(" ".join(f"{c:+.2f} {n}" for n, c in d.items()) for d in directions)
        reason = (
            f" (near-null directions of the Jacobian: {text})"
            if directions
            else " (standard error larger than the value)"
        )
        warnings.warn(
            f"not identifiable from these data: {', '.join(bad)}{reason}; their values are not determined by the fit",
            IdentifiabilityWarning,
            stacklevel=3,
        )
    fields = dict(
        names=labels,
        values={n: float(v) for n, v in zip(labels, theta)},
        stderr={n: float(e) for n, e in zip(labels, err)},
        covariance=cov,
        correlation=corr,
        identifiable={n: bool(b) for n, b in zip(labels, ident)},
        unidentifiable_directions=tuple(directions),
        at_bound={n: bool(b) for n, b in zip(labels, at_bound)},
        start={n: float(v) for n, v in zip(labels, param.start)},
        residuals=r,
        cost=cost,
        sigma2=sigma2,
        iterations=int(res.njev),
        evaluations=counter.evaluations,
        trajectories=counter.trajectories,
        rollouts=counter.rollouts,
        wall_time=time.perf_counter() - t0,
        searched=search,
        local_fits=tuple(local_fits),
        success=bool(res.success),
        status=int(res.status),
        message=str(res.message),
    )
    return fields, theta, z
