"""fastrotor.Stepper: bit-identical to the rollout of its kernel under the same held inputs
(reference: every model, B in {1, 5, 64}; the fast lanes: every model, B in {1, 5, 64, 300}; with first-order motors, drag and wind: every model, three schemes, B in
{1, 7, 64}, q and motor speeds), out= variants, resets, statuses, threads and bad input."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import fastrotor as fr

PAPER = fr.Vehicle.preset("paper")
HOVER = PAPER.hover_speed


def _q0(batch: int) -> np.ndarray:
    rng = np.random.default_rng(batch)
    q0 = rng.normal(scale=0.2, size=(batch, 12))
    q0[:, 4] = np.clip(q0[:, 4], -1.0, 1.0)
    return q0


def _speeds(call: int, batch: int) -> np.ndarray:
    rng = np.random.default_rng([call, batch])
    return HOVER + rng.uniform(-5.0, 5.0, size=(batch, 4))


@pytest.mark.parametrize("model", fr.ALL_MODELS)
@pytest.mark.parametrize("batch", [1, 5, 64])
def test_stepper_equals_the_reference_rollout_bit_for_bit(model, batch):
    _bit_identical(fr.Simulator(PAPER, model=model, scheme="ode3", dt=0.01, kernel="reference"), batch)


@pytest.mark.parametrize("model", fr.ALL_MODELS)
@pytest.mark.parametrize("batch", [1, 5, 64, 300])
@pytest.mark.parametrize("scheme", ["ode3", "ode4"])
def test_lane_stepper_equals_the_default_rollout_bit_for_bit(model, batch, scheme):
    sim = fr.Simulator(PAPER, model=model, scheme=scheme, dt=0.01)
    if sim.kernel == "reference":
        pytest.skip("this CPU has no fast kernel")
    assert sim.stepper(_q0(batch)).kernel in ("avx2", "avx512")
    _bit_identical(sim, batch)


def _bit_identical(sim: fr.Simulator, batch: int) -> None:
    calls = [3, 1, 2, 4]
    u = np.concatenate([np.repeat(_speeds(c, batch)[:, None, :], n, axis=1) for c, n in enumerate(calls)], axis=1)
    expected = sim.rollout(_q0(batch), u)
    stepper = sim.stepper(_q0(batch))
    assert isinstance(stepper, fr.Stepper) and stepper.batch == batch
    np.testing.assert_array_equal(stepper.q, _q0(batch))
    out = np.empty((batch, 12))
    k = 0
    for c, n in enumerate(calls):
        stepper.step(_speeds(c, batch), n, out=out)
        k += n
        np.testing.assert_array_equal(out, expected[:, k])
        np.testing.assert_array_equal(stepper.q, expected[:, k])
    np.testing.assert_allclose(stepper.time, k * 0.01, rtol=0, atol=1e-15)
    assert (stepper.status == fr.Stepper.OK).all() and (stepper.stopped_at == -1).all()


def test_stepper_with_a_vehicle_batch_equals_the_rollout_with_it():
    vehicles = fr.VehicleBatch.around(PAPER, 6, mass=np.linspace(1.1, 1.3, 6))
    sim = fr.Simulator(PAPER, model="ne-quat", kernel="reference")
    u = np.repeat(_speeds(0, 6)[:, None, :], 5, axis=1)
    expected = sim.rollout(_q0(6), u, vehicles=vehicles)
    stepper = sim.stepper(_q0(6), vehicles=vehicles)
    stepper.step(_speeds(0, 6), 5)
    np.testing.assert_array_equal(stepper.q, expected[:, -1])


def test_read_into_buffers_and_reset_a_mask():
    sim = fr.Simulator(PAPER, model="rel")
    stepper = sim.stepper(np.zeros(12))
    assert stepper.batch == 1
    stepper = sim.stepper(np.zeros((3, 12)))
    u = np.full((3, 4), HOVER)
    u[1] += 10.0
    stepper.step(u, 20)
    q, t = np.empty((3, 12)), np.empty(3)
    assert stepper.read_q(q) is q and stepper.read_time(t) is t
    assert q[1, 2] > 0.0 and abs(q[0, 2]) < 1e-9
    stepper.reset(np.array([False, True, False]), np.zeros(12))
    np.testing.assert_array_equal(stepper.q[1], 0.0)
    np.testing.assert_array_equal(stepper.time, [0.2, 0.0, 0.2])
    np.testing.assert_array_equal(stepper.q[0], q[0])


def test_a_trajectory_stops_at_the_singularity_except_with_ne_quat():
    q0 = np.zeros((2, 12))
    q0[1, 4], q0[1, 10] = 1.5, 3.0
    u = np.full((2, 4), HOVER)
    ne = fr.Simulator(PAPER, model="ne").stepper(q0)
    for _ in range(10):
        ne.step(u)
    assert ne.status.tolist() == [fr.Stepper.OK, fr.Stepper.SINGULAR]
    assert 0 < ne.stopped_at[1] < 10 and ne.stopped_at[0] == -1
    assert np.isnan(ne.q[1]).all() and np.isfinite(ne.q[0]).all()
    ne.reset(np.array([False, True]), np.zeros(12))
    assert (ne.status == fr.Stepper.OK).all()
    quat = fr.Simulator(PAPER, model="ne-quat").stepper(q0)
    quat.step(u, 10)
    assert (quat.status == fr.Stepper.OK).all()
    assert quat.q[1, 4] > np.pi / 2


def test_two_threads_stepping_one_stepper_serialize():
    """Each call runs whole under the stepper's lock: with the same held input, 2 x 200 calls
    from two threads give exactly the state of 400 calls from one."""
    sim = fr.Simulator(PAPER, model="ne", kernel="reference")
    q0 = _q0(64)
    u = _speeds(0, 64)
    shared = sim.stepper(q0)

    def work() -> None:
        for _ in range(200):
            shared.step(u)

    with ThreadPoolExecutor(2) as pool:
        for running in [pool.submit(work) for _ in range(2)]:
            running.result()  # (re-raises a thread's error)
    alone = sim.stepper(q0)
    alone.step(u, 400)
    np.testing.assert_array_equal(shared.q, alone.q)
    np.testing.assert_array_equal(shared.time, alone.time)
    np.testing.assert_array_equal(shared.status, alone.status)


def test_bad_input_names_the_argument():
    sim = fr.Simulator(PAPER)
    stepper = sim.stepper(np.zeros((2, 12)))
    with pytest.raises(ValueError, match=r"u.*\(2, 4\)"):
        stepper.step(np.full((2, 3), HOVER))
    with pytest.raises(ValueError, match=r"u\[1, 2\]"):
        stepper.step(np.array([[HOVER] * 4, [HOVER, HOVER, -1.0, HOVER]]))
    with pytest.raises(ValueError, match=r"u\[0, 0\]"):
        stepper.step([[np.nan] * 4, [HOVER] * 4])
    with pytest.raises(TypeError, match="steps"):
        stepper.step(np.full((2, 4), HOVER), 1.5)
    with pytest.raises((ValueError, TypeError), match="steps"):
        stepper.step(np.full((2, 4), HOVER), -1)
    # The same with u a list (the converting path; found by tests/test_fuzz_api.py, session 14:
    # the core's OverflowError escaped it).
    with pytest.raises(ValueError, match="steps must be an int >= 0, got -1"):
        stepper.step([[HOVER] * 4] * 2, -1)
    with pytest.raises(ValueError, match="out"):
        stepper.step(np.full((2, 4), HOVER), out=np.empty((3, 12)))
    with pytest.raises(ValueError, match="out"):
        stepper.read_q(np.empty((2, 12), dtype=np.float32))
    with pytest.raises(ValueError, match="mask"):
        stepper.reset(np.array([True]), np.zeros(12))
    with pytest.raises(TypeError, match="mask"):
        stepper.reset([1, 0], np.zeros(12))
    with pytest.raises(ValueError, match=r"q0"):
        stepper.reset(np.array([True, False]), np.full(12, np.inf))
    with pytest.raises(ValueError, match="q0"):
        sim.stepper(np.zeros((2, 11)))
    with pytest.raises(ValueError, match="rotor_speeds0"):
        sim.stepper(np.zeros(12), rotor_speeds0=np.full(4, HOVER))
    with pytest.raises(ValueError, match="vehicles"):
        sim.stepper(np.zeros((2, 12)), vehicles=[PAPER])
    # A failed call leaves the state as it was.
    np.testing.assert_array_equal(stepper.q, 0.0)


def test_reset_with_vehicles_replaces_the_masked_ones():
    sim = fr.Simulator(PAPER, model="ne-quat")
    heavy = fr.VehicleBatch.around(PAPER, 3, mass=[1.2, 1.5, 1.2])
    a = sim.stepper(np.zeros((3, 12)))
    a.step(np.full((3, 4), HOVER), 5)
    a.reset(np.array([False, True, False]), np.zeros(12), vehicles=heavy)
    b = sim.stepper(np.zeros((3, 12)), vehicles=heavy)
    a.step(np.full((3, 4), HOVER), 5)
    b.step(np.full((3, 4), HOVER), 5)
    np.testing.assert_array_equal(a.q[1], b.q[1])
    assert a.q[1, 2] < -1e-3  # the heavier one sinks


def _motor_vehicle(preset: str = "paper") -> fr.Vehicle:
    """``preset`` with first-order motors (bounded above) and every kind of drag."""
    import dataclasses

    veh = fr.Vehicle.preset(preset)
    return dataclasses.replace(
        veh,
        motor=fr.Motor(time_constant=0.03, speed_min=0.0, speed_max=1.01 * veh.hover_speed),
        drag=fr.Drag(linear=(0.25, 0.25, 0.3), parasitic=(0.01, 0.012, 0.02), rotor=(1e-4, 2e-5)),
    )


MOTOR = _motor_vehicle()


@pytest.mark.parametrize("model", fr.ALL_MODELS)
@pytest.mark.parametrize("scheme", ["ode1", "ode3", "ode5"])
@pytest.mark.parametrize("batch", [1, 7, 64])
@pytest.mark.parametrize("kernel", ["auto", "reference"])
def test_stepper_with_motors_drag_and_wind_equals_the_rollout_bit_for_bit(model, scheme, batch, kernel):
    sim = fr.Simulator(MOTOR, model=model, scheme=scheme, dt=0.01, kernel=kernel)
    rng = np.random.default_rng(batch)
    q0 = _q0(batch)
    u0 = rng.uniform(0.9, 1.0, (batch, 4)) * HOVER
    wind = rng.uniform(-2.0, 2.0, (batch, 3))
    calls = [2, 1, 4, 3]
    rows = [_speeds(c, batch) for c in range(len(calls))]
    u = np.concatenate([np.repeat(r[:, None, :], n, axis=1) for r, n in zip(rows, calls)], axis=1)
    # The rollout's wind held per step at the stepper's constant.
    held = np.repeat(wind[:, None, :], u.shape[1], axis=1)
    want_q, want_u = sim.rollout(q0, u, rotor_speeds0=u0, wind=held, return_rotor_speeds=True)
    st = sim.stepper(q0, rotor_speeds0=u0, wind=wind)
    assert st.has_motor
    np.testing.assert_array_equal(st.rotor_speeds, u0)
    k = 0
    for r, n in zip(rows, calls):
        st.step(r, n)
        k += n
        assert np.array_equal(st.q, want_q[:, k]), (model, scheme, batch, k)
        assert np.array_equal(st.rotor_speeds, want_u[:, k]), (model, scheme, batch, k)


@pytest.mark.parametrize("model", ["ne", "ne-quat"])
def test_the_default_rotor_speeds0_is_the_first_command_clamped(model):
    sim = fr.Simulator(MOTOR, model=model, dt=0.01)
    q0 = _q0(3)
    row = _speeds(0, 3)
    row[0, 0] = 2.0 * HOVER  # above speed_max: clamped
    want_q, want_u = sim.rollout(q0, np.repeat(row[:, None], 6, axis=1), return_rotor_speeds=True)
    st = sim.stepper(q0)
    assert np.isnan(st.rotor_speeds).all()  # the first command sets them
    st.step(row, 6)
    np.testing.assert_array_equal(st.q, want_q[:, -1])
    np.testing.assert_array_equal(st.rotor_speeds, want_u[:, -1])
    # A reset without rotor_speeds0 takes the next command again; with them, those.
    st.reset(np.array([True, False, False]), q0)
    assert np.isnan(st.rotor_speeds[0]).all() and not np.isnan(st.rotor_speeds[1:]).any()
    st.reset(np.array([False, True, False]), q0, rotor_speeds0=np.full(4, 0.95 * HOVER))
    np.testing.assert_array_equal(st.rotor_speeds[1], np.full(4, 0.95 * HOVER))


def test_domain_randomized_motor_time_constants_fly_per_trajectory():
    sim = fr.Simulator(MOTOR, model="ne", dt=0.01)
    tau = np.array([0.02, 0.05, 0.1])
    fleet = fr.VehicleBatch.around(MOTOR, 3, motor_time_constant=tau)
    st = sim.stepper(np.zeros((3, 12)), rotor_speeds0=np.full((3, 4), 0.9 * HOVER), vehicles=fleet)
    st.step(np.full((3, 4), HOVER), 3)
    u = st.rotor_speeds[:, 0]
    assert u[0] > u[1] > u[2] > 0.9 * HOVER  # the faster motor is nearer the command
    want = sim.rollout(
        np.zeros((3, 12)),
        np.full((3, 3, 4), HOVER),
        rotor_speeds0=np.full((3, 4), 0.9 * HOVER),
        vehicles=fleet,
        return_rotor_speeds=True,
    )[1]
    np.testing.assert_array_equal(st.rotor_speeds, want[:, -1])
    # Reset with new time constants (domain randomization per episode).
    st.reset(
        np.array([True, False, False]),
        np.zeros(12),
        rotor_speeds0=np.full(4, 0.9 * HOVER),
        vehicles=fr.VehicleBatch.around(MOTOR, 3, motor_time_constant=np.array([0.1, 0.05, 0.1])),
    )
    st.step(np.full((3, 4), HOVER), 3)
    np.testing.assert_array_equal(st.rotor_speeds[0], want[2, -1])


def test_bad_motor_input_is_refused_naming_the_argument():
    sim = fr.Simulator(MOTOR, model="ne", dt=0.01)
    with pytest.raises(ValueError, match=r"rotor_speeds0.*\(2, 4\)"):
        sim.stepper(np.zeros((2, 12)), rotor_speeds0=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"rotor_speeds0\[1, 2\]"):
        bad = np.full((2, 4), 400.0)
        bad[1, 2] = -1.0
        sim.stepper(np.zeros((2, 12)), rotor_speeds0=bad)
    with pytest.raises(ValueError, match=r"rotor_speeds0.*ideal"):
        fr.Simulator(PAPER).stepper(np.zeros((2, 12)), rotor_speeds0=np.full((2, 4), 400.0))
    with pytest.raises(ValueError, match=r"wind"):
        sim.stepper(np.zeros((2, 12)), wind=np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"wind\[0, 1\]"):
        sim.stepper(np.zeros((2, 12)), wind=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match=r"vehicles\[1\]\.motor\.time_constant"):
        sim.stepper(np.zeros((2, 12)), vehicles=[MOTOR, PAPER])
    st = sim.stepper(np.zeros((2, 12)))
    with pytest.raises(ValueError, match=r"rotor_speeds0"):
        st.reset(np.array([True, True]), np.zeros(12), rotor_speeds0=np.zeros(3))
    with pytest.raises(ValueError, match=r"vehicles\[0\]\.motor\.time_constant"):
        st.reset(np.array([True, False]), np.zeros(12), vehicles=[PAPER, PAPER])
    with pytest.raises(ValueError, match=r"rotor_speeds"):
        _ = fr.Simulator(PAPER).stepper(np.zeros((2, 12))).rotor_speeds


def _frame_from_q(q: np.ndarray, sequence: str) -> np.ndarray:
    """The frame rows (B, 18) from canonical q through fastrotor.kinematics."""
    eta, eta_dot = q[:, 3:6], q[:, 9:12]
    r = fr.kinematics.rotation_matrix(eta, sequence)
    omega = np.einsum("bij,bj->bi", fr.kinematics.w_matrix(eta, sequence), eta_dot)
    return np.concatenate([q[:, :3], q[:, 6:9], r.reshape(-1, 9), omega], axis=1)


@pytest.mark.parametrize("model", fr.ALL_MODELS)
@pytest.mark.parametrize("sequence", ["zyx", "xyz", "zxz", "yxy"])
@pytest.mark.parametrize("kernel", ["auto", "reference"])
@pytest.mark.parametrize("batch", [1, 9])
def test_frame_equals_the_kinematics_of_q(model, sequence, kernel, batch):
    sim = fr.Simulator(PAPER, model=model, sequence=sequence, scheme="ode3", dt=0.01, kernel=kernel)
    q0 = _q0(batch)
    if sequence in ("zxz", "yxy"):
        q0[:, 4] += 1.2  # away from the proper sequences' singularity at eta2 = 0
    st = sim.stepper(q0)
    out = np.full((batch, 18), -7.0)
    for c in range(3):
        assert st.frame(out) is out
        f = st.frame()
        np.testing.assert_array_equal(f, out)
        assert f.shape == (batch, 18) and f.dtype == np.float64
        want = _frame_from_q(st.q, sequence)
        np.testing.assert_allclose(f, want, rtol=1e-12, atol=1e-12)
        r = f[:, 6:15].reshape(-1, 3, 3)
        np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.broadcast_to(np.eye(3), r.shape), atol=1e-14)
        st.step(_speeds(c, batch), 5)


def test_ne_quat_frame_through_pitch_90_deg():
    """Pitching up through eta2 = pi/2 (zyx): the frame stays finite and orthonormal at every
    step, equals the kinematics of q wherever W is well conditioned, and its body rates are
    continuous (read from the quaternion state, never through W^-1)."""
    for kernel in ("auto", "reference"):
        q0 = np.zeros((2, 12))
        q0[:, 4], q0[:, 10] = 1.4, 1.0
        q0[1, 9] = 0.3
        st = fr.Simulator(PAPER, model="ne-quat", dt=0.01, kernel=kernel).stepper(q0)
        u = np.full((2, 4), HOVER)
        previous = st.frame()
        crossed = False
        for _ in range(60):
            st.step(u)
            f, q = st.frame(), st.q
            assert np.isfinite(f).all()
            r = f[:, 6:15].reshape(-1, 3, 3)
            np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.broadcast_to(np.eye(3), r.shape), atol=1e-14)
            np.testing.assert_allclose(r, fr.kinematics.rotation_matrix(q[:, 3:6], "zyx"), atol=1e-12)
            np.testing.assert_array_equal(f[:, :3], q[:, :3])
            np.testing.assert_allclose(f[:, 3:6], q[:, 6:9], rtol=1e-13, atol=1e-13)
            # Body rates: smooth through the singularity (a step of 0.01 s changes them little).
            assert np.abs(f[:, 15:] - previous[:, 15:]).max() < 0.05
            if np.abs(np.cos(q[:, 4])).min() > 1e-2:
                np.testing.assert_allclose(f, _frame_from_q(q, "zyx"), rtol=1e-9, atol=1e-9)
            # The pure pitch-up (row 0) continues eta2 past pi/2; row 1 (with a roll rate)
            # passes beside the singularity, where its angles swing fast: its frame stays smooth.
            crossed |= bool(q[0, 4] > np.pi / 2 + 0.2)
            previous = f
        assert crossed and (st.status == fr.Stepper.OK).all()


def test_frame_rows_of_stopped_trajectories_are_nan_and_out_is_checked():
    q0 = np.zeros((2, 12))
    q0[1, 4], q0[1, 10] = 1.5, 3.0
    st = fr.Simulator(PAPER, model="ne").stepper(q0)
    st.step(np.full((2, 4), HOVER), 10)
    f = st.frame()
    assert np.isnan(f[1]).all() and np.isfinite(f[0]).all()
    with pytest.raises(ValueError, match=r"out.*\(2, 18\)"):
        st.frame(np.empty((2, 12)))
    with pytest.raises(ValueError, match="out"):
        st.frame(np.empty((2, 18), dtype=np.float32))
    with pytest.raises(ValueError, match="out"):
        st.frame(np.empty((18, 2)).T)
    with pytest.raises(TypeError, match="out"):
        st.frame([[0.0] * 18] * 2)
    ro = np.empty((2, 18))
    ro.flags.writeable = False
    with pytest.raises(ValueError, match="out"):
        st.frame(ro)


@pytest.mark.parametrize("model", fr.ALL_MODELS)
@pytest.mark.parametrize("kernel", ["auto", "reference"])
def test_frame_with_motors_drag_wind_and_a_vehicle_batch(model, kernel):
    sim = fr.Simulator(MOTOR, model=model, dt=0.01, kernel=kernel)
    vehicles = fr.VehicleBatch.around(MOTOR, 7, mass=np.linspace(0.8, 1.2, 7) * MOTOR.mass)
    st = sim.stepper(_q0(7), vehicles=vehicles, wind=np.array([1.0, -0.5, 0.2]))
    for c in range(3):
        st.step(_speeds(c, 7), 4)
        np.testing.assert_allclose(st.frame(), _frame_from_q(st.q, "zyx"), rtol=1e-12, atol=1e-12)


def _tumble(batch: int) -> np.ndarray:
    """Pitching up through eta2 = pi/2 with roll and yaw rates (ne-quat's continued angles)."""
    q0 = _q0(batch)
    q0[:, 4] = 1.3 + 0.02 * np.arange(batch)
    q0[:, 10] = 1.5
    q0[::3, 9] = q0[::3, 11] = 0.0  # pure pitch-ups
    return q0


@pytest.mark.parametrize("kernel", ["auto", "reference"])
@pytest.mark.parametrize("every", [1, 2, 5, 10])
def test_ne_quat_q_read_every_k_steps_equals_the_rollout_bit_for_bit(kernel, every):
    """ne-quat converts to Euler angles only when q is read, continuing the angles from the
    last read. The documented guarantee: a read equals the rollout's sample (continued at every
    step) bit for bit as long as, at this read and every earlier one, the rollout's angles moved
    by less than pi / sqrt(2) rad (Euclidean) since the previous read (q0 for the first). Here
    pitch-ups through 90 deg, some with roll and yaw rates (whose angles swing by pi within a
    few steps beside the singularity); past a read that breaks the bound the attitude is still
    the rollout's."""
    batch, steps = 9, 60
    sim = fr.Simulator(PAPER, model="ne-quat", scheme="ode3", dt=0.01, kernel=kernel)
    q0 = _tumble(batch)
    u = _speeds(0, batch)
    want = sim.rollout(q0, np.repeat(u[:, None, :], steps, axis=1))
    st = sim.stepper(q0)
    assert st.kernel == ("reference" if kernel == "reference" else sim.kernel)
    on_branch = np.ones(batch, dtype=bool)
    for j in range(steps // every):
        st.step(u, every)
        k = (j + 1) * every
        moved = np.linalg.norm(want[:, k, 3:6] - want[:, k - every, 3:6], axis=1)
        on_branch &= moved < np.pi / np.sqrt(2)
        got = st.q
        np.testing.assert_array_equal(got[on_branch], want[on_branch, k])
        np.testing.assert_allclose(
            fr.kinematics.rotation_matrix(got[:, 3:6]), fr.kinematics.rotation_matrix(want[:, k, 3:6]), atol=1e-9
        )
    # The pure pitch-ups (rows 0, 3, 6) stay on the branch and pass the vertical; read every
    # step or two, every trajectory does.
    assert on_branch[::3].all() and (want[::3, -1, 4] > np.pi / 2 + 0.3).all()
    assert on_branch.all() or every > 2
    assert (np.abs(want[:, :, 4] - np.pi / 2).min(axis=1) < 0.1).all()


@pytest.mark.parametrize("kernel", ["auto", "reference"])
def test_ne_quat_q_read_rarely_is_continued_from_the_last_read(kernel):
    """Spinning about z at 40 rad/s and read every 20 steps (8 rad of yaw between reads), the
    continued yaw is the copy nearest the last read's, not the rollout's (continued at every
    step): they differ by a multiple of 2 pi, the attitude itself (R) is the same, and so is
    everything but the angles; read every step, the stepper is the rollout bit for bit."""
    sim = fr.Simulator(PAPER, model="ne-quat", scheme="ode3", dt=0.01, kernel=kernel)
    q0 = np.zeros((2, 12))
    q0[:, 11] = 40.0
    u = np.full((2, 4), HOVER)
    want = sim.rollout(q0, np.repeat(u[:, None, :], 100, axis=1))
    rare, often = sim.stepper(q0), sim.stepper(q0)
    for j in range(5):
        rare.step(u, 20)
        for _ in range(20):
            often.step(u)
            often.q  # noqa: B018 (a read: a conversion)
        k = 20 * (j + 1)
        np.testing.assert_array_equal(often.q, want[:, k])
        got = rare.q
        turns = (want[:, k, 5] - got[:, 5]) / (2 * np.pi)
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
        np.testing.assert_allclose(np.delete(got, 5, axis=1), np.delete(want[:, k], 5, axis=1), atol=1e-9)
        np.testing.assert_allclose(
            fr.kinematics.rotation_matrix(got[:, 3:6]), fr.kinematics.rotation_matrix(want[:, k, 3:6]), atol=1e-12
        )
    assert (np.round(turns) != 0).all()


@pytest.mark.parametrize("model", fr.ALL_MODELS)
@pytest.mark.parametrize("kernel", ["auto", "reference"])
def test_reset_reads_only_the_masked_rows(model, kernel):
    """A reset of a few rows reads (checks, converts) those alone: NaN in the others is not
    an error, and the other trajectories go on untouched."""
    sim = fr.Simulator(PAPER, model=model, dt=0.01, kernel=kernel)
    st = sim.stepper(_q0(10))
    st.step(_speeds(0, 10), 3)
    before = st.q
    q0 = np.full((10, 12), np.nan)
    q0[[3, 7]] = _q0(10)[[3, 7]] + 0.01
    mask = np.zeros(10, dtype=bool)
    mask[[3, 7]] = True
    st.reset(mask, q0)
    np.testing.assert_array_equal(st.q[mask], q0[mask])
    np.testing.assert_array_equal(st.q[~mask], before[~mask])
    np.testing.assert_allclose(st.time, np.where(mask, 0.0, 0.03), rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match=r"q0\[7, 0\]"):
        q0[7, 0] = np.inf
        st.reset(mask, q0)
    st.reset(mask, np.zeros(12))
    np.testing.assert_array_equal(st.q[mask], 0.0)
    with pytest.raises(ValueError, match="q0"):
        st.reset(mask, np.zeros((2, 12)))
