""":class:`QuadraticCost`: a quadratic tracking cost accumulated inside the Rust rollout, one
number per trajectory, the trajectories not stored (``Simulator.rollout(..., cost=...)``; the
rollouts of sampling MPC, :class:`fastrotor.control.MPPI`).

For ``N`` steps, samples ``q_0 .. q_N`` (``q_0`` the initial state) and the rotor speeds
``u_k`` at the start of step ``k`` (row ``k`` of a held input; a sinusoid's value at ``t_k``)::

    J = sum_{k<N} [ (q_k - r_k)^T Q (q_k - r_k) + (u_k - u_ref)^T R (u_k - u_ref) ]
        + (q_N - r_N)^T Q_final (q_N - r_N)

``r_k`` row ``k`` of a sampled reference ``(N + 1, 12)`` or one ``(12,)`` row for every
sample. The input cost is on the deviation from a nominal input ``u_ref`` (default: the
vehicle's hover speed on every rotor), not on ``u`` itself (rotor speeds are hundreds of
rad/s at hover). No ``dt`` factor; angle errors are plain differences (not wrapped).
A trajectory that fails (singular, non-finite) costs NaN with ``on_error="nan"``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from . import _checks, _core

if TYPE_CHECKING:
    from .simulator import Simulator

__all__ = ["QuadraticCost"]


def _weights(name: str, w: Any, n: int | None) -> np.ndarray:
    a = _checks.floats(name, w)
    if a.ndim == 1:
        a = np.diag(a)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or (n is not None and a.shape[0] != n):
        want = f"({n},) or ({n}, {n})" if n is not None else "(n,) or (n, n)"
        raise _checks.shape_error(name, want, a)
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite, got {a[~np.isfinite(a)][0]}")
    if not np.allclose(a, a.T, rtol=1e-12, atol=0.0):
        raise ValueError(f"{name} must be symmetric, got a matrix with {name} - {name}.T = {np.abs(a - a.T).max():.3g}")
    low = float(np.linalg.eigvalsh(a).min()) if a.size else 0.0
    if low < -1e-12 * max(1.0, float(np.abs(a).max())):
        raise ValueError(f"{name} must be positive semidefinite, got an eigenvalue {low:.6g}")
    return np.ascontiguousarray(a)


class QuadraticCost:
    """``QuadraticCost(Q, R, reference, *, u_ref=None, Q_final=None)`` (see the module docs).

    ``Q``: (12,) diagonal or (12, 12); ``R``: (n,) diagonal or (n, n) (symmetric positive
    semidefinite); ``reference``: (12,) or (N + 1, 12); ``u_ref``: (n,) rad/s or ``None`` (the
    simulator's hover speed); ``Q_final``: the weight of the last sample (default ``Q``).
    """

    def __init__(self, Q: Any, R: Any, reference: Any, *, u_ref: Any = None, Q_final: Any = None) -> None:
        self.Q = _weights("Q", Q, 12)
        self.R = _weights("R", R, None)
        self.Q_final = self.Q if Q_final is None else _weights("Q_final", Q_final, 12)
        ref = _checks.floats("reference", reference)
        if ref.ndim == 1:
            ref = ref.reshape(1, -1)
        if ref.ndim != 2 or ref.shape[1] != 12 or ref.shape[0] == 0:
            raise _checks.shape_error("reference", "(12,) or (N + 1, 12)", ref)
        if not np.isfinite(ref).all():
            raise ValueError("reference must be finite")
        self.reference = np.ascontiguousarray(ref)
        self.u_ref = None if u_ref is None else _checks.floats("u_ref", u_ref).reshape(-1)
        if self.u_ref is not None and self.u_ref.shape != (self.R.shape[0],):
            raise _checks.shape_error("u_ref", f"({self.R.shape[0]},) (as R)", self.u_ref)

    def with_reference(self, reference: Any) -> QuadraticCost:
        """The same weights with another ``reference`` ((12,) or (N + 1, 12))."""
        ref = _checks.floats("reference", reference)
        if ref.ndim == 1:
            ref = ref.reshape(1, -1)
        if ref.ndim != 2 or ref.shape[1] != 12 or ref.shape[0] == 0:
            raise _checks.shape_error("reference", "(12,) or (N + 1, 12)", ref)
        if not np.isfinite(ref).all():
            raise ValueError("reference must be finite")
        new = object.__new__(QuadraticCost)
        new.__dict__.update(self.__dict__)
        new.reference = np.ascontiguousarray(ref)
        return new

    def __repr__(self) -> str:
        return f"QuadraticCost(n={self.R.shape[0]}, reference rows={self.reference.shape[0]})"

    def _rollout(
        self,
        sim: Simulator,
        q0: Any,
        u: Any,
        steps: int | None,
        threads: int | None,
        on_error: str,
        vehicles: Any,
    ) -> Any:
        """``sim.rollout(q0, u, steps, cost=self)``: the cost (B,) (a float for one q0)."""
        from .simulator import Sinusoid

        if on_error not in ("raise", "nan"):
            raise ValueError(f"on_error must be 'raise' or 'nan', got {on_error!r}")
        x0 = _checks.floats("q0", q0)
        single = x0.ndim == 1
        if x0.shape[-1:] != (12,) or x0.ndim not in (1, 2):
            raise _checks.shape_error("q0", "(12,) or (B, 12)", x0)
        if not np.isfinite(x0).all():
            raise ValueError("q0 must be finite")
        x0 = np.ascontiguousarray(x0.reshape(-1, 12))
        batch = x0.shape[0]
        n = sim.vehicle.n_rotors
        if self.R.shape[0] != n:
            raise _checks.shape_error("R", f"({n},) or ({n}, {n}) (the vehicle has {n} rotors)", self.R)
        u_ref = np.full(n, sim.vehicle.hover_speed) if self.u_ref is None else self.u_ref
        if threads is not None:
            threads = _checks.integer("threads", threads, minimum=1)
        fleet = sim._fleet(vehicles, batch)
        kwargs: dict[str, Any] = {}
        if isinstance(u, Sinusoid):
            if steps is None:
                raise ValueError("steps must be given (an int >= 0) when u is a Sinusoid, got None")
            kwargs["u_sine"] = list(u.arrays(n))
            kwargs["steps"] = _checks.integer("steps", steps, minimum=0)
        else:
            speeds = _checks.held_speeds("u", u)
            if speeds.ndim == 2 and speeds.shape[1] == n:
                kwargs["u_shared"] = speeds
            elif speeds.ndim == 3 and speeds.shape[0] == batch and speeds.shape[2] == n:
                kwargs["u_held"] = speeds
            else:
                raise _checks.shape_error("u", f"(N, {n}) or ({batch}, N, {n})", speeds)
            if steps is not None and _checks.integer("steps", steps, minimum=0) != speeds.shape[-2]:
                raise ValueError(f"steps must equal the number of input rows N = {speeds.shape[-2]}, got {steps}")
        costs, _, failures = _core.rollout_cost(
            sim._core,
            x0,
            self.Q,
            self.Q_final,
            self.R,
            self.reference,
            np.ascontiguousarray(u_ref, dtype=np.float64),
            threads=threads,
            vehicles=fleet,
            **kwargs,
        )
        if failures and on_error == "raise":
            err = failures[0][1]
            del failures
            try:
                raise err
            finally:
                del err
        return float(costs[0]) if single else costs
