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
3 m), a tilt above ``max_tilt`` (default 1.2 rad, in ``(0, pi]``, the angle between body z
and world z: ``R_33 < cos(max_tilt)``), or a trajectory the stepper stopped (non-finite;
singular for the Euler-angle models; it is observed as at rest at the origin, level, so that
its observation and reward stay finite).
**Truncation**: ``max_episode_steps`` steps (default 500, i.e. 5 s at the default 10 ms).

**Where it runs**: the action mapping, observation, reward and flags are one Rust call each
for all environments (``fastrotor._core.EnvKernel``, the core's ``envs`` module: the formulas
above, rayon-parallel for large batches, the GIL released), around the stepper's step; only
the rows being reset go through NumPy.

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

import threading
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import _checks, _core
from ..simulator import Simulator, VehicleBatch
from ..vehicle import Vehicle

__all__ = ["HoverEnv", "HoverVectorEnv", "TrackEnv", "TrackVectorEnv"]

_RANDOMIZABLE = ("mass", "inertia", "k_thrust", "k_drag", "rotor_inertia", "motor_time_constant")
_ACTION_MODES = ("rotor_speeds", "ctbr")
_OBS_BOUND = 100.0
_HOVER_AT = (0.0, 0.0, 2.0)  # the hover task's set point, m
_HELIX = (1.5, 0.5, 2.0, 0.1)  # the track task's helix: radius m, rate rad/s, height m, climb m/s
# An episode's start: the reference plus offsets drawn uniformly within these half-widths, in q's
# order: position (m), angles (rad), velocity (m/s), rates (rad/s).
_START_HALF_WIDTH = np.array([0.5] * 3 + [0.3] * 3 + [0.5] * 6)
_HOVER_POINT, _AT_REST = np.array(_HOVER_AT), np.zeros(3)  # read-only views of these: reference()
_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))


