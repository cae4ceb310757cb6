"""Sampling model-predictive control: model predictive path integral control (MPPI; Williams
et al., "Information theoretic MPC for model-based reinforcement learning", ICRA 2017) on
fastrotor's batched cost rollouts.

Each control step from the current state ``q``:

1. ``K = samples`` input sequences ``V_k = clip(U + E_k, u_min, u_max)`` of ``horizon`` rows,
   ``U`` the previous plan shifted by one step (its last row repeated), ``E_k`` Gaussian noise
   of standard deviation ``sigma`` (rad/s, per rotor); sample 0 is ``U`` itself (no noise), so
   the plan is never worse than keeping it.
2. One batched rollout of the ``K`` sequences from ``q`` that returns their
   :class:`fastrotor.QuadraticCost` ``J_k`` (accumulated in Rust, the trajectories not stored;
   a sample that fails, singular or non-finite, costs infinity).
3. Softmin weights ``w_k = exp(-(J_k - min J) / temperature) / sum(...)`` and the new plan
   ``U = sum_k w_k V_k`` (a convex combination of clipped sequences: within the limits); its
   first row is the command, held over the next step.

The importance-sampling term of the original derivation is left out: the input cost is already
in ``J`` (``R`` on ``u - u_ref``), as in most quadrotor MPPI implementations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _checks
from ..cost import QuadraticCost

if TYPE_CHECKING:
    from ..simulator import Simulator

__all__ = ["MPPI"]


class MPPI:
    """``MPPI(sim, horizon, samples, cost, *, sigma=10.0, temperature=1.0, u_min=None,
    u_max=None, seed=None, threads=None)`` (see the module docs).

    ``sim``: the model the controller predicts with (a :class:`fastrotor.Simulator`; its ``dt``
    is the control period); ``horizon`` (steps) and ``samples`` (K) integers >= 1; ``cost``: a
    :class:`fastrotor.QuadraticCost` whose reference is replaced at each :meth:`step` by the
    window given there (or kept, if none is); ``sigma``: the noise's standard deviation, rad/s,
    a number or (n,); ``temperature`` > 0 (in the cost's units); ``u_min`` / ``u_max``: the
    speed limits, rad/s (default the motor's bounds, ``u_max`` at most twice the hover speed);
    ``seed``: the noise generator's seed (same seed, same commands).

    :meth:`step` ``(q, reference=None) -> u`` (n,) the command for the next step;
    :attr:`plan` (horizon, n) the current plan; :meth:`reset` ``(seed=None)`` starts again from
    hover. :attr:`last_costs` (K,) the sampled costs of the last step.
    """

    def __init__(
        self,
        sim: Simulator,
        horizon: int,
        samples: int,
        cost: QuadraticCost,
        *,
        sigma: Any = 10.0,
        temperature: float = 1.0,
        u_min: Any = None,
        u_max: Any = None,
        seed: int | None = None,
        threads: int | None = None,
    ) -> None:
        if not isinstance(cost, QuadraticCost):
            raise TypeError(f"cost must be a fastrotor.QuadraticCost, got {type(cost).__name__}")
        self.sim = sim
        self.horizon = _checks.integer("horizon", horizon, minimum=1)
        self.samples = _checks.integer("samples", samples, minimum=1)
        self.cost = cost
        veh = sim.vehicle
        self.n = n = veh.n_rotors
        hover = veh.hover_speed
        self.sigma = np.broadcast_to(_checks.floats("sigma", sigma), (n,)).copy()
        if not (np.isfinite(self.sigma).all() and (self.sigma >= 0).all()):
            raise ValueError(f"sigma must be finite and >= 0 (rad/s), got {self.sigma}")
        self.temperature = _checks.real("temperature", temperature)
        if not (np.isfinite(self.temperature) and self.temperature > 0):
            raise ValueError(f"temperature must be a finite number > 0, got {self.temperature}")
        lo = veh.motor.speed_min if u_min is None else u_min
        hi = min(veh.motor.speed_max, 2.0 * hover) if u_max is None else u_max
        self.u_min = np.broadcast_to(_checks.floats("u_min", lo), (n,)).copy()
        self.u_max = np.broadcast_to(_checks.floats("u_max", hi), (n,)).copy()
        if not (np.isfinite(self.u_max).all() and (self.u_min >= 0).all() and (self.u_min < self.u_max).all()):
            raise ValueError(f"need 0 <= u_min < u_max, finite (rad/s), got {self.u_min} and {self.u_max}")
        self.threads = threads
        self._hover = np.clip(np.full(n, hover), self.u_min, self.u_max)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Start again from a hover plan, with the noise generator seeded by ``seed``."""
        self.rng = np.random.default_rng(seed)
        self.plan = np.tile(self._hover, (self.horizon, 1))
        self.last_costs = np.full(self.samples, np.nan)

    def step(self, q: Any, reference: Any = None) -> np.ndarray:
        """The command (n,) rad/s for the next step from state ``q`` (12,); ``reference``: the
        cost's reference over the horizon from now, (horizon + 1, 12) or (12,) (default the
        cost's own)."""
        x = _checks.floats("q", q).reshape(-1)
        if x.shape != (12,) or not np.isfinite(x).all():
            raise ValueError(f"q must be a finite (12,) state, got shape {np.shape(q)}")
        cost = self.cost if reference is None else self.cost.with_reference(reference)
        K, H, n = self.samples, self.horizon, self.n
        noise = self.rng.standard_normal((K, H, n))
        noise *= self.sigma
        noise[0] = 0.0
        v = noise
        v += self.plan
        np.clip(v, self.u_min, self.u_max, out=v)
        costs = self.sim.rollout(np.broadcast_to(x, (K, 12)), v, cost=cost, on_error="nan", threads=self.threads)
        costs = np.where(np.isfinite(costs), costs, np.inf)
        self.last_costs = costs
        best = costs.min()
        if not np.isfinite(best):
            # Every sample failed: keep the shifted plan.
            new = self.plan
        else:
            w = np.exp(-(costs - best) / self.temperature)
            w /= w.sum()
            new = np.tensordot(w, v, axes=1)
        u = new[0].copy()
        self.plan = np.concatenate([new[1:], new[-1:]], axis=0)
        return u
