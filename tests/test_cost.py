"""Simulator.rollout(..., cost=fr.QuadraticCost(...)): the cost accumulated in Rust equals the
same cost computed in NumPy from a stored rollout (fast kernel and reference path, full and
diagonal weights, sampled and shared references, per-trajectory, shared and sinusoid inputs,
vehicle batches); failures cost NaN or raise; bad input names the argument."""

from __future__ import annotations

import numpy as np
import pytest

import fastrotor as fr

PAPER = fr.Vehicle.preset("paper")
HOVER = PAPER.hover_speed
N = 30


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return a @ a.T + 0.1 * np.eye(n)


def _numpy_cost(q: np.ndarray, u: np.ndarray, cost: fr.QuadraticCost, u_ref: np.ndarray) -> np.ndarray:
    """q (B, N+1, 12), u (B, N, n) -> (B,)."""
    ref = np.broadcast_to(cost.reference, (q.shape[1], 12)) if cost.reference.shape[0] == 1 else cost.reference
    e = q - ref
    state = np.einsum("bki,ij,bkj->bk", e[:, :-1], cost.Q, e[:, :-1]).sum(axis=1)
    final = np.einsum("bi,ij,bj->b", e[:, -1], cost.Q_final, e[:, -1])
    du = u - u_ref
    inputs = np.einsum("bki,ij,bkj->bk", du, cost.R, du).sum(axis=1)
    return state + final + inputs


def _q0(batch: int) -> np.ndarray:
    rng = np.random.default_rng(batch)
    q0 = rng.normal(scale=0.2, size=(batch, 12))
    q0[:, 4] = np.clip(q0[:, 4], -1.0, 1.0)
    return q0


@pytest.mark.parametrize("kernel", ["auto", "reference"])
@pytest.mark.parametrize("model", ["ne", "rel", "ne-quat"])
@pytest.mark.parametrize("full", [False, True])
def test_cost_equals_numpy_from_a_stored_rollout(kernel, model, full):
    rng = np.random.default_rng(7)
    sim = fr.Simulator(PAPER, model=model, scheme="ode4", dt=0.01, kernel=kernel if model != "ne-quat" else "auto")
    batch = 13
    u = HOVER + rng.uniform(-20, 20, size=(batch, N, 4))
    if full:
        cost = fr.QuadraticCost(_spd(rng, 12), _spd(rng, 4) * 1e-3, rng.normal(size=(N + 1, 12)), Q_final=_spd(rng, 12))
    else:
        cost = fr.QuadraticCost(rng.uniform(0, 10, 12), rng.uniform(0, 1e-2, 4), rng.normal(size=12))
    got = sim.rollout(_q0(batch), u, cost=cost)
    assert got.shape == (batch,)
    want = _numpy_cost(sim.rollout(_q0(batch), u), u, cost, np.full(4, HOVER))
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # A different trajectory costs differently (the test can fail).
    assert np.ptp(got) > 1e-3 * np.abs(got).max()


@pytest.mark.parametrize("model", ["ne", "el", "rel"])
@pytest.mark.parametrize("full", [False, True])
def test_cost_without_rate_weights_skips_no_term(model, full):
    """Q and Q_final weigh p and eta only: the fast kernels then sum the cost on the native
    state's first six rows without converting to q (rollout/cost.rs, reads_rates); it must
    still equal NumPy's on the stored canonical rollout, and a weight on one rate row must
    change it (so both paths are exercised)."""
    rng = np.random.default_rng(11)
    sim = fr.Simulator(PAPER, model=model, scheme="ode4", dt=0.01)
    batch = 21
    u = HOVER + rng.uniform(-20, 20, size=(batch, N, 4))
    q = np.zeros((12, 12))
    q[:6, :6] = _spd(rng, 6) if full else np.diag(rng.uniform(1, 10, 6))
    cost = fr.QuadraticCost(q, rng.uniform(0, 1e-2, 4), rng.normal(size=12), Q_final=2.0 * q)
    got = sim.rollout(_q0(batch), u, cost=cost)
    stored = sim.rollout(_q0(batch), u)
    np.testing.assert_allclose(got, _numpy_cost(stored, u, cost, np.full(4, HOVER)), rtol=1e-12)
    q_rate = q.copy()
    q_rate[9, 9] = 5.0
    with_rate = fr.QuadraticCost(q_rate, cost.R, cost.reference, Q_final=2.0 * q)
    got_rate = sim.rollout(_q0(batch), u, cost=with_rate)
    np.testing.assert_allclose(got_rate, _numpy_cost(stored, u, with_rate, np.full(4, HOVER)), rtol=1e-12)
    assert np.all(got_rate > got)


