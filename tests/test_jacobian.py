"""fastrotor.Simulator.jacobian / step_jacobian: the exact Jacobians (Rust, dual numbers)
against central differences of the public f64 paths (Simulator.derivative, one-step rollouts)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import fastrotor as fr

DRAG = fr.Drag(linear=(0.05, 0.05, 0.08), parasitic=(0.02, 0.02, 0.03), rotor=(2e-5, 1e-5))
MOTOR = fr.Motor(time_constant=0.03, speed_min=50.0, speed_max=900.0)


def vehicle(effects: bool, layout: str = "quad_plus") -> fr.Vehicle:
    base = fr.Vehicle.preset("paper")
    kw: dict[str, Any] = {"rotors": fr.layout(layout, 0.225)}
    if effects:
        kw |= {"drag": DRAG, "motor": MOTOR}
    return base.replace(**kw)


def f64_map(sim: fr.Simulator, step: bool, z: np.ndarray, u: np.ndarray, wind: np.ndarray) -> np.ndarray:
    """z_dot or z_next by the public f64 paths."""
    motor = not sim.vehicle.motor.is_ideal
    q = z[:12]
    speeds = z[12:] if motor else None
    if not step:
        out = sim.derivative(q, u, rotor_speeds=speeds, wind=wind)
        return np.concatenate(out) if motor else np.asarray(out)
    calm = not wind.any()
    res = sim.rollout(
        q, u[None, :], steps=1, rotor_speeds0=speeds, wind=None if calm else wind, return_rotor_speeds=motor
    )
    if motor:
        traj, us = res
        return np.concatenate([traj[1], us[1]])
    return np.asarray(res)[1]


def differences(sim: fr.Simulator, step: bool, z: np.ndarray, u: np.ndarray, wind: np.ndarray) -> np.ndarray:
    """Fourth-order central differences in [z, u]."""
    x0 = np.concatenate([z, u])
    nz = z.size
    cols = []
    for j in range(x0.size):
        h = 1e-3 * max(1.0, abs(x0[j]))

        def at(d: float, j: int = j) -> np.ndarray:
            x = x0.copy()
            x[j] += d
            return f64_map(sim, step, x[:nz], x[nz:], wind)

        cols.append((at(-2 * h) - at(2 * h) + 8 * (at(h) - at(-h))) / (12 * h))
    return np.stack(cols, axis=1)


def rows_close(got: np.ndarray, want: np.ndarray, tol: float) -> float:
    scale = np.maximum(np.abs(want).max(axis=1, keepdims=True), 1e-300)
    err = float((np.abs(got - want) / scale).max())
    assert err <= tol, err
    return err


@pytest.mark.parametrize("model", ["ne", "el", "rel", "ne-quat"])
@pytest.mark.parametrize("effects", [False, True])
def test_matches_central_differences(model: str, effects: bool) -> None:
    rng = np.random.default_rng(7)
    veh = vehicle(effects, "quad_x" if effects else "quad_plus")
    for sequence, scheme in [("zyx", "ode4"), ("xzy", "ode3"), ("zxz", "ode5")]:
        sim = fr.Simulator(veh, model=model, scheme=scheme, sequence=sequence)
        q = rng.uniform(-0.8, 0.8, 12)
        q[4] = (np.pi / 2 if sequence == "zxz" else 0.0) + rng.uniform(-1.0, 1.0)
        u = veh.hover_speed * rng.uniform(0.85, 1.15, 4)
        speeds = veh.hover_speed * rng.uniform(0.85, 1.15, 4) if effects else None
        wind = np.array([1.0, -0.5, 0.2]) if effects else np.zeros(3)
        z = q if speeds is None else np.concatenate([q, speeds])
        a, b = sim.jacobian(q, u, rotor_speeds=speeds, wind=wind)
        assert a.shape == (z.size, z.size) and b.shape == (z.size, 4)
        rows_close(np.hstack([a, b]), differences(sim, False, z, u, wind), 1e-7)
        if model == "ne-quat" and effects:
            with pytest.raises(ValueError, match="ne-quat"):
                sim.step_jacobian(q, u, rotor_speeds=speeds, wind=wind)
            continue
        ad, bd = sim.step_jacobian(q, u, rotor_speeds=speeds, wind=wind)
        rows_close(np.hstack([ad, bd]), differences(sim, True, z, u, wind), 1e-7)


def test_batched_over_leading_axes_with_broadcasting() -> None:
    sim = fr.Simulator(fr.Vehicle.preset("paper"), model="rel")
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.5, 0.5, (2, 3, 12))
    u = np.full(4, 476.0)
    a, b = sim.jacobian(q, u)
    assert a.shape == (2, 3, 12, 12) and b.shape == (2, 3, 12, 4)
    a1, b1 = sim.jacobian(q[1, 2], u)
    np.testing.assert_array_equal(a[1, 2], a1)
    np.testing.assert_array_equal(b[1, 2], b1)
    ad, bd = sim.step_jacobian(q, u)
    assert ad.shape == (2, 3, 12, 12) and bd.shape == (2, 3, 12, 4)


def test_el_and_rel_coincide_at_hover() -> None:
    veh = fr.Vehicle.preset("paper")
    u = np.full(4, veh.hover_speed)
    a_el, b_el = fr.Simulator(veh, model="el").jacobian(np.zeros(12), u)
    a_rel, b_rel = fr.Simulator(veh, model="rel").jacobian(np.zeros(12), u)
    np.testing.assert_allclose(a_el, a_rel, rtol=0, atol=1e-13)
    np.testing.assert_allclose(b_el, b_rel, rtol=0, atol=1e-13)
    # Tilted they part: the eta_ddot rows of B differ by J_R^-1 (I - W^T) dM/du.
    q = np.zeros(12)
    q[3:5] = (0.4, -0.2)
    assert (
        np.abs(fr.Simulator(veh, model="el").jacobian(q, u)[1] - fr.Simulator(veh, model="rel").jacobian(q, u)[1]).max()
        > 1e-3
    )


def test_bad_input_names_the_argument() -> None:
    sim = fr.Simulator(fr.Vehicle.preset("paper"), model="ne")
    u = np.full(4, 476.0)
    with pytest.raises(ValueError, match="q"):
        sim.jacobian(np.zeros(11), u)
    with pytest.raises(ValueError, match="u"):
        sim.jacobian(np.zeros(12), np.full(3, 476.0))
    with pytest.raises(ValueError, match="rotor_speeds"):
        sim.jacobian(np.zeros(12), u, rotor_speeds=u)
    with pytest.raises(ValueError, match=r"u\[0, 2\]"):
        sim.jacobian(np.zeros(12), [476.0, 476.0, -1.0, 476.0])
    with pytest.raises(ValueError, match="wind"):
        sim.jacobian(np.zeros(12), u, wind=[np.nan, 0, 0])
    with pytest.raises(TypeError, match="u"):
        sim.jacobian(np.zeros(12), None)
    q = np.zeros(12)
    q[4] = np.pi / 2
    with pytest.raises(ValueError, match="singular"):
        sim.jacobian(q, u)
