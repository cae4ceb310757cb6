"""The fast (SIMD) rollout paths from Python: kernel dispatch, agreement with the scalar
reference (a smoke test: the full comparison is in Rust), per-trajectory vehicles, determinism,
output buffers. No timing here (see benches/peers.py).

Tolerance, fast kernel vs ``kernel="reference"``: the kernels evaluate the reference equations
with fused multiply-adds and a vectorized sin/cos (< 2 ulp), so they differ by rounding only;
over the short rollouts below every sample agrees to ``1e-11 * (1 + max|q|)``. Fast kernels agree
with each other, across thread counts and batch sizes, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

import fastrotor as fr
from fastrotor.simulator import KERNELS, VehicleBatch

PAPER = fr.Vehicle.preset("paper")


def _supported(kernel: str) -> bool:
    try:
        fr.Simulator(PAPER, kernel=kernel)
    except ValueError:
        return False
    return True


FAST = [k for k in ("avx2", "avx512") if _supported(k)]
needs_fast = pytest.mark.skipif(not FAST, reason="no fast kernel on this CPU (the reference path runs)")


def q0s(batch: int, seed: int = 3, proper: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.3, 0.3, size=(batch, 12))
    if proper:
        q[:, 4] += np.pi / 2
    return q


def _cpu_flags() -> set[str] | None:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return None


def test_kernel_dispatch() -> None:
    """Every kernel name is accepted where the CPU can run it (else a ValueError naming it),
    "reference" everywhere, and "auto" resolves to the fastest supported one."""
    supported = [k for k in KERNELS if k != "auto" and _supported(k)]
    assert "reference" in supported
    for k in supported:
        assert fr.Simulator(PAPER, kernel=k.upper()).kernel == k
    for k in set(KERNELS) - {"auto"} - set(supported):
        with pytest.raises(ValueError, match=k):
            fr.Simulator(PAPER, kernel=k)
    fastest = next(k for k in ("avx512", "avx2", "reference") if k in supported)
    assert fr.Simulator(PAPER).kernel == fr.Simulator(PAPER, kernel="auto").kernel == fastest
    flags = _cpu_flags()
    if flags is not None:
        # Each kernel runs exactly where the CPU has every feature it is compiled with
        # (crates/dynamics/src/lanes.rs): a kernel offered on a CPU without one of them would
        # die of an illegal instruction.
        avx2 = {"avx2", "avx", "fma", "bmi1", "bmi2", "popcnt"}
        assert ("avx2" in supported) == (avx2 <= flags)
        assert ("avx512" in supported) == ({"avx512f", "avx512dq", "avx512vl"} | avx2 <= flags)
    with pytest.raises(ValueError, match="kernel"):
        fr.Simulator(PAPER, kernel="sse9")


@needs_fast
def test_fast_kernels_agree_with_the_reference() -> None:
    """Smoke test of the binding (every model, scheme and sequence is compared in Rust,
    crates/dynamics/tests/simd_kernels.rs): a proper-Euler sequence, the sinusoid and held
    inputs, through every fast kernel."""
    q0 = q0s(5, proper=True)
    u = np.random.default_rng(1).uniform(450, 500, size=(5, 30, 4))
    ref = fr.Simulator(PAPER, model="rel", scheme="ode5", sequence="zxz", kernel="reference")
    want = [ref.rollout(q0, fr.Sinusoid.paper(), steps=30), ref.rollout(q0, u)]
    for k in FAST:
        sim = fr.Simulator(PAPER, model="rel", scheme="ode5", sequence="zxz", kernel=k)
        got = [sim.rollout(q0, fr.Sinusoid.paper(), steps=30), sim.rollout(q0, u)]
        for g, w in zip(got, want):
            scale = 1.0 + np.abs(w).max(axis=-1, keepdims=True)
            assert np.all(np.abs(g - w) <= 1e-11 * scale)


@needs_fast
def test_fast_kernels_are_bit_identical_across_threads_batches_and_isas() -> None:
    q0 = q0s(21)
    outs = []
    for k in FAST:
        sim = fr.Simulator(PAPER, model="el", scheme="ode4", kernel=k)
        one = sim.rollout(q0, fr.Sinusoid.paper(), steps=80, threads=1)
        two = sim.rollout(q0, fr.Sinusoid.paper(), steps=80, threads=2)
        assert np.array_equal(one, two)
        for b in (0, 7, 20):
            alone = sim.rollout(q0[b], fr.Sinusoid.paper(), steps=80)
            assert np.array_equal(alone, one[b])
        outs.append(one)
    assert all(np.array_equal(o, outs[0]) for o in outs)


def test_a_shared_held_input_equals_the_same_input_per_trajectory() -> None:
    q0 = q0s(6)
    u = np.random.default_rng(2).uniform(450, 500, size=(40, 4))
    sim = fr.Simulator(PAPER, model="ne", scheme="ode3")
    shared = sim.rollout(q0, u)
    each = sim.rollout(q0, np.broadcast_to(u, (6, 40, 4)).copy())
    assert np.array_equal(shared, each)


def randomized(batch: int) -> VehicleBatch:
    rng = np.random.default_rng(4)
    base = PAPER
    pos = np.array([r.position for r in base.rotors])
    return VehicleBatch.around(
        base,
        batch,
        mass=base.mass * rng.uniform(0.9, 1.1, batch),
        inertia=np.asarray(base.inertia) * rng.uniform(0.9, 1.1, (batch, 1, 1)),
        k_thrust=base.k_thrust * rng.uniform(0.95, 1.05, batch),
        k_drag=base.k_drag * rng.uniform(0.9, 1.1, batch),
        rotor_inertia=base.rotor_inertia * rng.uniform(0.5, 1.5, batch),
        positions=pos * rng.uniform(0.95, 1.05, (batch, 1, 1)),
    )


@pytest.mark.parametrize("kernel", ["auto", "reference"])
def test_per_trajectory_vehicles_equal_separate_runs(kernel: str) -> None:
    batch = 7
    vb = randomized(batch)
    q0 = q0s(batch)
    u = np.random.default_rng(5).uniform(460, 490, size=(batch, 50, 4))
    for model in ("ne", "el", "rel"):
        sim = fr.Simulator(PAPER, model=model, scheme="ode4", kernel=kernel)
        for inputs in (fr.Sinusoid.paper(), u, u[0]):
            got = sim.rollout(q0, inputs, steps=50, vehicles=vb)
            for b in range(batch):
                alone = fr.Simulator(vb.vehicle(b), model=model, scheme="ode4", kernel=kernel)
                ub = inputs[b] if isinstance(inputs, np.ndarray) and inputs.ndim == 3 else inputs
                assert np.array_equal(got[b], alone.rollout(q0[b], ub, steps=50))
        # A list of vehicles works the same.
        as_list = sim.rollout(q0, fr.Sinusoid.paper(), steps=50, vehicles=[vb.vehicle(b) for b in range(batch)])
        assert np.array_equal(as_list, sim.rollout(q0, fr.Sinusoid.paper(), steps=50, vehicles=vb))


def test_per_trajectory_vehicles_are_validated() -> None:
    sim = fr.Simulator(PAPER)
    vb = randomized(4)
    bad = VehicleBatch.around(PAPER, 4, mass=[1.0, 1.0, -2.0, 1.0])
    with pytest.raises(ValueError, match=r"vehicles\[2\]\.mass"):
        sim.rollout(q0s(4), fr.Sinusoid.paper(), steps=5, vehicles=bad)
    with pytest.raises(ValueError, match="one vehicle per trajectory"):
        sim.rollout(q0s(3), fr.Sinusoid.paper(), steps=5, vehicles=vb)
    hexa = fr.Vehicle(**{**PAPER.to_dict(), "name": None, "rotors": fr.layout("hexa_x", 0.2)})
    with pytest.raises(ValueError, match="rotors"):
        sim.rollout(q0s(2), fr.Sinusoid.paper(), steps=5, vehicles=[PAPER, hexa])
    with pytest.raises(ValueError, match="shape"):
        VehicleBatch.around(PAPER, 3, mass=[1.0, 2.0])
    with pytest.raises(TypeError):
        sim.rollout(q0s(1), fr.Sinusoid.paper(), steps=5, vehicles=PAPER)  # type: ignore[arg-type]  # on purpose


def test_a_failing_trajectory_does_not_disturb_its_neighbours() -> None:
    q0 = q0s(10) * 0.1
    q0[4, 4] = np.pi / 2  # starts at the singularity
    sim = fr.Simulator(PAPER, model="ne", scheme="ode4")
    out = sim.rollout(q0, fr.Sinusoid.paper(), steps=100, on_error="nan")
    assert np.isnan(out[4]).all() and not np.isnan(np.delete(out, 4, axis=0)).any()
    clean = sim.rollout(np.delete(q0, 4, axis=0), fr.Sinusoid.paper(), steps=100)
    assert np.array_equal(clean, np.delete(out, 4, axis=0))
    with pytest.raises(fr.SingularityError) as e:
        sim.rollout(q0, fr.Sinusoid.paper(), steps=100)
    assert e.value.trajectory == 4


def test_out_buffers_are_filled_and_returned() -> None:
    q0 = q0s(6)
    sim = fr.Simulator(PAPER, model="rel", scheme="ode4", record_every=5)
    want = sim.rollout(q0, fr.Sinusoid.paper(), steps=50)
    buf = np.full(want.shape, 7.0)
    got = sim.rollout(q0, fr.Sinusoid.paper(), steps=50, out=buf)
    assert got is buf and np.array_equal(buf, want)
    one = np.empty(want.shape[1:])
    assert sim.rollout(q0[2], fr.Sinusoid.paper(), steps=50, out=one) is one
    assert np.array_equal(one, want[2])
    u = np.full((50, 4), 476.0)
    assert np.array_equal(sim.rollout(q0, u, out=buf), sim.rollout(q0, u))
    with pytest.raises(ValueError, match="out"):
        sim.rollout(q0, fr.Sinusoid.paper(), steps=50, out=np.empty((6, 10, 12)))
    with pytest.raises(ValueError, match="out"):
        sim.rollout(q0, fr.Sinusoid.paper(), steps=50, out=np.empty(want.shape, dtype=np.float32))
