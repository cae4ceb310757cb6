"""Rollouts (docs/design.md section 4, issue 2): batch equals single, thread-count independence,
hover, recording options, step bookkeeping, held vs sinusoidal inputs, integration errors."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import fastrotor as fr

J_FULL = np.array([[0.0131, 0.0012, -0.0008], [0.0012, 0.0150, 0.0010], [-0.0008, 0.0010, 0.0234]])


def tilted_vehicle():
    return fr.Vehicle.preset("paper").replace(inertia=J_FULL)


def random_q0(rng, batch):
    q0 = np.zeros((batch, 12))
    q0[:, 0:3] = rng.uniform(-1, 1, (batch, 3))
    q0[:, 3:6] = rng.uniform(-0.5, 0.5, (batch, 3))
    q0[:, 6:9] = rng.uniform(-1, 1, (batch, 3))
    q0[:, 9:12] = rng.uniform(-1, 1, (batch, 3))
    return q0


def random_speeds(rng, batch, steps, n=4, hover=476.0):
    return hover + rng.uniform(-30, 30, (batch, steps, n))


SINUSOID = fr.Sinusoid(
    offset=[470.0, 480.0, 475.0, 478.0],
    amplitude=[20.0, 15.0, 10.0, 5.0],
    omega=[3.0, 2.0, 5.0, 1.5],
    phase=[0.0, 1.0, 2.0, 3.0],
)


# -- batch vs single, threads ---------------------------------------------------------------------


@pytest.mark.parametrize("model", fr.MODELS)
@pytest.mark.parametrize("scheme", ["ode3", "ode5"])
def test_batch_equals_single_drone_by_drone(model, scheme):
    rng = np.random.default_rng([1, fr.MODELS.index(model), int(scheme[-1])])
    sim = fr.Simulator(tilted_vehicle(), model=model, scheme=scheme, dt=0.01)
    batch, steps = 6, 150
    q0 = random_q0(rng, batch)
    u_per_drone = random_speeds(rng, batch, steps)
    u_shared = u_per_drone[0]

    out = sim.rollout(q0, u_per_drone)
    assert out.shape == (batch, steps + 1, 12) and out.dtype == np.float64
    for b in range(batch):
        np.testing.assert_array_equal(out[b], sim.rollout(q0[b], u_per_drone[b]))

    out = sim.rollout(q0, u_shared)
    for b in range(batch):
        np.testing.assert_array_equal(out[b], sim.rollout(q0[b], u_shared))

    out = sim.rollout(q0, SINUSOID, steps=steps)
    for b in range(batch):
        np.testing.assert_array_equal(out[b], sim.rollout(q0[b], SINUSOID, steps=steps))
    # Drones differ (the batch is not one trajectory copied).
    assert not np.array_equal(out[0], out[1])


@pytest.mark.parametrize("model", fr.MODELS)
def test_results_do_not_depend_on_thread_count(model):
    rng = np.random.default_rng([2, fr.MODELS.index(model)])
    sim = fr.Simulator(tilted_vehicle(), model=model, scheme="ode4", dt=0.005)
    batch, steps = 17, 200  # odd batch: uneven split over threads
    q0 = random_q0(rng, batch)
    u = random_speeds(rng, batch, steps)
    for inputs, kw in [(u, {}), (SINUSOID, {"steps": steps})]:
        one = sim.rollout(q0, inputs, threads=1, **kw)
        two = sim.rollout(q0, inputs, threads=2, **kw)
        default = sim.rollout(q0, inputs, **kw)
        np.testing.assert_array_equal(one, two)
        np.testing.assert_array_equal(one, default)


def test_inputs_are_not_modified():
    rng = np.random.default_rng(3)
    sim = fr.Simulator(tilted_vehicle())
    q0 = random_q0(rng, 3)
    u = random_speeds(rng, 3, 20)
    q0c, uc = q0.copy(), u.copy()
    sim.rollout(q0, u)
    np.testing.assert_array_equal(q0, q0c)
    np.testing.assert_array_equal(u, uc)


def test_non_contiguous_and_list_inputs():
    rng = np.random.default_rng(4)
    sim = fr.Simulator(tilted_vehicle())
    q0 = random_q0(rng, 4)
    u = random_speeds(rng, 4, 30)
    expected = sim.rollout(q0, u)
    q0_f = np.asfortranarray(q0)
    u_strided = np.repeat(u, 2, axis=1)[:, ::2]
    assert not u_strided.flags.c_contiguous
    np.testing.assert_array_equal(sim.rollout(q0_f, u_strided), expected)
    np.testing.assert_array_equal(sim.rollout(q0[0].tolist(), u[0].tolist()), expected[0])


@pytest.mark.parametrize("kernel", ["auto", "reference"])
def test_time_major_inputs_are_read_in_place(kernel):
    """``U.transpose(1, 0, 2)`` of a C-contiguous (N, B, n) ``U`` gives the same bits as the
    C-contiguous (B, N, n) copy on every path (stored, final, cost, motors), is not copied
    (tracemalloc sees numpy's allocations: a copy would be 2 MB), and names a bad speed by its
    index in the (B, N, n) view."""
    import tracemalloc

    rng = np.random.default_rng(12)
    batch, steps = 37, 1700
    q0 = random_q0(rng, batch)
    u = random_speeds(rng, batch, steps)
    by_step = np.ascontiguousarray(u.transpose(1, 0, 2))
    view = by_step.transpose(1, 0, 2)
    assert not view.flags.c_contiguous and view.base is by_step
    veh = tilted_vehicle()
    cost = fr.QuadraticCost(np.ones(12), np.full(4, 1e-3), np.zeros(12))
    motor = veh.replace(motor=fr.Motor(time_constant=0.03))
    sims = {
        "stored": (fr.Simulator(veh, kernel=kernel), {}),
        "final": (fr.Simulator(veh, record="final", kernel=kernel), {}),
        "cost": (fr.Simulator(veh, kernel=kernel), {"cost": cost}),
        "motors": (fr.Simulator(motor, record="final", kernel=kernel), {}),
    }
    for name, (sim, kw) in sims.items():
        expected = sim.rollout(q0, u, on_error="nan", **kw)
        tracemalloc.start()
        got = sim.rollout(q0, view, on_error="nan", **kw)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        np.testing.assert_array_equal(got, expected, err_msg=name)
        if name != "stored":  # (the stored result itself is 7.5 MB)
            assert peak < u.nbytes / 4, f"{name}: {peak} bytes allocated for a {u.nbytes}-byte input"
    by_step[steps - 3, 30, 2] = -7.0
    with pytest.raises(ValueError, match=r"u\[30, 1697, 2\].*-7"):
        fr.Simulator(veh, kernel=kernel).rollout(q0, view)
    with pytest.raises(ValueError, match=r"u\[30, 1697, 2\].*-7"):
        fr.Simulator(veh, kernel=kernel).rollout(q0, view, cost=cost)


def test_gil_is_released_during_a_rollout():
    """While a rollout runs in a worker thread, this thread keeps running Python. With the GIL
    held for the whole rollout it could not run at all. The workload grows until the rollout
    lasts long enough to tell (whatever the speed of the kernel)."""
    sim = fr.Simulator(fr.Vehicle.preset("paper"), scheme="ode5", dt=0.001, record="final")
    q0 = np.zeros((16, 12))
    for steps in (20_000, 200_000, 2_000_000):
        done = threading.Event()

        def work(steps=steps, done=done):
            sim.rollout(q0, fr.Sinusoid.paper(), steps=steps, threads=1)
            done.set()

        worker = threading.Thread(target=work)
        start = time.perf_counter()
        worker.start()
        ticks = 0
        while not done.is_set():
            ticks += 1
            time.sleep(0.001)
        worker.join()
        elapsed = time.perf_counter() - start
        if elapsed > 0.1:
            break
    assert elapsed > 0.1, "rollout too short for the test to mean anything"
    assert ticks >= 10, (ticks, elapsed)


# -- hover ----------------------------------------------------------------------------------------


def hexa_vehicle():
    return fr.Vehicle(
        mass=2.0,
        inertia=[[0.030, 0.0012, -0.0007], [0.0012, 0.032, 0.0009], [-0.0007, 0.0009, 0.055]],
        rotors=fr.layout("hexa_x", 0.3),
        k_thrust=1.1e-5,
        k_drag=2.0e-7,
        rotor_inertia=4.0e-5,
    )


HOVER_VEHICLES = {
    "paper": lambda: fr.Vehicle.preset("paper"),
    "luukkonen": lambda: fr.Vehicle.preset("luukkonen"),
    "hexa_x": hexa_vehicle,
}


@pytest.mark.parametrize("name", list(HOVER_VEHICLES))
@pytest.mark.parametrize("model", fr.MODELS)
def test_hover_keeps_a_level_vehicle_still(name, model):
    veh = HOVER_VEHICLES[name]()
    sim = fr.Simulator(veh, model=model, scheme="ode3", dt=0.01)
    steps = sim.steps_for(10.0)
    q0 = np.zeros(12)
    q0[0:3] = [1.0, -2.0, 3.0]
    q0[5] = 0.7  # any heading: level means eta1 = eta2 = 0 for zyx
    hover = veh.hover_speed
    assert veh.mass * veh.gravity == pytest.approx(veh.n_rotors * veh.k_thrust * hover**2, rel=1e-14)
    held = sim.rollout(q0, np.full((steps, veh.n_rotors), hover))
    sinus = sim.rollout(q0, fr.Sinusoid(offset=hover), steps=steps)
    for q in (held, sinus):
        assert np.max(np.abs(q - q0)) < 1e-9
    # Not vacuous: 0.1 % more speed climbs, 0.1 % less sinks.
    up = sim.rollout(q0, np.full((steps, veh.n_rotors), 1.001 * hover))
    down = sim.rollout(q0, np.full((steps, veh.n_rotors), 0.999 * hover))
    assert up[-1, 2] - q0[2] > 0.5 and down[-1, 2] - q0[2] < -0.5


def test_paper_preset_hovers_at_476():
    assert fr.Vehicle.preset("paper").hover_speed == pytest.approx(476.0, rel=1e-4)


# -- recording, steps and times -------------------------------------------------------------------


def test_record_every_and_final_are_slices_of_the_full_trajectory():
    """Smoke test of the binding (every model, scheme and kernel: crates/dynamics/tests)."""
    rng = np.random.default_rng(5)
    veh = tilted_vehicle()
    q0 = random_q0(rng, 3)
    steps = 120
    u = random_speeds(rng, 3, steps)
    full = fr.Simulator(veh, model="rel").rollout(q0, u)
    for k in (3, 120):
        sim = fr.Simulator(veh, model="rel", record_every=k)
        np.testing.assert_array_equal(sim.rollout(q0, u), full[:, ::k])
        np.testing.assert_array_equal(sim.rollout(q0[1], u[1]), full[1, ::k])
        np.testing.assert_allclose(sim.times(steps), np.arange(0, steps + 1, k) * 0.01, rtol=0, atol=1e-15)
    final = fr.Simulator(veh, model="rel", record="final")
    out = final.rollout(q0, u)
    assert out.shape == (3, 1, 12)
    np.testing.assert_array_equal(out[:, 0], full[:, -1])
    np.testing.assert_array_equal(final.rollout(q0[0], u[0]), full[0, -1:])
    np.testing.assert_allclose(final.times(steps), [steps * 0.01])


def test_steps_for_and_times():
    sim = fr.Simulator(fr.Vehicle.preset("paper"), dt=0.01)
    assert sim.steps_for(60.0) == 6000
    assert sim.steps_for(0.0) == 0
    assert fr.Simulator(fr.Vehicle.preset("paper"), dt=0.001).steps_for(60) == 60000
    assert isinstance(sim.steps_for(1.0), int)
    with pytest.raises(ValueError, match="duration"):
        sim.steps_for(0.015)
    t = sim.times(250)
    assert t.shape == (251,)
    np.testing.assert_allclose(t, np.arange(251) * 0.01, rtol=0, atol=1e-15)
    q = sim.rollout(np.zeros(12), fr.Sinusoid.paper(), steps=250)
    assert q.shape[0] == t.shape[0]
    assert sim.order == fr.ORDERS["ode3"] == 3


@pytest.mark.parametrize("model", fr.MODELS)
def test_zero_steps_return_the_initial_state(model):
    rng = np.random.default_rng(6)
    q0 = random_q0(rng, 2)
    sim = fr.Simulator(tilted_vehicle(), model=model)
    np.testing.assert_array_equal(sim.rollout(q0[0], np.zeros((0, 4))), q0[:1])
    np.testing.assert_array_equal(sim.rollout(q0, SINUSOID, steps=0), q0[:, None, :])
    np.testing.assert_array_equal(
        fr.Simulator(tilted_vehicle(), model=model, record="final").rollout(q0, SINUSOID, steps=0), q0[:, None, :]
    )


def test_first_sample_is_q0_exactly():
    rng = np.random.default_rng(7)
    q0 = random_q0(rng, 5)
    for model in fr.MODELS:
        out = fr.Simulator(tilted_vehicle(), model=model).rollout(q0, SINUSOID, steps=10)
        np.testing.assert_array_equal(out[:, 0], q0)


# -- held vs sinusoidal inputs --------------------------------------------------------------------


@pytest.mark.parametrize("model", fr.MODELS)
@pytest.mark.parametrize("rotor_acceleration", [False, True])
def test_constant_sinusoid_equals_held_arrays_exactly(model, rotor_acceleration):
    rng = np.random.default_rng(8)
    q0 = random_q0(rng, 3)
    offsets = np.array([470.0, 481.0, 474.5, 478.25])
    sim = fr.Simulator(tilted_vehicle(), model=model, scheme="ode4", rotor_acceleration=rotor_acceleration)
    held = sim.rollout(q0, np.broadcast_to(offsets, (300, 4)))
    sinus = sim.rollout(
        q0, fr.Sinusoid(offset=offsets, amplitude=0.0, omega=[1.0, 2.0, 3.0, 4.0], phase=0.3), steps=300
    )
    np.testing.assert_array_equal(held, sinus)


def test_sinusoid_scalars_broadcast_over_rotors():
    sim = fr.Simulator(tilted_vehicle(), scheme="ode4")
    q0 = np.zeros(12)
    a = sim.rollout(q0, fr.Sinusoid(offset=476.0, amplitude=2.0, omega=1.5, phase=0.25), steps=100)
    b = sim.rollout(
        q0, fr.Sinusoid(offset=[476.0] * 4, amplitude=[2.0] * 4, omega=[1.5] * 4, phase=[0.25] * 4), steps=100
    )
    np.testing.assert_array_equal(a, b)
    s = fr.Sinusoid(offset=[1.0, 2.0], amplitude=[0.5, 1.0], omega=2.0, phase=[0.0, 1.0])
    t = np.array([0.0, 0.3, 1.7])
    np.testing.assert_allclose(
        s(t),
        [
            [1.0, 2.0 + np.sin(1.0)],
            [1.0 + 0.5 * np.sin(0.6), 2.0 + np.sin(1.6)],
            [1.0 + 0.5 * np.sin(3.4), 2.0 + np.sin(4.4)],
        ],
    )
    np.testing.assert_allclose(s.rate(t)[1], [0.5 * 2.0 * np.cos(0.6), 1.0 * 2.0 * np.cos(1.6)])
    p = fr.Sinusoid.paper()
    np.testing.assert_allclose(p(np.pi / 2), [476.0, 476.3, 476.0, 476.1])


def test_sinusoids_compare_equal():
    assert fr.Sinusoid.paper() == fr.Sinusoid.paper()
    assert fr.Sinusoid(offset=1.0) != fr.Sinusoid(offset=2.0)


def test_sinusoid_is_evaluated_at_stage_times():
    """Euler (ode1) only evaluates at the step start t_k, so a sinusoid equals the held samples
    u(t_k); a multi-stage scheme evaluates between samples and is much closer to the exact
    response than the same scheme fed the held samples (which are only first-order)."""
    veh = tilted_vehicle()
    q0 = np.zeros(12)
    q0[9:12] = [0.3, -0.2, 0.4]
    dt, steps = 0.01, 200
    samples = SINUSOID(np.arange(steps) * dt)
    ode1 = fr.Simulator(veh, scheme="ode1", dt=dt)
    np.testing.assert_allclose(
        ode1.rollout(q0, SINUSOID, steps=steps), ode1.rollout(q0, samples), rtol=1e-13, atol=1e-13
    )

    ref_sim = fr.Simulator(veh, scheme="ode5", dt=dt / 20, record_every=20)
    ref = ref_sim.rollout(q0, SINUSOID, steps=steps * 20)
    ode4 = fr.Simulator(veh, scheme="ode4", dt=dt)
    err_stage = np.max(np.abs(ode4.rollout(q0, SINUSOID, steps=steps) - ref))
    err_held = np.max(np.abs(ode4.rollout(q0, samples) - ref))
    assert err_stage < 1e-6 < 1e-3 * err_held, (err_stage, err_held)


def test_rotor_acceleration_uses_the_sinusoid_rate():
    """With the rotor-acceleration reaction on, a sinusoid's u_dot drives the yaw; held inputs
    have u_dot = 0 within a step."""
    veh = tilted_vehicle()
    s = fr.Sinusoid(offset=476.0, amplitude=[30.0, -30.0, 30.0, -30.0], omega=4.0)
    on = fr.Simulator(veh, rotor_acceleration=True).rollout(np.zeros(12), s, steps=100)
    off = fr.Simulator(veh, rotor_acceleration=False).rollout(np.zeros(12), s, steps=100)
    assert np.max(np.abs(on - off)) > 1e-4
    u = np.full((100, 4), 476.0)
    np.testing.assert_array_equal(
        fr.Simulator(veh, rotor_acceleration=True).rollout(np.zeros(12), u),
        fr.Simulator(veh, rotor_acceleration=False).rollout(np.zeros(12), u),
    )


# -- integration errors ---------------------------------------------------------------------------


@pytest.mark.parametrize("model", fr.MODELS)
def test_crossing_the_singularity_raises(model):
    """zyx, pitch rate 5 rad/s about a principal axis, no torque: theta = 5 t crosses pi/2 at
    t = pi/10 = 0.314 s, so the first sample past it is step 32 (t = 0.32 s)."""
    sim = fr.Simulator(fr.Vehicle.preset("paper").replace(gravity=0.0), model=model, scheme="ode4", dt=0.01)
    q0 = np.zeros(12)
    q0[10] = 5.0
    u = np.zeros((100, 4))
    with pytest.raises(fr.SingularityError) as info:
        sim.rollout(q0, u)
    e = info.value
    assert isinstance(e, fr.IntegrationError)
    assert (e.trajectory, e.step) == (0, 32)
    assert e.time == pytest.approx(0.32)
    assert e.angle == pytest.approx(1.6, abs=1e-9)
    assert e.distance == 0.0  # crossed between samples
    for word in ("trajectory 0", "step 32", "0.32"):
        assert word in str(e)

    # In a batch: the failing trajectory is named; on_error="nan" returns NaN from there on.
    q0s = np.zeros((3, 12))
    q0s[1] = q0
    with pytest.raises(fr.SingularityError) as info:
        sim.rollout(q0s, u)
    assert (info.value.trajectory, info.value.step) == (1, 32)
    out = sim.rollout(q0s, u, on_error="nan")
    assert out.shape == (3, 101, 12)
    assert np.isnan(out[1, 32:]).all() and np.isfinite(out[1, :32]).all()
    assert np.isfinite(out[[0, 2]]).all()
    np.testing.assert_array_equal(out[1, :32], sim.rollout(q0, u[:31]))
    np.testing.assert_allclose(out[1, :32, 4], 5.0 * sim.times(31), atol=1e-12)


def test_singularity_tolerance_stops_before_the_singular_value():
    sim = fr.Simulator(
        fr.Vehicle.preset("paper").replace(gravity=0.0), scheme="ode4", dt=0.01, singularity_tolerance=0.1
    )
    q0 = np.zeros(12)
    q0[10] = 5.0
    with pytest.raises(fr.SingularityError) as info:
        sim.rollout(q0, np.zeros((100, 4)))
    # pi/2 - 5 t <= 0.1  <=>  t >= 0.294: step 30 (theta = 1.5, distance 0.0708).
    assert info.value.step == 30
    assert info.value.distance == pytest.approx(np.pi / 2 - 1.5, abs=1e-9)


def test_singular_proper_euler_sequence():
    """zxz is singular at eta2 = 0: starting at eta2 = 1 with rate -5, it is reached at 0.2 s."""
    sim = fr.Simulator(
        fr.Vehicle.preset("paper").replace(gravity=0.0), model="ne", sequence="zxz", scheme="ode1", dt=0.01
    )
    q0 = np.zeros(12)
    q0[4], q0[10] = 1.0, -5.0
    with pytest.raises(fr.SingularityError) as info:
        sim.rollout(q0, np.zeros((50, 4)))
    assert info.value.step == 20


def test_starting_at_the_singularity_raises_at_step_zero():
    sim = fr.Simulator(fr.Vehicle.preset("paper"))
    q0 = np.zeros(12)
    q0[4] = np.pi / 2
    with pytest.raises(fr.SingularityError) as info:
        sim.rollout(q0, np.full((10, 4), 476.0))
    assert (info.value.step, info.value.time) == (0, 0.0)


@pytest.mark.parametrize("model", fr.MODELS)
def test_non_finite_blow_up_raises_integration_error(model):
    """An enormous (but finite) rotor speed: its squared speed overflows, the thrust is
    infinite and the state non-finite after that step. Drone 2 of 3 gets 1e160 rad/s during
    step 5 only; sample 6 (t = 0.06 s) is the first non-finite one."""
    sim = fr.Simulator(fr.Vehicle.preset("paper"), model=model, scheme="ode1", dt=0.01)
    u = np.full((3, 10, 4), 476.0)
    u[2, 5] = 1e160
    with pytest.raises(fr.IntegrationError) as info:
        sim.rollout(np.zeros((3, 12)), u)
    e = info.value
    assert not isinstance(e, fr.SingularityError)
    assert (e.trajectory, e.step) == (2, 6)
    assert e.time == pytest.approx(0.06)
    assert "trajectory 2" in str(e) and "step 6" in str(e)
    out = sim.rollout(np.zeros((3, 12)), u, on_error="nan")
    assert np.isnan(out[2, 6:]).all() and np.isfinite(out[2, :6]).all() and np.isfinite(out[:2]).all()


def test_tiny_inertia_blows_up_under_a_coarse_euler_step():
    """A physical blow-up: a 1e-9 kg m^2 body with its rotors imbalanced, integrated with
    explicit Euler at 0.5 s, spins up without bound (Euler's quadratic term amplifies the rate
    every step). The tumbling attitude crosses the Euler singularity (a SingularityError) or
    overflows (an IntegrationError) within a few steps, depending on round-off; either way the
    rollout stops with an IntegrationError and no garbage is returned."""
    veh = fr.Vehicle.preset("paper").replace(inertia=[1e-9, 2e-9, 3e-9])
    sim = fr.Simulator(veh, model="ne", scheme="ode1", dt=0.5)
    u = np.tile([400.0, 500.0, 450.0, 520.0], (200, 1))
    with pytest.raises(fr.IntegrationError) as info:
        sim.rollout(np.zeros(12), u)
    assert 1 <= info.value.step <= 200
    out = sim.rollout(np.zeros(12), u, on_error="nan")
    assert np.isnan(out[info.value.step :]).all()
    assert np.isfinite(out[: info.value.step]).all()
