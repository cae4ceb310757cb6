"""fastrotor.control.lqr: the Riccati gain on the exact linearization stabilizes the plant."""

from __future__ import annotations

import numpy as np
import pytest

import fastrotor as fr

Q = np.diag([10.0] * 3 + [5.0] * 3 + [1.0] * 3 + [0.5] * 3)


@pytest.mark.parametrize("dt", [None, 0.01])
@pytest.mark.parametrize("model", ["ne", "el", "rel"])
def test_lqr_recovers_from_a_tilt_on_the_ne_plant(model: str, dt: float | None) -> None:
    veh = fr.Vehicle.preset("paper")
    t = fr.trim(veh, model=model)
    design = fr.Simulator(veh, model=model)
    ctrl = fr.control.lqr(design, t.q, t.rotor_speeds, Q, np.full(4, 1e-4), dt=dt)
    assert ctrl.K.shape == (4, 12)
    if dt is None:
        assert ctrl.eigenvalues.real.max() < 0
    else:
        assert np.abs(ctrl.eigenvalues).max() < 1
    # Riccati: the residual of the equation it solves.
    a, b, s, k = ctrl.A, ctrl.B, ctrl.S, ctrl.K
    if dt is None:
        res = a.T @ s + s @ a - s @ b @ k + Q
    else:
        res = a.T @ s @ a - a.T @ s @ b @ k - s + Q
    assert np.abs(res).max() < 1e-6 * np.abs(s).max()
    # Flown on N-E from 0.3 rad of roll and pitch and 1 m off: back to hover.
    plant = fr.Simulator(veh, model="ne").stepper(np.array([[1.0, -1.0, 0.5, 0.3, -0.3, 0.2] + [0.0] * 6]))
    for _ in range(800):
        plant.step(np.clip(ctrl(plant.q), 0.0, 2 * veh.hover_speed))
    assert np.abs(plant.q[0]).max() < 1e-3, plant.q


def test_bad_weights_are_named() -> None:
    veh = fr.Vehicle.preset("paper")
    t = fr.trim(veh)
    sim = fr.Simulator(veh)
    with pytest.raises(ValueError, match="Q"):
        fr.control.lqr(sim, t.q, t.rotor_speeds, np.eye(11), np.eye(4))
    with pytest.raises(ValueError, match="R"):
        fr.control.lqr(sim, t.q, t.rotor_speeds, Q, np.zeros((4, 4)))
    with pytest.raises(ValueError, match="u_trim"):
        fr.control.lqr(sim, t.q, t.rotor_speeds[:3], Q, np.eye(4))
    with pytest.raises(TypeError, match="sim"):
        fr.control.lqr("rel", t.q, t.rotor_speeds, Q, np.eye(4))  # type: ignore[arg-type]
    # Q = 0 on the position: the position integrators stay marginal, no stabilizing solution
    # is needed for them... but R must still be definite; Q must be symmetric.
    asym = Q.copy()
    asym[0, 1] = 1.0
    with pytest.raises(ValueError, match="symmetric"):
        fr.control.lqr(sim, t.q, t.rotor_speeds, asym, np.eye(4))
