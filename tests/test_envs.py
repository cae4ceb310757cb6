"""fastrotor.envs: Gymnasium's checker on the single envs, shapes and dtypes of the vector envs,
next-step autoreset, seeding, domain randomization; `import fastrotor` stays gymnasium-free."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import fastrotor as fr  # noqa: E402
import fastrotor.envs as envs  # noqa: E402


def test_import_fastrotor_does_not_import_gymnasium():
    code = "import sys, fastrotor; assert 'gymnasium' not in sys.modules, 'gymnasium imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("env_id", ["fastrotor/Hover-v0", "fastrotor/Track-v0"])
@pytest.mark.parametrize("kwargs", [{}, {"action_mode": "ctbr", "randomize": {"mass": 0.1, "inertia": 0.1}}])
def test_the_single_envs_pass_gymnasiums_checker(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("cls", [envs.HoverVectorEnv, envs.TrackVectorEnv])
@pytest.mark.parametrize("action_mode", ["rotor_speeds", "ctbr"])
def test_vector_env_shapes_and_dtypes(cls, action_mode):
    env = cls(6, action_mode=action_mode)
    obs, info = env.reset(seed=0)
    assert obs.shape == (6, 22) and obs.dtype == np.float32 and isinstance(info, dict)
    assert env.observation_space.contains(obs)
    assert env.action_space.shape == (6, 4) and env.single_action_space.shape == (4,)
    env.action_space.seed(0)
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs.shape == (6, 22) and obs.dtype == np.float32
        assert reward.shape == (6,) and reward.dtype == np.float64
        assert terminated.shape == truncated.shape == (6,) and terminated.dtype == truncated.dtype == np.bool_
    # The rotation block is a rotation matrix; the last action is observed.
    r = obs[:, 6:15].reshape(6, 3, 3).astype(float)
    np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (6, 3, 3)), atol=1e-5)


def test_autoreset_is_next_step():
    env = envs.HoverVectorEnv(3, max_episode_steps=3)
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    env.reset(seed=1)
    a = np.full((3, 4), 0.2, dtype=np.float32)
    for k in range(1, 4):
        obs, reward, terminated, truncated, _ = env.step(a)
        assert not terminated.any()
        assert truncated.all() == (k == 3) and truncated.any() == (k == 3)
    np.testing.assert_allclose(obs[:, -4:], 0.2, rtol=1e-6)
    # The next step resets: reward 0, neither flag, the first observation (no last action).
    obs, reward, terminated, truncated, _ = env.step(a)
    assert (reward == 0).all() and not terminated.any() and not truncated.any()
    np.testing.assert_array_equal(obs[:, -4:], 0.0)
    assert (np.abs(obs[:, 0:3]) <= 0.5 + 1e-6).all()
    np.testing.assert_array_equal(env.engine.steps, 0)
    # ... and the episode goes on from there.
    _, reward, _, truncated, _ = env.step(a)
    assert (reward != 0).all() and not truncated.any()


def test_a_crash_terminates_and_resets_only_that_env():
    env = envs.HoverVectorEnv(2, max_episode_steps=1000)
    env.reset(seed=2)
    a = np.zeros((2, 4), dtype=np.float32)
    a[1] = -1.0  # a quarter of the weight: env 1 falls 2 m to the ground
    ended = None
    for k in range(200):
        _, _, terminated, truncated, _ = env.step(a)
        assert not terminated[0] and not truncated.any()
        if terminated[1]:
            ended = k
            break
    assert ended is not None and env.engine.q[1, 2] < 0.0
    _, reward, terminated, _, _ = env.step(a)
    assert reward[1] == 0.0 and not terminated[1] and env.engine.steps[1] == 0 and env.engine.steps[0] == ended + 2


def _rollout(env, seed, steps=20):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(99)
    out = [obs]
    for _ in range(steps):
        out.append(env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))[0])
    return np.stack(out)


@pytest.mark.parametrize("cls", [envs.HoverVectorEnv, envs.TrackVectorEnv])
def test_seeding_is_reproducible(cls):
    kw = {"randomize": {"mass": 0.2, "k_thrust": 0.1}}
    a, b = _rollout(cls(4, **kw), 7), _rollout(cls(4, **kw), 7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _rollout(cls(4, **kw), 8))


@pytest.mark.parametrize("cls", [envs.TrackVectorEnv, envs.TrackEnv])
def test_steps_from_two_threads_serialize(cls):
    """Each step runs whole under the environment's lock: with the same actions, 4 x 60 steps
    from four threads (episodes ending and resetting on the way) leave exactly the state and
    the random stream of 240 steps from one."""
    kw = {"randomize": {"mass": 0.2}, "max_episode_steps": 3}
    shared, alone = (cls(**kw) if cls is envs.TrackEnv else cls(8, **kw) for _ in range(2))
    action = np.full(shared.action_space.shape, 0.1)
    for env in (shared, alone):
        env.reset(seed=3)

    def work() -> None:
        for _ in range(60):
            shared.step(action)

    with ThreadPoolExecutor(4) as pool:
        for running in [pool.submit(work) for _ in range(4)]:
            running.result()  # (re-raises a thread's error)
    for _ in range(240):
        alone.step(action)
    np.testing.assert_array_equal(shared.step(action)[0], alone.step(action)[0])
    np.testing.assert_array_equal(shared.np_random.random(4), alone.np_random.random(4))


def test_domain_randomization_draws_vehicles_per_episode():
    env = envs.HoverVectorEnv(16, randomize={"mass": 0.2})
    env.reset(seed=0)
    first = env.engine.fleet.mass.copy()
    base = fr.Vehicle.preset("paper").mass
    assert len(np.unique(first)) == 16 and np.all(np.abs(first / base - 1) <= 0.2)
    env.reset(seed=1)
    assert not np.array_equal(first, env.engine.fleet.mass)
    # The stepper flies them: at equal hover-scaled actions each env holds its own hover speed.
    np.testing.assert_allclose(
        env.engine.hover**2 * 4 * fr.Vehicle.preset("paper").k_thrust, env.engine.fleet.mass * 9.81
    )


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="num_envs"):
        envs.HoverVectorEnv(0)
    with pytest.raises(ValueError, match="action_mode"):
        envs.HoverVectorEnv(2, action_mode="torques")
    with pytest.raises(ValueError, match="randomize"):
        envs.HoverVectorEnv(2, randomize={"color": 0.1})
    with pytest.raises(ValueError, match="model"):
        envs.HoverVectorEnv(2, model="pid")
    env = envs.HoverVectorEnv(2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        env.step(np.zeros((3, 4)))
    # Found by tests/test_fuzz_api.py (session 14): Gymnasium's own `Error` for a seed, and a
    # single env's action reshaped whatever its shape.
    for make in (lambda: envs.HoverVectorEnv(2), envs.TrackEnv):
        with pytest.raises(TypeError, match="seed must be None or an int >= 0, got float 0.0"):
            make().reset(seed=0.0)
        with pytest.raises(ValueError, match="seed must be None or an int >= 0, got -1"):
            make().reset(seed=-1)
    single = envs.TrackEnv()
    single.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(4,\), got shape \(2, 2\)"):
        single.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="action must be an array of numbers"):
        single.step("fast")


CRAZYFLIE = fr.Vehicle.preset("crazyflie")  # first-order motors and drag


def test_a_vehicle_with_motors_flies_and_observes_its_motor_speeds():
    assert CRAZYFLIE.motor.time_constant > 0
    env = gym.make("fastrotor/Hover-v0", vehicle=CRAZYFLIE, dt=0.002, control_every=2)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (26,)  # 18 + 4 actions + 4 motor speeds
    np.testing.assert_allclose(obs[-4:], 0.0, atol=1e-6)  # episodes start at hover speed
    obs, *_ = env.step(np.ones(4, dtype=np.float32))
    lag = obs[-4:]
    # Commanded 1.5 x hover: the motors move towards it, lagging behind.
    assert np.all(lag > 0.0) and np.all(lag < 0.5), lag


def test_motor_time_constants_are_randomized_per_episode_reproducibly():
    kwargs = {"vehicle": CRAZYFLIE, "dt": 0.002, "randomize": {"motor_time_constant": 0.3}}
    env = envs.HoverVectorEnv(8, **kwargs)
    obs, _ = env.reset(seed=4)
    assert obs.shape == (8, 26)
    tau = env.engine.fleet.motor_time_constant.copy()
    assert np.ptp(tau) > 0 and np.all(np.abs(tau / CRAZYFLIE.motor.time_constant - 1) <= 0.3)
    a = np.ones((8, 4), dtype=np.float32)
    lag = env.step(a)[0][:, -4:]
    # A faster motor (smaller time constant) gets nearer the command in one step.
    order = np.argsort(tau)
    assert np.all(np.diff(lag[order, 0]) < 0), (tau[order], lag[order, 0])
    again = envs.HoverVectorEnv(8, **kwargs)
    obs2, _ = again.reset(seed=4)
    np.testing.assert_array_equal(obs, obs2)
    np.testing.assert_array_equal(again.engine.fleet.motor_time_constant, tau)
    np.testing.assert_array_equal(again.step(a)[0], env.engine.observe())


def test_randomizing_an_ideal_motor_is_refused():
    with pytest.raises(ValueError, match="motor_time_constant"):
        envs.HoverVectorEnv(2, randomize={"motor_time_constant": 0.1})


# -- the buffered step: each part against its documented formula -----------------------------


def _documented(env, actions):
    """Observation, reward and termination of the module docs, from the stepper's q."""
    e = env.engine
    q = np.nan_to_num(e.stepper.q)
    t = e.steps * (e.control_every * e.sim.dt)
    p_ref, v_ref = e.reference(t.astype(float))
    e_p, e_v = q[:, 0:3] - p_ref, q[:, 6:9] - v_ref
    r = fr.kinematics.rotation_matrix(q[:, 3:6], e.sequence)
    omega = np.einsum("bij,bj->bi", fr.kinematics.w_matrix(q[:, 3:6], e.sequence), q[:, 9:12])
    a = np.clip(actions, -1, 1)
    obs = np.concatenate([e_p, e_v, r.reshape(-1, 9), omega, a], axis=1)
    cost = (
        np.linalg.norm(e_p, axis=1)
        + 0.1 * np.linalg.norm(e_v, axis=1)
        + 0.05 * np.linalg.norm(omega, axis=1)
        + 0.01 * np.sum(a**2, axis=1)
    )
    terminated = (e.stepper.status != 0) | (q[:, 2] < 0) | (np.abs(e_p).max(axis=1) > e.box) | (r[:, 2, 2] < e.cos_tilt)
    return np.clip(obs, -100, 100).astype(np.float32), np.exp(-cost), terminated


