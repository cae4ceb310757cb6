"""The singularity-free Newton-Euler model "ne-quat" through the Python API (docs/design.md
section 7); the Rust tests check its order, conservation and the singular band in depth."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fastrotor as fr

PAPER = fr.Vehicle.preset("paper")


def _pitch_up(eta2: float, rate: float) -> np.ndarray:
    q0 = np.zeros(12)
    q0[4], q0[10] = eta2, rate
    return q0


def test_ne_quat_flies_through_pitch_90_where_ne_raises():
    steps, dt = 60, 0.01
    u = np.full((steps, 4), PAPER.hover_speed)
    q0 = _pitch_up(1.3, 2.0)
    t = np.arange(steps + 1) * dt
    # N-E stops at the singularity (NaN from there with on_error="nan"), or, where a step
    # straddles it with no sample near, leaves the exact solution.
    ne = fr.Simulator(PAPER, model="ne", scheme="ode4", dt=dt, kernel="reference").rollout(q0, u, on_error="nan")
    assert np.isnan(ne).any() or np.abs(ne[:, 4] - (1.3 + 2.0 * t)).max() > 0.1
    q = fr.Simulator(PAPER, model="ne-quat", scheme="ode4", dt=dt).rollout(q0, u)
    # A rotation about the pitch axis at a constant rate: eta2 continues past pi/2, roll and
    # yaw stay 0 (no fold-back to pi - eta2 with roll and yaw jumping by pi).
    np.testing.assert_allclose(q[:, 4], 1.3 + 2.0 * t, atol=1e-9)
    np.testing.assert_allclose(q[:, [3, 5]], 0.0, atol=1e-9)
    assert q[-1, 4] > math.pi / 2 + 0.5
    assert np.isfinite(q).all()


def test_ne_quat_agrees_with_ne_away_from_the_singularity():
    q0 = np.array([0.1, -0.2, 0.3, 0.3, -0.2, 0.5, 0.4, -0.3, 0.2, 0.5, -0.4, 0.3])
    u = fr.Sinusoid(offset=[470.0, 480.0, 476.0, 474.0], amplitude=3.0, omega=2.0)
    diffs = []
    for dt in (0.02, 0.01):
        steps = round(0.5 / dt)
        runs = {
            m: fr.Simulator(PAPER, model=m, scheme="ode3", dt=dt, kernel="reference").rollout(q0, u, steps)
            for m in ("ne", "ne-quat")
        }
        diffs.append(np.abs(runs["ne"] - runs["ne-quat"]).max())
    assert diffs[0] < 1e-3
    assert 2.5 < math.log2(diffs[0] / diffs[1]) < 3.5, diffs


def _supported(kernel: str) -> bool:
    try:
        fr.Simulator(PAPER, kernel=kernel)
    except ValueError:
        return False
    return True


FAST = [k for k in ("avx2", "avx512") if _supported(k)]


@pytest.mark.skipif(not FAST, reason="no fast kernel on this CPU")
def test_ne_quat_runs_on_the_fast_kernels():
    """The fast kernels integrate ne-quat too: to rounding as the reference path, through the
    singularity, with and without effects; bit-identical between kernels."""
    assert fr.Simulator(PAPER, model="ne-quat").kernel == FAST[-1]
    q0 = np.stack([_pitch_up(1.3, 2.0), _pitch_up(0.2, -0.5), _pitch_up(-1.0, -3.0)])
    u = fr.Sinusoid(offset=[470.0, 480.0, 476.0, 474.0], amplitude=3.0, omega=2.0)
    base = PAPER.replace(motor=fr.Motor(time_constant=0.03), drag=fr.Drag(linear=(0.2, 0.2, 0.3), rotor=(2e-4, 1e-4)))
    for veh, kwargs in ((PAPER, {}), (base, {"wind": (2.0, -1.0, 0.0), "return_rotor_speeds": True})):
        ref = fr.Simulator(veh, model="ne-quat", scheme="ode4", kernel="reference").rollout(q0, u, 80, **kwargs)
        previous = None
        for kernel in FAST:
            got = fr.Simulator(veh, model="ne-quat", scheme="ode4", kernel=kernel).rollout(q0, u, 80, **kwargs)
            for g, r in zip(got if kwargs else (got,), ref if kwargs else (ref,)):
                # Rounding only, amplified near pitch 90 deg where eta_dot grows as 1 / distance.
                np.testing.assert_allclose(g, r, rtol=1e-7, atol=1e-9)
            first = got[0] if kwargs else got
            assert np.isfinite(first).all() and first[0, -1, 4] > math.pi / 2
            if previous is not None:
                assert np.array_equal(previous, first)
            previous = first


def test_ne_quat_is_not_a_closed_loop_plant_yet():
    with pytest.raises(ValueError, match="plant"):
        fr.ClosedLoop(PAPER, plant="ne-quat")


def test_ne_quat_with_every_effect_agrees_with_ne():
    """Motors, drag and a per-trajectory wind with per-trajectory vehicles: ne-quat runs them
    (on the reference path, its only engine) and agrees with N-E away from the singularity;
    through pitch = 90 deg it flies on with them."""
    motor = fr.Motor(time_constant=0.03, speed_min=0.0, speed_max=900.0)
    drag = fr.Drag(linear=(0.25, 0.2, 0.3), parasitic=(0.01, 0.012, 0.02), rotor=(2e-4, 1e-4))
    base = PAPER.replace(motor=motor, drag=drag)
    vb = fr.VehicleBatch.around(base, 3, mass=[1.1, 1.2, 1.3], motor_time_constant=[0.02, 0.03, 0.05])
    rng = np.random.default_rng(11)
    steps, dt = 300, 1e-3
    q0 = rng.uniform(-0.2, 0.2, (3, 12))
    u = rng.uniform(460.0, 490.0, (3, steps, 4))
    wind = rng.uniform(-3.0, 3.0, (3, steps, 3))
    runs = {
        m: fr.Simulator(base, model=m, scheme="ode4", dt=dt, rotor_acceleration=True).rollout(
            q0, u, vehicles=vb, wind=wind, return_rotor_speeds=True
        )
        for m in ("ne", "ne-quat")
    }
    (qn, un), (qq, uq) = runs["ne"], runs["ne-quat"]
    np.testing.assert_allclose(qq, qn, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(uq, un, rtol=1e-12)
    out = np.empty_like(qq)
    again, _ = fr.Simulator(base, model="ne-quat", scheme="ode4", dt=dt, rotor_acceleration=True).rollout(
        q0, u, vehicles=vb, wind=wind, return_rotor_speeds=True, out=out
    )
    assert again is out and np.array_equal(out, qq)
    hover = np.full((80, 4), base.hover_speed)
    q = fr.Simulator(base, model="ne-quat", scheme="ode4", dt=0.01).rollout(
        _pitch_up(1.2, 3.0), hover, wind=(2.0, 0.0, 0.0)
    )
    assert np.isfinite(q).all() and q[-1, 4] > math.pi / 2 + 0.5