class _Engine:
    """The batch of vehicles and its task; no autoreset (the vector env adds it).

    A step is three Rust calls over all environments: the kernel's ``actions`` (the action
    mapping, :mod:`fastrotor_dynamics::envs`), the stepper's ``step``, the kernel's ``evaluate``
    (observation, reward, flags from the stepper's frame ``[p, v, R, omega]``); every per-step
    buffer is made here and written in place, except the arrays handed to the caller
    (observation, reward, flags), new each step as a caller may keep them. NumPy works only on
    the rows being reset (:meth:`reset`).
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
        self.kernel = _core.EnvKernel(
            n_rotors=n,
            action_mode=action_mode,
            motor=self.motor,
            step_time=self.control_every * self.sim.dt,
            box_half_width=self.box,
            max_tilt=float(max_tilt),
            max_episode_steps=self.max_episode_steps,
            **({"hover": _HOVER_AT} if task == "hover" else {"helix": _HELIX}),
        )
        # -- state and per-step buffers (the class docs) --
        self.frame = np.zeros((b, 18))  # the stepper's frame [p, v, R, omega], read after each step
        self.steps = np.zeros(b, dtype=np.int64)
        self.phase = np.zeros(b)
        self.last_action = np.zeros((b, na))
        self._action = np.zeros((b, na))  # the clipped action being applied (swapped in)
        self.rotor_speeds = np.repeat(self.hover[:, None], n, axis=1)
        self._speeds = np.empty((b, n))
        self._q0 = np.zeros((b, 12))  # reset rows (the stepper ignores the unmasked ones)
        self._u0 = self.rotor_speeds.copy()
        self._outcome: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.stepper = self.sim.stepper(
            np.zeros((b, 12)),
            rotor_speeds0=self.rotor_speeds if self.motor else None,
            vehicles=self.fleet if self.randomize else None,
        )

    @property
    def q(self) -> np.ndarray:
        """The stepper's canonical ``q`` (B, 12) (a copy; NaN rows for stopped trajectories)."""
        return self.stepper.q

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
            return np.broadcast_to(_HOVER_POINT, (t.size, 3)), np.broadcast_to(_AT_REST, (t.size, 3))
        r, w, height, climb = _HELIX
        ang = w * t + self.phase[rows]
        p = np.stack([r * np.cos(ang), r * np.sin(ang), height + climb * t], axis=1)
        v = np.stack([-r * w * np.sin(ang), r * w * np.cos(ang), np.full_like(t, climb)], axis=1)
        return p, v

    def reset(self, mask: np.ndarray, rng: np.random.Generator) -> None:
        """New episodes for the environments in ``mask``; only their rows are touched (the
        generator's draws, in this order: helix phases (one per reset row), the start offsets
        from the reference (one ``(rows, 12)`` draw, row by row in ``q``'s order: position,
        angles, velocity, rates, within :data:`_START_HALF_WIDTH`), then each randomized
        field)."""
        rows = np.flatnonzero(mask)
        n = rows.size
        if n == 0:
            return
        if self.task == "track":
            self.phase[rows] = rng.uniform(-np.pi, np.pi, n)
        # Uniform in [-w, w) (the generator's random() in [0, 1), scaled: one draw for all).
        start = rng.random((n, 12))
        start *= 2.0 * _START_HALF_WIDTH
        start -= _START_HALF_WIDTH
        p_ref, v_ref = self.reference(np.zeros(n), rows)
        start[:, 0:3] += p_ref
        start[:, 6:9] += v_ref
        q0 = self._q0
        q0[rows] = start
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
        self.steps[rows] = 0
        self.last_action[rows] = 0.0

    def advance(self, actions: Any) -> None:
        """Step every environment under ``actions`` (B, A) in [-1, 1] (clipped): the kernel maps
        them to rotor speeds (the rate controller reading the frame of the current state), the
        stepper holds them over ``control_every`` steps."""
        a = actions
        if type(a) is not np.ndarray or a.dtype not in _FLOATS or not a.flags.c_contiguous:
            try:
                a = np.ascontiguousarray(a, dtype=np.float64)
            except (TypeError, ValueError) as err:
                raise ValueError(f"actions must be an array of numbers, got {type(actions).__name__}: {err}") from None
        self.kernel.actions(
            a, self.frame, self.hover, self.weight, self.inertia, self.alloc_pinv, self._action, self._speeds
        )
        self.stepper.step(self._speeds, self.control_every)
        if self.motor:
            self.stepper.read_rotor_speeds(self.rotor_speeds)
        self.steps += 1
        self.last_action, self._action = self._action, self.last_action

    def read_frame(self) -> np.ndarray:
        """The stepper's frame ``[p, v_world, R row-major, omega_body]`` (B, 18) into
        :attr:`frame` (:meth:`fastrotor.Stepper.frame`: from the native state, NaN rows for
        stopped trajectories) and return it."""
        return self.stepper.frame(out=self.frame)

    def observe(self, resetting: np.ndarray | None = None) -> np.ndarray:
        """Observations (B, obs_size) float32 (a new array) of the current state; the rewards
        and flags of the same evaluation are :meth:`outcome`'s. ``resetting`` (B,) bool: the
        rows whose episode starts here (reward 0, neither flag)."""
        f = self.read_frame()
        b = self.num_envs
        obs = np.empty((b, self.obs_size), np.float32)
        reward, terminated, truncated = np.empty(b), np.empty(b, np.bool_), np.empty(b, np.bool_)
        self.kernel.evaluate(
            f,
            self.hover,
            self.rotor_speeds if self.motor else None,
            self.last_action,
            self.steps,
            self.phase if self.task == "track" else None,
            resetting,
            obs,
            reward,
            terminated,
            truncated,
        )
        self._outcome = (reward, terminated, truncated)
        return obs

    def outcome(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rewards (B,) float64, terminations and truncations (B,) bool of the last
        :meth:`observe` (module docs)."""
        if self._outcome is None:
            raise RuntimeError("outcome() needs an observe() first")
        return self._outcome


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
        # Held through every reset and step (the engine's buffers live between its calls):
        # calls from several threads run one after the other.
        self._lock = threading.Lock()

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if isinstance(seed, list):
            raise ValueError("seed must be an int or None (one generator serves every environment)")
        seed = _checks.seed("seed", seed)
        with self._lock:
            if seed is not None:
                self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(seed)
            self.engine.reset(np.ones(self.num_envs, dtype=bool), self.np_random)
            self._autoreset[:] = False
            obs = self.engine.observe()
        return obs, {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        with self._lock:
            return self._step(actions)

    def _step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        e = self.engine
        e.advance(actions)
        done = self._autoreset  # replaced below, never written in place
        resetting = bool(done.any())
        if resetting:
            e.reset(done, self.np_random)
        obs = e.observe(done if resetting else None)
        reward, terminated, truncated = e.outcome()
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
        self._lock = threading.Lock()  # as the vector envs'

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seed = _checks.seed("seed", seed)
        with self._lock:
            super().reset(seed=seed)
            self.engine.reset(np.ones(1, dtype=bool), self.np_random)
            obs = self.engine.observe()
        return obs[0], {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f"action must be an array of numbers, got {type(action).__name__}: {err}") from None
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got shape {a.shape}")
        with self._lock:
            self.engine.advance(a.reshape(1, -1))
            obs = self.engine.observe()
            reward, terminated, truncated = self.engine.outcome()
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), {}


class HoverEnv(_QuadEnv):
    """``fastrotor/Hover-v0``: one vehicle hovering at ``(0, 0, 2)`` m (module docs)."""

    _task = "hover"


class TrackEnv(_QuadEnv):
    """``fastrotor/Track-v0``: one vehicle following a helix (module docs)."""

    _task = "track"