@pytest.mark.parametrize("cls", [envs.HoverVectorEnv, envs.TrackVectorEnv])
@pytest.mark.parametrize("action_mode", ["rotor_speeds", "ctbr"])
def test_each_step_matches_the_documented_observation_reward_and_termination(cls, action_mode):
    env = cls(32, action_mode=action_mode, max_episode_steps=25)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    seen_end = seen_reset = 0
    previous_end = np.zeros(32, dtype=bool)
    for _ in range(60):
        a = rng.uniform(-1.5, 1.5, env.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, _ = env.step(a)
        obs_doc, reward_doc, terminated_doc = _documented(env, a.astype(float))
        a_obs = np.where(previous_end[:, None], 0.0, np.clip(a, -1, 1))  # reset rows: no action
        obs_doc[:, 18:22] = a_obs
        live = ~previous_end
        np.testing.assert_allclose(obs, obs_doc, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(reward[live], reward_doc[live], rtol=1e-12)
        np.testing.assert_array_equal(terminated[live], terminated_doc[live])
        np.testing.assert_array_equal(truncated[live], (env.engine.steps >= 25)[live] & ~terminated[live])
        assert (reward[previous_end] == 0).all() and not (terminated | truncated)[previous_end].any()
        seen_end += int((terminated | truncated).sum())
        seen_reset += int(previous_end.sum())
        previous_end = terminated | truncated
    assert seen_end > 0 and seen_reset > 0  # the checks covered ends and autoresets


@pytest.mark.parametrize("model", fr.ALL_MODELS)
def test_the_observed_attitude_is_r_and_w_of_q_for_every_model(model):
    env = envs.HoverVectorEnv(50, model=model, max_tilt=3.1, max_episode_steps=1000)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(30):  # random rotor speeds: tumbling attitudes, large rates
        obs = env.step(rng.uniform(-1, 1, (50, 4)).astype(np.float32))[0]
    q = env.engine.q
    ok = np.isfinite(q).all(axis=1)
    assert ok.sum() > 40
    r = fr.kinematics.rotation_matrix(q[ok, 3:6], env.engine.sequence).reshape(-1, 9)
    omega = np.einsum("bij,bj->bi", fr.kinematics.w_matrix(q[ok, 3:6], env.engine.sequence), q[ok, 9:12])
    assert np.abs(r[:, 8]).min() < 0.9  # tilted well away from level
    np.testing.assert_allclose(obs[ok, 6:15], r, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(obs[ok, 15:18], np.clip(omega, -100, 100), rtol=1e-6, atol=1e-6)


def test_a_stopped_trajectory_terminates_with_a_finite_observation():
    # "ne" stops at the Euler singularity: push env 1 through pitch = 90 deg in one step.
    env = envs.HoverVectorEnv(3, model="ne", max_tilt=3.1)
    env.reset(seed=0)
    q0 = np.zeros((3, 12))
    q0[:, 2] = 2.0
    q0[1, 4], q0[1, 10] = np.pi / 2 - 1e-3, 5.0
    env.engine.stepper.reset(np.array([False, True, False]), q0)
    obs, reward, terminated, truncated, _ = env.step(np.zeros((3, 4), dtype=np.float32))
    assert env.engine.stepper.status[1] == fr.Stepper.SINGULAR
    assert np.isfinite(obs).all() and np.isfinite(reward).all()
    np.testing.assert_array_equal(terminated, [False, True, False])
    obs, reward, terminated, _, _ = env.step(np.zeros((3, 4), dtype=np.float32))  # autoreset
    assert reward[1] == 0 and not terminated[1] and env.engine.stepper.status[1] == fr.Stepper.OK


def test_an_autoreset_redraws_only_the_reset_vehicles():
    env = envs.HoverVectorEnv(8, randomize={"mass": 0.2, "k_thrust": 0.2}, max_episode_steps=1000)
    env.reset(seed=3)
    e = env.engine
    a = np.zeros((8, 4), dtype=np.float32)
    a[2] = -1.0  # env 2 falls and is reset; the others hover
    for _ in range(300):
        mass, hover, pinv = e.fleet.mass.copy(), e.hover.copy(), e.alloc_pinv.copy()
        _, _, terminated, _, _ = env.step(a)
        if terminated[2]:
            break
    assert terminated[2]
    env.step(a)  # the autoreset of env 2
    keep = np.arange(8) != 2
    np.testing.assert_array_equal(e.fleet.mass[keep], mass[keep])
    np.testing.assert_array_equal(e.hover[keep], hover[keep])
    np.testing.assert_array_equal(e.alloc_pinv[keep], pinv[keep])
    assert e.fleet.mass[2] != mass[2]
    # The derived rows are those of the redrawn vehicle.
    k0 = fr.Vehicle.preset("paper").k_thrust
    np.testing.assert_allclose(e.hover**2 * 4 * e.fleet.k_thrust, e.fleet.mass * 9.81)
    alloc = e.a0.copy()
    alloc[:3] *= e.fleet.k_thrust[2] / k0
    np.testing.assert_allclose(e.alloc_pinv[2], np.linalg.pinv(alloc), rtol=1e-12)


# -- the Rust env kernel against an independent NumPy evaluation of the module docs ----------

_HELIX = (1.5, 0.5, 2.0, 0.1)


def _reference(task, t, phase):
    if task == "hover":
        return np.tile([0.0, 0.0, 2.0], (t.size, 1)), np.zeros((t.size, 3))
    r, w, h, c = _HELIX
    ang = w * t + phase
    p = np.stack([r * np.cos(ang), r * np.sin(ang), h + c * t], axis=1)
    v = np.stack([-r * w * np.sin(ang), r * w * np.cos(ang), np.full_like(t, c)], axis=1)
    return p, v


class _Vehicles:
    """Each environment's vehicle-derived values from its fleet row (independently of the
    engine: the vehicle rebuilt with the row's fields, its own allocation matrix)."""

    def __init__(self, engine):
        f, base = engine.fleet, engine.base
        self.fleet = f  # a new object whenever a reset redraws vehicles
        self.mass, self.gravity = f.mass.copy(), f.gravity.copy()
        self.k_thrust, self.k_drag = f.k_thrust.copy(), f.k_drag.copy()
        self.inertia = np.array(f.inertia, dtype=float)
        n = base.n_rotors
        self.hover = np.sqrt(self.mass * self.gravity / (n * self.k_thrust))
        self.pinv = np.stack(
            [
                np.linalg.pinv(base.replace(k_thrust=float(k), k_drag=float(d)).allocation_matrix)
                for k, d in zip(self.k_thrust, self.k_drag)
            ]
        )


def _documented_speeds(mode, vehicles, a, omega):
    """The module docs' rotor speeds of the actions ``a`` at the body rates ``omega``."""
    a = np.clip(a.astype(float), -1, 1)
    if mode == "rotor_speeds":
        return vehicles.hover[:, None] * (1 + 0.5 * a)
    j = vehicles.inertia
    moment = np.einsum("bij,bj->bi", j, 15 * (4 * a[:, 1:4] - omega))
    moment += np.cross(omega, np.einsum("bij,bj->bi", j, omega))
    wrench = np.concatenate([(vehicles.mass * vehicles.gravity * (1 + a[:, 0]))[:, None], moment], axis=1)
    squared = np.einsum("bij,bj->bi", vehicles.pinv, wrench)
    return np.sqrt(np.clip(squared, 0, (2 * vehicles.hover[:, None]) ** 2))


def _documented_state(stepper, sequence):
    """``p, v, R, omega`` of the stepper's ``q`` (R(eta), W(eta) eta_dot), a stopped row read
    at rest at the origin, level; and which rows stopped."""
    q = stepper.q
    stopped = ~np.isfinite(q).all(axis=1)
    q = np.where(stopped[:, None], 0.0, q)
    r = fr.kinematics.rotation_matrix(q[:, 3:6], sequence).reshape(-1, 9)
    omega = np.einsum("bij,bj->bi", fr.kinematics.w_matrix(q[:, 3:6], sequence), q[:, 9:12])
    return q[:, 0:3], q[:, 6:9], r, omega, stopped


KERNEL_CASES = [
    ("hover", "rotor_speeds", "ne-quat", None, {}),
    ("track", "ctbr", "ne-quat", None, {"mass": 0.2, "inertia": 0.2, "k_thrust": 0.1, "k_drag": 0.2}),
    ("hover", "ctbr", "el", None, {}),
    ("track", "rotor_speeds", "ne", None, {"mass": 0.2}),
    ("hover", "rotor_speeds", "ne-quat", "crazyflie", {"motor_time_constant": 0.3, "k_thrust": 0.1}),
    ("track", "ctbr", "ne-quat", "crazyflie", {"inertia": 0.1}),
]


@pytest.mark.parametrize(("task", "mode", "model", "preset", "randomize"), KERNEL_CASES)
def test_the_kernel_is_the_documented_step_over_many_steps_ends_and_autoresets(task, mode, model, preset, randomize):
    cls = envs.HoverVectorEnv if task == "hover" else envs.TrackVectorEnv
    kw = {"vehicle": fr.Vehicle.preset(preset), "dt": 0.004, "control_every": 2} if preset else {}
    b, limit = 40, 100
    env = cls(b, action_mode=mode, model=model, max_episode_steps=limit, randomize=randomize, **kw)
    e = env.engine
    env.reset(seed=11)
    step_time = e.control_every * e.sim.dt
    rng = np.random.default_rng(5)
    steps = np.zeros(b, dtype=np.int64)
    ending = np.zeros(b, dtype=bool)
    seen = dict.fromkeys(("terminated", "truncated", "reset", "tilt", "box", "ground"), 0)
    after = _Vehicles(e)
    for _ in range(170):
        before = after if after.fleet is e.fleet else _Vehicles(e)
        omega_before = _documented_state(e.stepper, e.sequence)[3]
        # Rows 0-9 random, 10-19 rolling (ctbr) or random, 20-29 falling, 30-39 gentle (they
        # reach the time limit): every kind of end within the test's steps.
        a = rng.uniform(-1.6, 1.6, env.action_space.shape)
        a[20:] *= 0.05
        if mode == "ctbr":
            a[10:20, 1] = 1.5
            a[20:30, 0] -= 1.0  # no thrust, level
        else:
            a[20:30] -= 1.0  # a quarter of the weight
        a = a.astype(rng.choice([np.float32, np.float64]))
        obs, reward, terminated, truncated, _ = env.step(a)
        # The action mapping, from the state before the step and the vehicles before any reset.
        # (Squared: a speed near 0 is the root of a sum that cancels.)
        speeds_doc = _documented_speeds(mode, before, a, omega_before)
        np.testing.assert_allclose(e._speeds**2, speeds_doc**2, rtol=1e-12, atol=1e-12 * before.hover.max() ** 2)
        steps = np.where(ending, 0, steps + 1)
        np.testing.assert_array_equal(e.steps, steps)
        after = before if before.fleet is e.fleet else _Vehicles(e)
        p, v, r, omega, stopped = _documented_state(e.stepper, e.sequence)
        p_ref, v_ref = _reference(task, steps * step_time, e.phase)
        e_p, e_v = p - p_ref, v - v_ref
        last = np.where(ending[:, None], 0.0, np.clip(a.astype(float), -1, 1))
        parts = [e_p, e_v, r, omega, last]
        if e.motor:
            parts.append(np.nan_to_num(e.stepper.rotor_speeds / after.hover[:, None] - 1))
        obs_doc = np.clip(np.concatenate(parts, axis=1), -100, 100).astype(np.float32)
        np.testing.assert_allclose(obs, obs_doc, rtol=1e-6, atol=1e-6)
        cost = (
            np.linalg.norm(e_p, axis=1)
            + 0.1 * np.linalg.norm(e_v, axis=1)
            + 0.05 * np.linalg.norm(omega, axis=1)
            + 0.01 * np.sum(last**2, axis=1)
        )
        ground, box, tilt = p[:, 2] < 0, np.abs(e_p).max(axis=1) > 3.0, r[:, 8] < np.cos(1.2)
        terminated_doc = (stopped | ground | box | tilt) & ~ending
        np.testing.assert_allclose(reward, np.where(ending, 0.0, np.exp(-cost)), rtol=1e-12, atol=0)
        np.testing.assert_array_equal(terminated, terminated_doc)
        np.testing.assert_array_equal(truncated, (steps >= limit) & ~terminated_doc & ~ending)
        assert obs.dtype == np.float32 and reward.dtype == np.float64 and terminated.dtype == np.bool_
        live = ~ending
        seen["terminated"] += int(terminated.sum())
        seen["truncated"] += int(truncated.sum())
        seen["reset"] += int(ending.sum())
        seen["tilt"] += int((tilt & live).sum())
        seen["box"] += int((box & live).sum())
        seen["ground"] += int((ground & live).sum())
        ending = terminated | truncated
    # The steps covered ends of each kind that random actions reach and autoresets.
    assert seen["terminated"] > 0 and seen["truncated"] > 0 and seen["reset"] > 0, seen
    assert seen["tilt"] > 0 and seen["box"] + seen["ground"] > 0, seen


def test_the_kernel_refuses_bad_input_naming_the_argument():
    env = envs.TrackVectorEnv(3, action_mode="ctbr", vehicle=CRAZYFLIE, dt=0.002)
    env.reset(seed=0)
    e, k = env.engine, env.engine.kernel
    assert (k.action_size, k.obs_size, k.n_rotors) == (4, 26, 4)
    good = {
        "actions": np.zeros((3, 4), np.float32),
        "frame": e.frame,
        "hover": e.hover,
        "weight": e.weight,
        "inertia": e.inertia,
        "alloc_pinv": e.alloc_pinv,
        "applied": np.zeros((3, 4)),
        "speeds": np.zeros((3, 4)),
    }
    k.actions(*good.values())
    bad_actions = np.zeros((3, 4))
    bad_actions[2, 1] = np.inf
    for name, value in [
        ("actions", np.zeros((2, 4), np.float32)),
        ("actions", np.zeros((3, 4), np.int64)),
        ("actions", bad_actions),
        ("frame", e.frame[:, :12]),
        ("frame", e.frame.astype(np.float32)),
        ("hover", e.hover[:, None]),
        ("weight", e.weight[:2]),
        ("inertia", e.inertia.reshape(3, 9)),
        ("alloc_pinv", e.alloc_pinv[:, :3]),
        ("applied", np.zeros((3, 4))[:, ::-1]),
        ("speeds", np.zeros((3, 4), np.float32)),
        ("speeds", "fast"),
    ]:
        args = dict(good, **{name: value})
        with pytest.raises(ValueError, match=name):
            k.actions(*args.values())
    with pytest.raises(ValueError, match=r"actions.*inf at row 2, column 1"):
        k.actions(*dict(good, actions=bad_actions).values())
    read_only = np.zeros((3, 4))
    read_only.flags.writeable = False
    with pytest.raises(ValueError, match="applied"):
        k.actions(*dict(good, applied=read_only).values())
    outputs = {
        "obs": np.zeros((3, 26), np.float32),
        "reward": np.zeros(3),
        "terminated": np.zeros(3, bool),
        "truncated": np.zeros(3, bool),
    }
    inputs = {
        "frame": e.frame,
        "hover": e.hover,
        "rotor_speeds": e.rotor_speeds,
        "last_action": e.last_action,
        "steps": e.steps,
        "phase": e.phase,
        "resetting": None,
    }
    k.evaluate(*inputs.values(), *outputs.values())
    for name, value in [
        ("rotor_speeds", None),
        ("last_action", e.last_action[:, :3]),
        ("steps", e.steps.astype(np.int32)),
        ("phase", None),
        ("resetting", np.zeros(3)),
        ("obs", np.zeros((3, 26))),
        ("obs", np.zeros((3, 22), np.float32)),
        ("reward", np.zeros(4)),
        ("terminated", np.zeros(3, np.uint8)),
    ]:
        ins = dict(inputs, **{name: value}) if name in inputs else inputs
        outs = dict(outputs, **{name: value}) if name in outputs else outputs
        with pytest.raises(ValueError, match=name):
            k.evaluate(*ins.values(), *outs.values())
    # The environments' own argument checks reach the kernel's.
    with pytest.raises(ValueError, match="max_tilt"):
        envs.HoverVectorEnv(2, max_tilt=4.0)
    with pytest.raises(ValueError, match="actions"):
        env.step([["a", "b", "c", "d"]] * 3)
    with pytest.raises(ValueError, match="actions"):
        env.step(np.full((3, 4), np.nan))
