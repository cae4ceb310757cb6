"""Motors, drag and wind through the Python API (docs/design.md section 7)."""

from __future__ import annotations

import numpy as np
import pytest

import fastrotor as fr

MOTOR = fr.Motor(time_constant=0.03, speed_min=0.0, speed_max=900.0)
DRAG = fr.Drag(linear=(0.25, 0.25, 0.25), parasitic=(0.01, 0.01, 0.02), rotor=(2e-4, 1e-4))


def vehicle(**changes):
    return fr.Vehicle.preset("paper").replace(**changes)


def test_defaults_are_off_and_bit_identical():
    base = fr.Vehicle.preset("paper")
    assert base.motor == fr.Motor() and base.drag == fr.Drag() and not base.has_effects
    sim = fr.Simulator(base, kernel="reference")
    u = np.full((50, 4), 480.0)
    q0 = np.zeros(12)
    # A wind with no drag takes the effects path and changes no bit.
    np.testing.assert_array_equal(sim.rollout(q0, u), sim.rollout(q0, u, wind=(3.0, 0.0, -1.0)))


def test_motor_lag_and_returned_rotor_speeds():
    sim = fr.Simulator(vehicle(motor=MOTOR), model="ne", scheme="ode4", dt=1e-3)
    u = np.tile([500.0, 1000.0, 476.0, 300.0], (100, 1))
    q, speeds = sim.rollout(np.zeros(12), u, rotor_speeds0=np.full(4, 476.0), return_rotor_speeds=True)
    assert q.shape == (101, 12) and speeds.shape == (101, 4)
    t = 0.1
    exact = np.array([500.0, 900.0, 476.0, 300.0])
    exact = exact + (476.0 - exact) * np.exp(-t / 0.03)
    np.testing.assert_allclose(speeds[-1], exact, rtol=1e-8)
    # Batch, per-trajectory initial speeds; default: the first command, clamped.
    qb, sb = sim.rollout(np.zeros((2, 12)), u, rotor_speeds0=[[476.0] * 4, [0.0] * 4], return_rotor_speeds=True)
    np.testing.assert_array_equal(sb[0], speeds)
    assert sb[1, 0].tolist() == [0.0] * 4
    _, sd = sim.rollout(np.zeros(12), u, return_rotor_speeds=True)
    assert sd[0].tolist() == [500.0, 900.0, 476.0, 300.0]


