"""fastrotor.control.MPPI: it brings the N-E plant from an offset back to hover and tracks a
climb (error bounds that a broken cost or softmin weighting fails: uniform weights leave the
offset in place), its commands stay in the speed limits, and a seed reproduces the commands."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import fastrotor as fr

PAPER = fr.Vehicle.preset("paper")
Q = np.array([40.0, 40.0, 40.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 0.5, 0.5, 0.5])


def _fly(mppi: fr.control.MPPI, q0: np.ndarray, steps: int, reference=None) -> tuple[np.ndarray, np.ndarray]:
    plant = fr.Simulator(PAPER, model="ne", scheme="ode4", dt=mppi.sim.dt).stepper(q0)
    qs, us = [plant.q[0].copy()], []
    for k in range(steps):
        ref = None if reference is None else reference(k)
        u = mppi.step(plant.q[0], ref)
        plant.step(u[None, :])
        qs.append(plant.q[0].copy())
        us.append(u)
    return np.array(qs), np.array(us)


def _mppi(seed=0, temperature=1.0, samples=256, horizon=30) -> fr.control.MPPI:
    sim = fr.Simulator(PAPER, model="ne", scheme="ode3", dt=0.02)
    cost = fr.QuadraticCost(Q, np.full(4, 1e-4), np.zeros(12))
    return fr.control.MPPI(sim, horizon, samples, cost, sigma=25.0, temperature=temperature, seed=seed)


def test_mppi_returns_to_hover_and_uniform_weights_do_not():
    q0 = np.zeros(12)
    q0[:3] = [0.4, -0.3, 0.3]
    mppi = _mppi()
    qs, us = _fly(mppi, q0, 100)
    assert np.linalg.norm(qs[-10:, :3], axis=1).max() < 0.08, qs[-1, :3]
    assert (us >= mppi.u_min).all() and (us <= mppi.u_max).all()
    # Without the softmin (every sample weighted alike) the offset is not removed.
    flat, _ = _fly(_mppi(temperature=1e15), q0, 100)
    assert np.linalg.norm(flat[-10:, :3], axis=1).min() > 0.2


def test_mppi_tracks_a_moving_reference():
    mppi = _mppi()
    h, dt = mppi.horizon, mppi.sim.dt

    def window(k: int) -> np.ndarray:
        t = (k + np.arange(h + 1)) * dt
        ref = np.zeros((h + 1, 12))
        ref[:, 2], ref[:, 8] = 0.5 * t, 0.5
        return ref

    qs, _ = _fly(mppi, np.zeros(12), 100, window)
    t = np.arange(101) * dt
    err = np.abs(qs[50:, 2] - 0.5 * t[50:])
    assert err.max() < 0.1, err.max()


def test_mppi_is_reproducible_with_a_seed_and_checks_input():
    q0 = np.zeros(12)
    q0[0] = 0.2
    a = _fly(_mppi(seed=5, samples=64), q0, 5)[1]
    b = _fly(_mppi(seed=5, samples=64), q0, 5)[1]
    c = _fly(_mppi(seed=6, samples=64), q0, 5)[1]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    sim = fr.Simulator(PAPER)
    cost = fr.QuadraticCost(Q, np.ones(4), np.zeros(12))
    with pytest.raises(ValueError, match="horizon"):
        fr.control.MPPI(sim, 0, 10, cost)
    with pytest.raises(ValueError, match="temperature"):
        fr.control.MPPI(sim, 5, 10, cost, temperature=0.0)
    with pytest.raises(TypeError, match="cost"):
        fr.control.MPPI(sim, 5, 10, "cost")  # type: ignore[arg-type,unused-ignore]
    with pytest.raises(ValueError, match="q"):
        fr.control.MPPI(sim, 5, 10, cost).step(np.zeros(11))
    # Twelve numbers in another shape are refused, not flattened.
    with pytest.raises(ValueError, match=r"q must be a finite state of shape \(12,\), got shape \(3, 4\)"):
        fr.control.MPPI(sim, 5, 10, cost).step(np.zeros((3, 4)))


def test_steps_from_two_threads_serialize():
    """Each step runs whole under the controller's lock: from the same state, 2 x 6 steps from
    two threads leave exactly the plan, noise streams and costs of 12 steps from one."""
    q = np.zeros(12)
    q[0] = 0.2
    shared, alone = _mppi(seed=3, samples=64), _mppi(seed=3, samples=64)

    def work() -> None:
        for _ in range(6):
            shared.step(q)

    with ThreadPoolExecutor(2) as pool:
        for running in [pool.submit(work) for _ in range(2)]:
            running.result()  # (re-raises a thread's error)
    for _ in range(12):
        alone.step(q)
    np.testing.assert_array_equal(shared.plan, alone.plan)
    np.testing.assert_array_equal(shared.last_costs, alone.last_costs)
    np.testing.assert_array_equal(shared.step(q), alone.step(q))


def test_the_warm_start_is_the_last_mean_shifted_by_one_step():
    """The plan is kept as the last weighted mean and shifted without a copy (the next step adds
    its rows 1.. to the samples): with the noise off the next command is the plan's first row
    and the next plan is the plan shifted once more (its last row repeated)."""
    mppi = _mppi(samples=64, horizon=10)
    q = np.zeros(12)
    q[:3] = [0.3, -0.2, 0.1]
    mppi.step(q)
    plan = mppi.plan
    assert plan.shape == (10, 4) and not np.allclose(plan, PAPER.hover_speed)
    np.testing.assert_array_equal(plan[-1], plan[-2])  # the last row repeated
    mppi.sigma[:] = 0.0  # every sample is the shifted plan: the softmin mean is that plan
    u = mppi.step(q)
    np.testing.assert_allclose(u, plan[0], rtol=1e-12)
    np.testing.assert_allclose(mppi.plan, np.concatenate([plan[1:], plan[-1:]]), rtol=1e-12)
    assert np.isfinite(mppi.last_costs).all()
