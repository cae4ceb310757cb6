"""Hover and tracking tasks for reinforcement learning, batched on :class:`fastrotor.Stepper`.

**Observation** (float32, ``18 + A`` values, ``A`` the action size): position error
``p - p_ref`` (3, m, world frame), velocity error ``p_dot - p_dot_ref`` (3, m/s), the rotation
matrix ``R`` body to world, row-major (9; never Euler angles), the body rates ``omega`` (3,
rad/s), the previous action (A; zeros after a reset) and, for a vehicle with first-order
motors (a :class:`fastrotor.Motor` time constant), the motor speeds relative to hover
``u_i / u_hover - 1`` (n_rotors; their state: the motors lag the commands); each clipped to
``[-100, 100]``.

**Action** (float32 in ``[-1, 1]^A``), by ``action_mode``:

- ``"rotor_speeds"`` (default, ``A = n_rotors``): ``u_i = u_hover (1 + 0.5 a_i)`` rad/s, so
  ``a = 0`` hovers and the thrust spans ``0.25 .. 2.25`` times the weight.
- ``"ctbr"`` (``A = 4``): collective thrust ``T = m g (1 + a_0)`` and body-rate commands
  ``omega_cmd = 4 rad/s * a_1..3`` through a proportional rate controller
  ``M = J (15 (omega_cmd - omega)) + omega x J omega``, allocated to rotor speeds by the
  pseudo-inverse of the allocation matrix (``u_i^2`` clipped to ``[0, (2 u_hover)^2]``).

**Reward** per step: ``exp(-(|e_p| + 0.1 |e_v| + 0.05 |omega| + 0.01 |a|^2))`` (norms
Euclidean): in ``(0, 1]``, 1 on the reference at rest, so that staying in the air always pays
(with a reward that can go negative, ending an episode early is a local optimum learners find).

**Termination**: below the ground (``z < 0``), outside a box (``|e_p|_inf > box``, default
3 m), a tilt above ``max_tilt`` (default 1.2 rad, the angle between body z and world z), or a
trajectory the stepper stopped (non-finite; singular for the Euler-angle models).
**Truncation**: ``max_episode_steps`` steps (default 500, i.e. 5 s at the default 10 ms).

**Tasks.** Hover: ``p_ref = (0, 0, 2)`` m, at rest; episodes start within 0.5 m and 0.3 rad of
it with rates up to 0.5. Track: a helix ``p_ref(t) = (1.5 cos(0.5 t + phi), 1.5 sin(0.5 t +
phi), 2 + 0.1 t)`` m with a random phase ``phi`` per episode, starting near ``p_ref(0)``.

**Dynamics**: ``model="ne-quat"`` by default (no Euler singularity), any of
``fastrotor.ALL_MODELS`` selectable (a policy trained on ``"el"`` and flown on ``"ne"`` is the
paper's point in RL form); ``scheme`` and ``dt`` as :class:`fastrotor.Simulator`;
``control_every`` steps per action. The ``vehicle`` may have first-order motors and drag
(docs/design.md section 7): the stepper integrates the motor speeds with the state; each
episode starts them at the hover speed. **Domain randomization**: ``randomize`` maps
``"mass"``, ``"inertia"``, ``"k_thrust"``, ``"k_drag"``, ``"rotor_inertia"`` and (with
first-order motors) ``"motor_time_constant"`` to a relative half-width ``w``: each episode
draws the field times ``1 + U(-w, w)`` per environment (a :class:`fastrotor.VehicleBatch`
handed to the stepper). Seeding: ``reset(seed=s)`` makes the
episodes (initial states, randomized vehicles, helix phases) reproducible.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..simulator import Simulator, VehicleBatch
from ..vehicle import Vehicle

__all__ = ["HoverEnv", "HoverVectorEnv", "TrackEnv", "TrackVectorEnv"]

_RANDOMIZABLE = ("mass", "inertia", "k_thrust", "k_drag", "rotor_inertia", "motor_time_constant")
_ACTION_MODES = ("rotor_speeds", "ctbr")
_SPEED_SPAN = 0.5
_MAX_RATE = 4.0
_RATE_GAIN = 15.0
_OBS_BOUND = 100.0


_AXES = {"x": 0, "y": 1, "z": 2}

# An entry of a 3-vector (or 3x3 matrix) over the batch: an ndarray (B,), or the float 0.0 or
# 1.0 (constant; not stored, so products and sums with it cost no NumPy pass).
_Entry = Any


def _scale(a: np.ndarray, x: _Entry) -> _Entry:
    if isinstance(x, float):
        return 0.0 if x == 0.0 else a if x == 1.0 else a * x
    return a * x


def _add(x: _Entry, y: _Entry) -> _Entry:
    return y if isinstance(x, float) and x == 0.0 else x if isinstance(y, float) and y == 0.0 else x + y


def _sub(x: _Entry, y: _Entry) -> _Entry:
    return x if isinstance(y, float) and y == 0.0 else -y if isinstance(x, float) and x == 0.0 else x - y


def _rotate(k: int, c: np.ndarray, s: np.ndarray, v: list[_Entry], transpose: bool = False) -> list[_Entry]:
    """``R_k(t) v`` (``R_k(t)^T v`` with ``transpose``) over the batch, for the rotation by
    ``t`` (cosines ``c``, sines ``s``) about coordinate axis ``k`` (the core's ``rotate``,
    docs/design.md section 1)."""
    i, j = (k + 1) % 3, (k + 2) % 3
    out = list(v)
    if transpose:
        out[i] = _add(_scale(c, v[i]), _scale(s, v[j]))
        out[j] = _sub(_scale(c, v[j]), _scale(s, v[i]))
    else:
        out[i] = _sub(_scale(c, v[i]), _scale(s, v[j]))
        out[j] = _add(_scale(s, v[i]), _scale(c, v[j]))
    return out


def _attitude(sequence: str, cos: np.ndarray, sin: np.ndarray, eta_dot: np.ndarray, out: np.ndarray) -> None:
    """``R(eta)`` row-major into ``out[:, 0:9]`` and ``omega = W(eta) eta_dot`` into
    ``out[:, 9:12]`` (docs/design.md section 1) for the sequence ``"abc"``, from the cosines
    and sines (3, B) of ``eta``: ``R = R_a(eta3) R_b(eta2) R_c(eta1)`` column by column, and
    ``omega = e_c eta1_dot + R_c^T (e_b eta2_dot + R_b^T e_a eta3_dot)`` (paper eq. 9), one
    NumPy pass per non-trivial product or sum over the batch."""
    a, b, c = (_AXES[ch] for ch in sequence)
    for k in range(3):
        col: list[_Entry] = [0.0, 0.0, 0.0]
        col[k] = 1.0
        col = _rotate(c, cos[0], sin[0], col)
        col = _rotate(b, cos[1], sin[1], col)
        col = _rotate(a, cos[2], sin[2], col)
        for row in range(3):
            out[:, 3 * row + k] = col[row]
    w: list[_Entry] = [0.0, 0.0, 0.0]
    w[a] = eta_dot[:, 2]
    w = _rotate(b, cos[1], sin[1], w, transpose=True)
    w[b] = _add(w[b], eta_dot[:, 1])
    w = _rotate(c, cos[0], sin[0], w, transpose=True)
    w[c] = _add(w[c], eta_dot[:, 0])
    for i in range(3):
        out[:, 9 + i] = w[i]


class _Engine:
    """The batch of vehicles and its task; no autoreset (the vector env adds it).

    Every per-step array lives in a buffer made here, written in place (``out=``) by one
    NumPy pass per quantity over all environments: the float64 observation ``obs64`` (B,
    obs_size) holds the parts the reward and the checks read (``e_p``, ``e_v``, ``R``,
    ``omega``: views into it), so an observation is computed once; only the arrays handed to
    the caller (observation, reward, flags) are new each step, as a caller may keep them.
    """

    def __init__(
        self,
        num_envs: int,
        task: str,
        *,
        vehicle: Vehicle | None,
        model: str,
        scheme: str,
        dt: float,
        control_every: int,
        action_mode: str,
        max_episode_steps: int,
        randomize: dict[str, float] | None,
        box: float,
        max_tilt: float,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if action_mode not in _ACTION_MODES:
            raise ValueError(f"action_mode must be one of {_ACTION_MODES}, got {action_mode!r}")
        for name, value in (("control_every", control_every), ("max_episode_steps", max_episode_steps)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        for name, limit in (("box", box), ("max_tilt", max_tilt)):
            if not (isinstance(limit, (int, float)) and np.isfinite(limit) and limit > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {limit!r}")
        self.randomize = dict(randomize or {})
        for field, width in self.randomize.items():
            if field not in _RANDOMIZABLE:
                raise ValueError(f"randomize keys must be among {_RANDOMIZABLE}, got {field!r}")
            if not (isinstance(width, (int, float)) and 0 <= width < 1):
                raise ValueError(f"randomize[{field!r}] must be a relative half-width in [0, 1), got {width!r}")
        self.base = vehicle if vehicle is not None else Vehicle.preset("paper")
        if not isinstance(self.base, Vehicle):
            raise TypeError(f"vehicle must be a fastrotor.Vehicle, got {type(self.base).__name__}")
        self.motor = self.base.motor.time_constant > 0
        if "motor_time_constant" in self.randomize and not self.motor:
            raise ValueError(
                "randomize['motor_time_constant'] needs a vehicle with first-order motors "
                f"(vehicle.motor.time_constant > 0), got time constant {self.base.motor.time_constant!r}"
            )
        self.num_envs = int(num_envs)
        self.task = task
        self.sim = Simulator(self.base, model=model, scheme=scheme, dt=dt)
        self.sequence = self.sim.sequence
        self.control_every = int(control_every)
        self.action_mode = action_mode
        self.max_episode_steps = int(max_episode_steps)
        self.box, self.cos_tilt = float(box), float(np.cos(max_tilt))
        self.n_rotors = self.base.n_rotors
        self.action_size = self.n_rotors if action_mode == "rotor_speeds" else 4
        self.obs_size = 18 + self.action_size + (self.n_rotors if self.motor else 0)
        b, n, na = self.num_envs, self.n_rotors, self.action_size
        self.fleet = VehicleBatch.around(self.base, b)
        self.a0 = self.base.allocation_matrix
        self.hover = np.empty(b)
        self.weight = np.empty(b)
        self.inertia = np.empty((b, 3, 3))
        self.alloc_pinv = np.empty((b, n, 4))
        self._derive(np.arange(b))
        # -- state and per-step buffers (module docs of the class) --
        self.q = np.zeros((b, 12))  # the stepper's canonical q, written by each step
        self.steps = np.zeros(b, dtype=np.int64)
        self.phase = np.zeros(b)
        self.last_action = np.zeros((b, na))
        self._action = np.zeros((b, na))  # the clipped action being applied (swapped in)
        self.rotor_speeds = np.repeat(self.hover[:, None], n, axis=1)
        self._speeds = np.empty((b, n))
        self._q0 = np.zeros((b, 12))  # reset rows (the stepper ignores the unmasked ones)
        self._u0 = self.rotor_speeds.copy()
        self._cos, self._sin = np.empty((3, b)), np.empty((3, b))
        self._time = np.empty(b)
        self._ref = np.empty((b, 6))  # p_ref, p_dot_ref
        if task == "hover":
            self._ref[:] = (0.0, 0.0, 2.0, 0.0, 0.0, 0.0)
        self.obs64 = np.zeros((b, self.obs_size))
        self.e_p, self.e_v = self.obs64[:, 0:3], self.obs64[:, 3:6]
        self.r, self.omega = self.obs64[:, 6:15], self.obs64[:, 15:18]
        # The squared observation and the matrix summing its groups: |e_p|^2, |e_v|^2,
        # |omega|^2, |a|^2 (one matrix product), and the reward's weights of their roots.
        self._squares = np.empty((b, 18 + na))
        self._groups = np.zeros((18 + na, 4))
        for g, cols in enumerate((range(0, 3), range(3, 6), range(15, 18), range(18, 18 + na))):
            self._groups[list(cols), g] = 1.0
        self._sums = np.empty((b, 4))
        self._weights = np.array([1.0, 0.1, 0.05, 0.01])
        self._abs = np.empty((b, 3))
        self._finite = True  # whether the last observed q was finite (no stopped trajectory)
        self.stepper = self.sim.stepper(
            self.q,
            rotor_speeds0=self.rotor_speeds if self.motor else None,
            vehicles=self.fleet if self.randomize else None,
        )

    def _derive(self, rows: np.ndarray) -> None:
        """Hover speed, weight, inertia and allocation pseudo-inverse of the environments
        ``rows`` (indices) from ``self.fleet``."""
        f = self.fleet
        k_thrust = f.k_thrust[rows]
        self.hover[rows] = np.sqrt(f.mass[rows] * f.gravity[rows] / (self.n_rotors * k_thrust))
        self.weight[rows] = f.mass[rows] * f.gravity[rows]
        self.inertia[rows] = np.asarray(f.inertia, dtype=float)[rows]
        k0, b0 = self.base.k_thrust, self.base.k_drag
        a = np.broadcast_to(self.a0, (rows.size,) + self.a0.shape).copy()
        a[:, :3] *= (k_thrust / k0)[:, None, None]
        if b0 > 0:
            a[:, 3] *= (f.k_drag[rows] / b0)[:, None]
        self.alloc_pinv[rows] = np.linalg.pinv(a)

    # -- the task -------------------------------------------------------------------------------

    def reference(self, t: np.ndarray, rows: Any = slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """``p_ref`` and ``p_dot_ref`` (len(t), 3) at times ``t`` of the environments ``rows``."""
        if self.task == "hover":
            p = np.zeros((t.size, 3))
            p[:, 2] = 2.0
            return p, np.zeros((t.size, 3))
        w, r = 0.5, 1.5
        ang = w * t + self.phase[rows]
        p = np.stack([r * np.cos(ang), r * np.sin(ang), 2.0 + 0.1 * t], axis=1)
        v = np.stack([-r * w * np.sin(ang), r * w * np.cos(ang), np.full_like(t, 0.1)], axis=1)
        return p, v

    def reset(self, mask: np.ndarray, rng: np.random.Generator) -> None:
        """New episodes for the environments in ``mask``; only their rows are touched (the
        generator's draws, in this order: helix phases, positions, angles, velocities, rates,
        then each randomized field)."""
        rows = np.flatnonzero(mask)
        n = rows.size
        if n == 0:
            return
        if self.task == "track":
            self.phase[rows] = rng.uniform(-np.pi, np.pi, n)
        p_ref, v_ref = self.reference(np.zeros(n), rows)
        q0 = self._q0
        q0[rows, 0:3] = p_ref + rng.uniform(-0.5, 0.5, (n, 3))
        q0[rows, 3:6] = rng.uniform(-0.3, 0.3, (n, 3))
        q0[rows, 6:9] = v_ref + rng.uniform(-0.5, 0.5, (n, 3))
        q0[rows, 9:12] = rng.uniform(-0.5, 0.5, (n, 3))
        vehicles = None
        if self.randomize:
            fields = {
                "mass": self.fleet.mass.copy(),
                "inertia": np.array(self.fleet.inertia, dtype=float),
                "k_thrust": self.fleet.k_thrust.copy(),
                "k_drag": self.fleet.k_drag.copy(),
                "rotor_inertia": self.fleet.rotor_inertia.copy(),
                "motor_time_constant": self.fleet.motor_time_constant.copy(),
            }
            base = self.base
            for field, width in self.randomize.items():
                scale = 1.0 + rng.uniform(-width, width, n)
                value = base.motor.time_constant if field == "motor_time_constant" else getattr(base, field)
                nominal = np.asarray(value, dtype=float)
                if field == "inertia":
                    fields[field][rows] = nominal[None] * scale[:, None, None]
                else:
                    fields[field][rows] = nominal * scale
            self.fleet = VehicleBatch.around(base, self.num_envs, **fields)
            self._derive(rows)
            vehicles = self.fleet
        u0 = None
        if self.motor:
            # Each episode starts with the motors at the (per-environment) hover speed.
            self.rotor_speeds[rows] = self.hover[rows, None]
            self._u0[rows] = self.hover[rows, None]
            u0 = self._u0
        self.stepper.reset(mask, q0, rotor_speeds0=u0, vehicles=vehicles)
        self.q[rows] = q0[rows]
        self.steps[rows] = 0
        self.last_action[rows] = 0.0

    def speeds(self, a: np.ndarray) -> np.ndarray:
        """Rotor speeds (B, n) of actions ``a`` (B, A) in [-1, 1] (into a buffer). The rate
        controller reads the body rates of the last observation (:meth:`observe`, of the
        current ``q``)."""
        u = self._speeds
        if self.action_mode == "rotor_speeds":
            np.multiply(a, _SPEED_SPAN, out=u)
            u += 1.0
            u *= self.hover[:, None]
            return u
        omega = self.omega
        j_omega = np.einsum("bij,bj->bi", self.inertia, omega)
        moment = np.einsum("bij,bj->bi", self.inertia, _RATE_GAIN * (_MAX_RATE * a[:, 1:4] - omega))
        moment += np.cross(omega, j_omega)
        wrench = np.concatenate([(self.weight * (1.0 + a[:, 0]))[:, None], moment], axis=1)
        squared = np.einsum("bij,bj->bi", self.alloc_pinv, wrench)
        np.clip(squared, 0.0, (2.0 * self.hover[:, None]) ** 2, out=squared)
        return np.sqrt(squared, out=u)

    def advance(self, actions: Any) -> None:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, self.action_size):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.action_size}), got shape {a.shape}")
        # One reduction; a sum that overflows from finite entries falls back to the exact check.
        if not np.isfinite(np.add.reduce(a, axis=None)) and not np.isfinite(a).all():
            raise ValueError("actions must be finite")
        np.clip(a, -1.0, 1.0, out=self._action)
        self.stepper.step(self.speeds(self._action), self.control_every, self.q)
        if self.motor:
            self.stepper.read_rotor_speeds(self.rotor_speeds)
        self.steps += 1
        self.last_action, self._action = self._action, self.last_action

    def observe(self) -> np.ndarray:
        """Observations (B, obs_size) float32 (a new array); ``obs64`` (the unclipped float64
        values) and its views ``e_p``, ``e_v``, ``r``, ``omega`` hold the parts."""
        q, o = self.q, self.obs64
        # One reduction decides whether any entry is non-finite (a stopped trajectory reads
        # NaN); only then is q cleaned (in place: the next step overwrites it).
        self._finite = bool(np.isfinite(np.add.reduce(q, axis=None)))
        if not self._finite:
            np.nan_to_num(q, copy=False)
        if self.task == "track":
            np.multiply(self.steps, self.control_every * self.sim.dt, out=self._time)
            p, v = self.reference(self._time)
            self._ref[:, 0:3], self._ref[:, 3:6] = p, v
        np.subtract(q[:, 0:3], self._ref[:, 0:3], out=self.e_p)
        np.subtract(q[:, 6:9], self._ref[:, 3:6], out=self.e_v)
        eta = q[:, 3:6].T
        np.cos(eta, out=self._cos)
        np.sin(eta, out=self._sin)
        _attitude(self.sequence, self._cos, self._sin, q[:, 9:12], o[:, 6:18])
        na = self.action_size
        o[:, 18 : 18 + na] = self.last_action
        if self.motor:
            m = o[:, 18 + na :]
            np.divide(self.rotor_speeds, self.hover[:, None], out=m)
            m -= 1.0
            np.nan_to_num(m, copy=False)
        return np.clip(o, -_OBS_BOUND, _OBS_BOUND, out=np.empty(o.shape, np.float32))

    def outcome(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rewards (B,) float64, terminations and truncations (B,) bool (new arrays) of the
        last :meth:`observe`: ``exp(-(|e_p| + 0.1 |e_v| + 0.05 |omega| + 0.01 |a|^2))``."""
        o, sq, sums, absolute = self.obs64, self._squares, self._sums, self._abs
        head = o[:, : sq.shape[1]]
        np.multiply(head, head, out=sq)
        np.matmul(sq, self._groups, out=sums)
        np.sqrt(sums[:, :3], out=sums[:, :3])
        cost = np.matmul(sums, self._weights)
        reward = np.exp(np.negative(cost, out=cost), out=cost)
        terminated = np.less(self.q[:, 2], 0.0)  # crashed
        np.abs(self.e_p, out=absolute)
        largest = np.maximum(absolute[:, 0], absolute[:, 1])
        np.maximum(largest, absolute[:, 2], out=largest)
        terminated |= largest > self.box  # outside
        terminated |= self.r[:, 8] < self.cos_tilt  # tilted: R_33 = cos(body z, world z)
        bad = ~np.isfinite(reward)
        if bad.any():
            terminated |= bad
            reward[bad] = 0.0
        if not self._finite:
            terminated |= self.stepper.status != 0  # stopped (its row read NaN)
        truncated = self.steps >= self.max_episode_steps
        truncated &= ~terminated
        return reward, terminated, truncated