def test_derivative_returns_the_motor_rate_and_ne_equals_rel():
    veh = vehicle(motor=MOTOR, drag=DRAG)
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 1, (5, 12))
    cmd = rng.uniform(300, 800, (5, 4))
    speeds = rng.uniform(300, 800, (5, 4))
    wind = rng.uniform(-5, 5, (5, 3))
    out = {}
    for model in ("ne", "rel"):
        sim = fr.Simulator(veh, model=model, rotor_acceleration=True)
        out[model] = sim.derivative(q, cmd, rotor_speeds=speeds, wind=wind)
    np.testing.assert_allclose(out["ne"][0], out["rel"][0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(out["ne"][1], (np.clip(cmd, 0, 900) - speeds) / 0.03)
    # Wind matters once there is drag.
    calm = fr.Simulator(veh).derivative(q, cmd, rotor_speeds=speeds)[0]
    assert np.abs(calm - out["rel"][0]).max() > 1e-3


def test_linear_drag_drifts_with_held_and_sinusoid_wind():
    a = 0.3
    veh = vehicle(drag=fr.Drag(linear=(a, a, a)))
    sim = fr.Simulator(veh, scheme="ode4", dt=0.01)
    hover = np.full((500, 4), veh.hover_speed)
    wind = np.tile([4.0, -2.0, 0.0], (500, 1))
    q = sim.rollout(np.zeros(12), hover, wind=wind)
    decay = 1 - np.exp(-a * 5.0 / veh.mass)
    np.testing.assert_allclose(q[-1, 6:8], [4.0 * decay, -2.0 * decay], atol=1e-8)
    qs = sim.rollout(np.zeros(12), hover, wind=fr.Sinusoid(offset=[4.0, -2.0, 0.0], amplitude=0.0))
    np.testing.assert_allclose(qs, q, rtol=0, atol=1e-12)
    # (B, N, 3): one wind per trajectory.
    qb = sim.rollout(np.zeros((2, 12)), hover, wind=np.stack([wind, -wind]))
    np.testing.assert_allclose(qb[1, -1, 6:8], -q[-1, 6:8], atol=1e-12)


def test_presets_crazyflie_and_hummingbird():
    for name in ("crazyflie", "hummingbird"):
        veh = fr.Vehicle.preset(name)
        assert name in fr.PRESETS and veh.has_effects and veh.motor.time_constant == 0.005
        assert veh.hover_speed < veh.motor.speed_max
        sim = fr.Simulator(veh, dt=1e-3)
        hover = np.full((200, 4), veh.hover_speed)
        q = sim.rollout(np.zeros(12), hover)
        assert np.abs(q[-1]).max() < 1e-9, name  # balanced: hovers in calm air
    assert fr.Vehicle.preset("crazyflie").drag.rotor == (10.2506e-7, 7.553e-7)


@pytest.mark.parametrize(
    ("make", "error", "words"),
    [
        (lambda: vehicle(motor=fr.Motor(time_constant=-0.01)), ValueError, ["motor.time_constant"]),
        (lambda: vehicle(motor=fr.Motor(speed_min=10.0, speed_max=5.0)), ValueError, ["motor.speed_max"]),
        (lambda: vehicle(drag=fr.Drag(linear=(0.1, -0.1, 0.0))), ValueError, ["drag.linear[1]"]),
        (lambda: vehicle(drag=fr.Drag(rotor=(1.0,))), ValueError, ["drag.rotor", "(2,)"]),  # type: ignore[arg-type]
        (lambda: vehicle(motor=0.03), TypeError, ["motor", "fastrotor.Motor"]),
        (lambda: fr.Motor(time_constant="fast"), TypeError, ["motor.time_constant"]),  # type: ignore[arg-type]
        (
            lambda: fr.Simulator(vehicle()).rollout(np.zeros(12), np.full((3, 4), 476.0), rotor_speeds0=[476.0] * 4),
            ValueError,
            ["rotor_speeds0", "first-order motor"],
        ),
        (
            lambda: fr.Simulator(vehicle(motor=MOTOR)).rollout(
                np.zeros(12), np.full((3, 4), 476.0), rotor_speeds0=[1.0] * 3
            ),
            ValueError,
            ["rotor_speeds0", "(4,)"],
        ),
        (
            lambda: fr.Simulator(vehicle(drag=DRAG)).rollout(
                np.zeros(12), np.full((3, 4), 476.0), wind=np.zeros((2, 3))
            ),
            ValueError,
            ["wind", "(3, 3)"],
        ),
        (
            lambda: fr.Simulator(vehicle(drag=DRAG)).rollout(
                np.zeros(12), np.full((3, 4), 476.0), wind=[0.0, np.nan, 0.0]
            ),
            ValueError,
            ["wind", "finite"],
        ),
        (
            lambda: fr.Simulator(vehicle()).rollout(np.zeros(12), np.full((3, 4), 476.0), return_rotor_speeds=True),
            ValueError,
            ["return_rotor_speeds", "first-order motor"],
        ),
        (
            lambda: fr.Simulator(vehicle(motor=MOTOR)).rollout(
                np.zeros((2, 12)),
                np.full((3, 4), 476.0),
                vehicles=fr.VehicleBatch.stack([vehicle(motor=MOTOR), vehicle()]),
            ),
            ValueError,
            ["vehicles[1].motor.time_constant", "first-order motors or ideal ones"],
        ),
        (
            lambda: fr.Simulator(vehicle(motor=MOTOR), dt=0.01).rollout(
                np.zeros((2, 12)),
                np.full((3, 4), 476.0),
                vehicles=fr.VehicleBatch.around(vehicle(motor=MOTOR), 2, motor_time_constant=[0.03, 0.001]),
            ),
            ValueError,
            ["vehicles[1].motor.time_constant", "dt / 2"],
        ),
        (
            lambda: fr.VehicleBatch.around(vehicle(), 2, drag_linear=[[0.1, 0.1]] * 2),
            ValueError,
            ["vehicles.drag_linear", "(2, 3)"],
        ),
    ],
)
def test_bad_effect_values_name_the_field(make, error, words):
    with pytest.raises(error) as info:
        make()
    for w in words:
        assert w in str(info.value), (w, str(info.value))


@pytest.mark.parametrize("name", ["paper", "crazyflie", "hummingbird"])
def test_toml_round_trips_exactly(tmp_path, name):
    veh = fr.Vehicle.preset(name)
    odd = veh.replace(mass=0.1 + 0.2, motor=fr.Motor(0.03, 12.5, 900.0), drag=DRAG, name='odd "quoted"')
    for v in (veh, odd):
        path = tmp_path / "v.toml"
        v.to_toml(path)
        back = fr.Vehicle.from_toml(path)
        assert back == v and back.name == v.name
        assert back.motor == v.motor and back.drag == v.drag
        assert back.mass == v.mass  # bit for bit


def test_toml_bad_files_name_the_problem(tmp_path):
    path = tmp_path / "v.toml"
    fr.Vehicle.preset("paper").to_toml(path)
    text = path.read_text()
    path.write_text(text.replace("time_constant = 0.0", "time_constant = -1.0"))
    with pytest.raises(ValueError, match="motor.time_constant"):
        fr.Vehicle.from_toml(path)
    path.write_text("wingspan = 2.0\n" + text)
    with pytest.raises(ValueError, match="wingspan"):
        fr.Vehicle.from_toml(path)


def _supported(kernel: str) -> bool:
    try:
        fr.Simulator(vehicle(), kernel=kernel)
    except ValueError:
        return False
    return True


FAST = [k for k in ("avx2", "avx512") if _supported(k)]


def every_effect_batch(batch: int) -> fr.VehicleBatch:
    """Per-trajectory vehicles with every effect on, coefficients varied per trajectory."""
    rng = np.random.default_rng(5)
    base = vehicle(motor=MOTOR, drag=DRAG)
    return fr.VehicleBatch.around(
        base,
        batch,
        mass=rng.uniform(1.0, 1.4, batch),
        motor_time_constant=rng.uniform(0.02, 0.05, batch),
        motor_speed_max=rng.uniform(520.0, 900.0, batch),
        drag_linear=rng.uniform(0.1, 0.4, (batch, 3)),
        drag_parasitic=rng.uniform(0.005, 0.03, (batch, 3)),
        drag_rotor=rng.uniform(1e-4, 4e-4, (batch, 2)),
    )


@pytest.mark.skipif(not FAST, reason="no fast kernel on this CPU")
@pytest.mark.parametrize("model", ["ne", "el", "rel"])
@pytest.mark.parametrize("scheme", ["ode1", "ode3", "ode4", "ode5"])
def test_effects_on_the_fast_kernels_agree_with_the_reference(model, scheme):
    """Motors, rotor, parasitic and linear drag and a per-trajectory wind, with per-trajectory
    vehicles, ``out=`` and the motor speeds: the fast kernels run them and differ from the
    reference path by rounding only; between fast kernels and thread counts, no bit."""
    batch, steps = 11, 60
    rng = np.random.default_rng(7)
    q0 = rng.uniform(-0.2, 0.2, (batch, 12))
    u = rng.uniform(440.0, 540.0, (batch, steps, 4))
    wind = rng.uniform(-3.0, 3.0, (batch, steps, 3))
    vb = every_effect_batch(batch)
    kwargs = dict(vehicles=vb, wind=wind, return_rotor_speeds=True)
    ref = fr.Simulator(vehicle(), model=model, scheme=scheme, rotor_acceleration=True, kernel="reference")
    rq, ru = ref.rollout(q0, u, **kwargs)
    previous = None
    for kernel in FAST:
        sim = fr.Simulator(vehicle(), model=model, scheme=scheme, rotor_acceleration=True, kernel=kernel)
        out = np.empty_like(rq)
        q, speeds = sim.rollout(q0, u, out=out, threads=2, **kwargs)
        assert q is out
        scale = 1 + np.abs(rq).max(axis=-1, keepdims=True)
        assert (np.abs(q - rq) / scale).max() < 1e-11, kernel
        np.testing.assert_allclose(speeds, ru, rtol=1e-11)
        q1, s1 = sim.rollout(q0, u, threads=1, **kwargs)
        assert np.array_equal(q1, q) and np.array_equal(s1, speeds)
        if previous is not None:
            assert np.array_equal(previous, q)
        previous = q
    # One trajectory alone, as a Vehicle with its wind: the same bits as in the batch.
    if FAST:
        sim = fr.Simulator(vb.vehicle(3), model=model, scheme=scheme, rotor_acceleration=True, kernel=FAST[0])
        alone, s_alone = sim.rollout(q0[3], u[3], wind=wind[3], return_rotor_speeds=True)
        assert np.array_equal(alone, previous[3])


@pytest.mark.skipif(not FAST, reason="no fast kernel on this CPU")
def test_a_wind_without_drag_changes_no_bit_on_the_fast_kernels():
    for kernel in FAST:
        sim = fr.Simulator(vehicle(), kernel=kernel)
        u = np.full((50, 4), 480.0)
        q0 = np.zeros((3, 12)) + 0.1
        np.testing.assert_array_equal(sim.rollout(q0, u), sim.rollout(q0, u, wind=(3.0, 0.0, -1.0)))


def test_vehicle_batch_carries_motor_and_drag():
    vs = [vehicle(motor=MOTOR, drag=DRAG), vehicle(motor=fr.Motor(time_constant=0.05, speed_max=700.0))]
    vb = fr.VehicleBatch.stack(vs)
    assert vb.has_effects and vb.has_motor
    assert [vb.vehicle(b) for b in range(2)] == vs
    assert vb.drag_rotor.tolist() == [list(DRAG.rotor), [0.0, 0.0]]
    plain = fr.VehicleBatch.around(vehicle(), 3)
    assert not plain.has_effects and plain.motor_speed_max.tolist() == [np.inf] * 3
    # Rollouts with a fleet of motors equal the vehicles flown one by one.
    sim = fr.Simulator(vehicle(), model="ne", scheme="ode4")
    u = np.full((40, 4), 500.0)
    q, speeds = sim.rollout(np.zeros((2, 12)), u, vehicles=vb, return_rotor_speeds=True)
    for b, v in enumerate(vs):
        qb, sb = fr.Simulator(v, model="ne", scheme="ode4").rollout(np.zeros(12), u, return_rotor_speeds=True)
        np.testing.assert_array_equal(q[b], qb)
        np.testing.assert_array_equal(speeds[b], sb)