def test_shared_and_sinusoid_inputs_single_q0_and_u_ref():
    rng = np.random.default_rng(3)
    sim = fr.Simulator(PAPER, model="ne", scheme="ode3", dt=0.01)
    cost = fr.QuadraticCost(np.ones(12), np.eye(4) * 1e-3, np.zeros(12), u_ref=[470.0, 471.0, 472.0, 473.0])
    shared = HOVER + rng.uniform(-5, 5, size=(N, 4))
    q = sim.rollout(_q0(5), shared)
    want = _numpy_cost(q, np.broadcast_to(shared, (5, N, 4)), cost, cost.u_ref)
    np.testing.assert_allclose(sim.rollout(_q0(5), shared, cost=cost), want, rtol=1e-12)
    one = sim.rollout(_q0(5)[0], shared, cost=cost)
    assert isinstance(one, float) and one == pytest.approx(want[0], rel=1e-12)
    sine = fr.Sinusoid.paper()
    qs = sim.rollout(_q0(4), sine, steps=N)
    t = np.arange(N) * 0.01
    off, amp, om, ph = (np.asarray(a) for a in sine.arrays(4))
    us = off + amp * np.sin(np.outer(t, om) + ph)
    want = _numpy_cost(qs, np.broadcast_to(us, (4, N, 4)), cost, cost.u_ref)
    np.testing.assert_allclose(sim.rollout(_q0(4), sine, steps=N, cost=cost), want, rtol=1e-10)


def test_vehicle_batch_and_failures():
    sim = fr.Simulator(PAPER, model="ne", scheme="ode3", dt=0.01)
    vehicles = fr.VehicleBatch.around(PAPER, 9, mass=np.linspace(1.0, 1.4, 9))
    u = np.full((9, N, 4), HOVER)
    cost = fr.QuadraticCost(np.ones(12), np.zeros(4), np.zeros(12))
    got = sim.rollout(np.zeros((9, 12)), u, cost=cost, vehicles=vehicles)
    want = _numpy_cost(sim.rollout(np.zeros((9, 12)), u, vehicles=vehicles), u, cost, np.full(4, HOVER))
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # Trajectory 1 runs into the singularity: NaN with on_error="nan", else it raises.
    q0 = np.zeros((3, 12))
    q0[1, 4], q0[1, 10] = 1.5, 3.0
    u3 = np.full((3, N, 4), HOVER)
    c = sim.rollout(q0, u3, cost=cost, on_error="nan")
    assert np.isfinite(c[[0, 2]]).all() and np.isnan(c[1])
    with pytest.raises(fr.SingularityError):
        sim.rollout(q0, u3, cost=cost)


def test_bad_cost_input_names_the_argument():
    sim = fr.Simulator(PAPER)
    u = np.full((2, N, 4), HOVER)
    with pytest.raises(ValueError, match="Q"):
        fr.QuadraticCost(np.ones(11), np.ones(4), np.zeros(12))
    with pytest.raises(ValueError, match="positive semidefinite"):
        fr.QuadraticCost(-np.ones(12), np.ones(4), np.zeros(12))
    with pytest.raises(ValueError, match="symmetric"):
        fr.QuadraticCost(np.triu(np.ones((12, 12))), np.ones(4), np.zeros(12))
    with pytest.raises(ValueError, match="reference"):
        fr.QuadraticCost(np.ones(12), np.ones(4), np.zeros((3, 11)))
    with pytest.raises(ValueError, match="reference"):
        sim.rollout(np.zeros((2, 12)), u, cost=fr.QuadraticCost(np.ones(12), np.ones(4), np.zeros((5, 12))))
    with pytest.raises(ValueError, match="R"):
        sim.rollout(np.zeros((2, 12)), u, cost=fr.QuadraticCost(np.ones(12), np.ones(3), np.zeros(12)))
    with pytest.raises(ValueError, match="u_ref"):
        fr.QuadraticCost(np.ones(12), np.ones(4), np.zeros(12), u_ref=[1.0, 2.0])
    with pytest.raises(ValueError, match="out"):
        sim.rollout(
            np.zeros((2, 12)),
            u,
            cost=fr.QuadraticCost(np.ones(12), np.ones(4), np.zeros(12)),
            out=np.empty((2, N + 1, 12)),
        )
