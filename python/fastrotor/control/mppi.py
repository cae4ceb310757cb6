"""Sampling model-predictive control: model predictive path integral control (MPPI; Williams
et al., "Information theoretic MPC for model-based reinforcement learning", ICRA 2017) on
fastrotor's batched cost rollouts.

Each control step from the current state ``q``:

1. ``K = samples`` input sequences ``V_k = clip(U + E_k, u_min, u_max)`` of ``horizon`` rows,
   ``U`` the previous plan shifted by one step (its last row repeated), ``E_k`` Gaussian noise
   of standard deviation ``sigma`` (rad/s, per rotor); sample 0 is ``U`` itself (no noise), so
   the plan is never worse than keeping it. Nothing is allocated per step: the noise is drawn
   into one reused (K, horizon, n) buffer by :attr:`MPPI.NOISE_STREAMS` generators in
   parallel, scaled, shifted and clipped there in place; the shift of the plan is the previous
   step's weighted mean added from its second row on (a view, not a copy).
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

import os
import threading
from concurrent.futures import ThreadPoolExecutor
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
        self._pool: ThreadPoolExecutor | None = None
        # Held through every reset and step: calls from several threads run one after the
        # other (each step reads and rewrites the plan and the noise buffers), so that they
        # give what the same calls would in some sequential order.
        self._lock = threading.Lock()
        self._hover = np.clip(np.full(n, hover), self.u_min, self.u_max)
        self.reset(seed)

    #: The noise is drawn by this many independent generators (``SeedSequence(seed).spawn``),
    #: each filling a fixed block of samples, on a thread pool (NumPy's generators release the
    #: GIL while they fill): the draw is the serial part of a step beside the parallel cost
    #: rollout, and with a fixed count the same seed gives the same commands on any machine.
    NOISE_STREAMS = 4

    def reset(self, seed: int | None = None) -> None:
        """Start again from a hover plan, with the noise generators seeded by ``seed``."""
        with self._lock:
            self._reset(seed)

    def _reset(self, seed: int | None) -> None:
        seed = _checks.seed("seed", seed)
        K, H, n = self.samples, self.horizon, self.n
        streams = min(self.NOISE_STREAMS, K)
        self._rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(streams)]
        edges = np.linspace(0, K, streams + 1).round().astype(int)
        if self._pool is None:
            self._pool = ThreadPoolExecutor(min(streams, os.cpu_count() or 1), thread_name_prefix="mppi-noise")
        # The buffers every step reuses: the sampled sequences (K, H, n), written in place (the
        # noise drawn into it, scaled, shifted by the plan, clipped), and the weighted mean
        # (H, n) they make, the next step's plan before its shift. The shift is not a copy:
        # the next step adds ``mean[1:]`` to the first H - 1 rows and ``mean[-1]`` to the last.
        try:
            self._v = np.empty((K, H, n))
        except (MemoryError, ValueError):  # ValueError: more bytes than an array can hold
            raise ValueError(
                f"samples x horizon sequences of {n} rotor speeds must fit in memory, got samples = "
                f"{_checks.number(K)} and horizon = {_checks.number(H)}"
            ) from None
        self._blocks = [self._v[a:b] for a, b in zip(edges[:-1], edges[1:])]
        self._mean = np.tile(self._hover, (H, 1))
        self._shifted = False
        self._weights = np.empty(K)
        self._x = np.empty((K, 12))
        self.last_costs = np.full(K, np.nan)

    @property
    def plan(self) -> np.ndarray:
        """The current plan (horizon, n): the warm start of the next step (a new array)."""
        with self._lock:
            if not self._shifted:
                return self._mean.copy()
            return np.concatenate([self._mean[1:], self._mean[-1:]], axis=0)

    def step(self, q: Any, reference: Any = None) -> np.ndarray:
        """The command (n,) rad/s for the next step from state ``q`` (12,); ``reference``: the
        cost's reference over the horizon from now, (horizon + 1, 12) or (12,) (default the
        cost's own)."""
        x = _checks.floats("q", q)
        if x.shape != (12,):
            raise ValueError(f"q must be a finite state of shape (12,), got shape {x.shape}")
        if not np.isfinite(x).all():
            raise ValueError(f"q must be a finite state of shape (12,), got {x}")
        cost = self.cost if reference is None else self.cost.with_reference(reference)
        with self._lock:
            return self._step(x, cost)

    def _step(self, x: np.ndarray, cost: QuadraticCost) -> np.ndarray:
        v, mean = self._v, self._mean
        assert self._pool is not None  # made by reset
        for done in self._pool.map(lambda job: job[0].standard_normal(out=job[1]), zip(self._rngs, self._blocks)):
            del done  # (re-raises a generator's error)
        v *= self.sigma
        v[0] = 0.0
        if self._shifted:
            v[:, :-1] += mean[1:]
            v[:, -1] += mean[-1]
        else:
            v += mean
        np.clip(v, self.u_min, self.u_max, out=v)
        self._x[:] = x
        costs = self.sim.rollout(self._x, v, cost=cost, on_error="nan", threads=self.threads)
        costs = np.where(np.isfinite(costs), costs, np.inf)
        self.last_costs = costs
        best = costs.min()
        if np.isfinite(best):
            w = self._weights
            np.subtract(costs, best, out=w)
            w *= -1.0 / self.temperature
            np.exp(w, out=w)
            w /= w.sum()
            np.dot(w, v.reshape(self.samples, -1), out=mean.reshape(-1))
        elif self._shifted:
            # Every sample failed: keep the shifted plan, which is sample 0 (no noise; within
            # the limits, a convex combination of clipped sequences, so the clip kept it).
            mean[:] = v[0]
        self._shifted = True
        return mean[0].copy()
