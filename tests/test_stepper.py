"""fastrotor.Stepper: bit-identical to the rollout of its kernel under the same held inputs
(reference: every model, B in {1, 5, 64}; the fast lanes: every Euler-angle model, B in
{1, 5, 64, 300}), out= variants, resets, statuses, threads and bad input."""

from __future__ import annotations

import threading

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


@pytest.mark.parametrize("model", fr.MODELS)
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

    threads = [threading.Thread(target=work) for _ in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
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


@pytest.mark.parametrize("preset", ["crazyflie", "hummingbird"])
def test_stepper_refuses_vehicles_with_effects_by_name(preset: str) -> None:
    # The stepper carries no motors or drag: it must refuse them, not fly them as ideal.
    veh = fr.Vehicle.preset(preset)
    sim = fr.Simulator(veh, model="ne", dt=0.002)
    with pytest.raises(ValueError, match=r"vehicle\.motor\.time_constant"):
        sim.stepper(np.zeros((2, 12)))
    plain = fr.Simulator(fr.Vehicle.preset("paper"), model="ne", dt=0.002)
    with pytest.raises(ValueError, match=r"vehicles\[1\]\.motor\.time_constant"):
        plain.stepper(np.zeros((2, 12)), vehicles=[fr.Vehicle.preset("paper"), veh])