def _spaces(engine: _Engine) -> tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-_OBS_BOUND, _OBS_BOUND, (engine.obs_size,), np.float32)
    act = spaces.Box(-1.0, 1.0, (engine.action_size,), np.float32)
    return obs, act


class _QuadVectorEnv(VectorEnv):
    """The vector environment of one task (see the module docs); autoreset in Gymnasium 1.x's
    next-step mode: the step after an episode ends resets that environment, ignores its
    action and returns its first observation with reward 0, not terminated, not truncated."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    _task = "hover"

    def __init__(
        self,
        num_envs: int = 1,
        *,
        vehicle: Vehicle | None = None,
        model: str = "ne-quat",
        scheme: str = "ode3",
        dt: float = 0.01,
        control_every: int = 1,
        action_mode: str = "rotor_speeds",
        max_episode_steps: int = 500,
        randomize: dict[str, float] | None = None,
        box: float = 3.0,
        max_tilt: float = 1.2,
    ) -> None:
        self.engine = _Engine(
            num_envs,
            self._task,
            vehicle=vehicle,
            model=model,
            scheme=scheme,
            dt=dt,
            control_every=control_every,
            action_mode=action_mode,
            max_episode_steps=max_episode_steps,
            randomize=randomize,
            box=box,
            max_tilt=max_tilt,
        )
        self.num_envs = self.engine.num_envs
        self.single_observation_space, self.single_action_space = _spaces(self.engine)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if isinstance(seed, list):
            raise ValueError("seed must be an int or None (one generator serves every environment)")
        if seed is not None:
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(seed)
        self.engine.reset(np.ones(self.num_envs, dtype=bool), self.np_random)
        self._autoreset[:] = False
        obs = self.engine.observe()
        return obs, {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        e = self.engine
        e.advance(actions)
        done = self._autoreset  # replaced below, never written in place
        resetting = bool(done.any())
        if resetting:
            e.reset(done, self.np_random)
        obs = e.observe()
        reward, terminated, truncated = e.outcome()
        if resetting:
            reward[done], terminated[done], truncated[done] = 0.0, False, False
        self._autoreset = terminated | truncated
        return obs, reward, terminated, truncated, {}


class HoverVectorEnv(_QuadVectorEnv):
    """Hover at ``(0, 0, 2)`` m, ``num_envs`` vehicles stepped in one Rust call (module docs)."""

    _task = "hover"


class TrackVectorEnv(_QuadVectorEnv):
    """Follow a helix, ``num_envs`` vehicles stepped in one Rust call (module docs)."""

    _task = "track"


class _QuadEnv(gymnasium.Env):
    """One vehicle of a task (module docs); the same keyword arguments as the vector envs."""

    metadata = {"render_modes": []}
    _task = "hover"

    def __init__(self, **kwargs: Any) -> None:
        self.engine = _Engine(
            1,
            self._task,
            vehicle=kwargs.pop("vehicle", None),
            model=kwargs.pop("model", "ne-quat"),
            scheme=kwargs.pop("scheme", "ode3"),
            dt=kwargs.pop("dt", 0.01),
            control_every=kwargs.pop("control_every", 1),
            action_mode=kwargs.pop("action_mode", "rotor_speeds"),
            max_episode_steps=kwargs.pop("max_episode_steps", 500),
            randomize=kwargs.pop("randomize", None),
            box=kwargs.pop("box", 3.0),
            max_tilt=kwargs.pop("max_tilt", 1.2),
        )
        if kwargs:
            raise TypeError(f"unexpected keyword arguments {sorted(kwargs)}")
        self.observation_space, self.action_space = _spaces(self.engine)
        self.render_mode = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.engine.reset(np.ones(1, dtype=bool), self.np_random)
        obs = self.engine.observe()
        return obs[0], {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.engine.advance(np.asarray(action, dtype=np.float64).reshape(1, -1))
        obs = self.engine.observe()
        reward, terminated, truncated = self.engine.outcome()
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), {}


class HoverEnv(_QuadEnv):
    """``fastrotor/Hover-v0``: one vehicle hovering at ``(0, 0, 2)`` m (module docs)."""

    _task = "hover"


class TrackEnv(_QuadEnv):
    """``fastrotor/Track-v0``: one vehicle following a helix (module docs)."""

    _task = "track"
