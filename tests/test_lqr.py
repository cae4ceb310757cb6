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


def test_tilted_trim_el_design_differs_from_rel_by_the_predicted_torque_map() -> None:
    """About steady forward flight against the drag (pitched 27 deg, W != I), N-E's and r-E-L's
    linearizations are one (the same dynamics), so are their gains and closed-loop eigenvalues;
    E-L's differs exactly by its torque map: its eta_ddot rows of B are ``J_R^-1 dM/du`` where
    r-E-L's are ``J_R^-1 W^T dM/du`` (``J_R = W^T J W``), so ``B_el - B_rel = J_R^-1 (I - W^T)
    dM/du`` (docs/design.md section 8), with ``dM/du`` built here from the rotor geometry. The
    LQR solved on that predicted E-L linearization reproduces el's gain and eigenvalues."""
    import scipy.linalg as sla

    veh = fr.Vehicle.preset("paper").replace(drag=fr.Drag(linear=(0.5, 0.5, 0.5)))
    r = np.full(4, 1.0 / veh.hover_speed**2)
    ctrl = {}
    for model in ("ne", "rel", "el"):
        t = fr.trim(veh, velocity=(12.0, 0.0, 0.0), model=model)
        ctrl[model] = fr.control.lqr(fr.Simulator(veh, model=model), t.q, t.rotor_speeds, Q, r)
    q, u = ctrl["rel"].z_trim, ctrl["rel"].u_trim
    assert np.deg2rad(20.0) < q[4] < np.deg2rad(40.0)  # pitched forward: W is far from I
    np.testing.assert_allclose(ctrl["el"].z_trim, q, rtol=0, atol=1e-9)  # no torque at the trim
    np.testing.assert_allclose(ctrl["el"].u_trim, u, rtol=1e-12)
    # rel == ne: the linearization, the gain and the closed-loop eigenvalues.
    for name in ("A", "B", "K"):
        x, y = getattr(ctrl["rel"], name), getattr(ctrl["ne"], name)
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-9 * np.abs(y).max(), err_msg=name)
    np.testing.assert_allclose(
        np.sort_complex(ctrl["rel"].eigenvalues), np.sort_complex(ctrl["ne"].eigenvalues), rtol=1e-8
    )
    # el: B's torque rows by the predicted amount, the rest as rel's.
    w = fr.kinematics.w_matrix(q[3:6])
    j_r = w.T @ veh.inertia @ w
    k, b = veh.k_thrust, veh.k_drag
    dm_du = np.array([[k * rot.position[1], -k * rot.position[0], -b * rot.spin] for rot in veh.rotors]).T * 2 * u
    predicted = ctrl["rel"].B.copy()
    predicted[9:12] += np.linalg.solve(j_r, (np.eye(3) - w.T) @ dm_du)
    np.testing.assert_allclose(ctrl["el"].A, ctrl["rel"].A, rtol=0, atol=1e-9 * np.abs(ctrl["rel"].A).max())
    np.testing.assert_allclose(ctrl["el"].B, predicted, rtol=0, atol=1e-9 * np.abs(predicted).max())
    gap = np.abs(ctrl["el"].B - ctrl["rel"].B).max() / np.abs(ctrl["rel"].B).max()
    assert gap > 0.05, gap  # a real difference at this tilt, not rounding
    # The Riccati gain on the predicted E-L linearization is el's; its eigenvalues differ from rel's.
    s = sla.solve_continuous_are(ctrl["rel"].A, predicted, Q, np.diag(r))
    k_pred = np.linalg.solve(np.diag(r), predicted.T @ s)
    np.testing.assert_allclose(ctrl["el"].K, k_pred, rtol=0, atol=1e-7 * np.abs(k_pred).max())
    eig_pred = np.sort_complex(np.linalg.eigvals(ctrl["rel"].A - predicted @ k_pred))
    np.testing.assert_allclose(np.sort_complex(ctrl["el"].eigenvalues), eig_pred, rtol=1e-6)
    eig_rel = np.sort_complex(ctrl["rel"].eigenvalues)
    assert np.abs(eig_pred - eig_rel).max() > 1e-3 * np.abs(eig_rel).max()


@pytest.mark.slow
def test_mujoco_servo_kicks_the_tilted_trim_and_motors_hold_it() -> None:
    """At the forward-flight trim (12 m/s against linear drag, pitched 27 deg) the LQR holds the
    trim on MuJoCo with first-order motors (30 ms) and with a 100x smaller rotor inertia, but not
    with ideal actuators: every new command is a speed step of MuJoCo's rotor servo whose reaction
    Jr du kicks the pitched frame (README, "Jacobians, trim and LQR")."""
    pytest.importorskip("mujoco")
    from fastrotor.mujoco import MujocoPlant

    veh = fr.Vehicle.preset("paper").replace(drag=fr.Drag(linear=(0.5, 0.5, 0.5)))
    dt, steps = 0.01, 600
    t = fr.trim(veh, velocity=(12.0, 0.0, 0.0), model="rel")
    weights = np.array([4.0] * 3 + [2.0] * 3 + [1.0] * 3 + [0.2] * 3)
    ctrl = fr.control.lqr(
        fr.Simulator(veh, model="rel", scheme="ode4", dt=dt),
        t.q,
        t.rotor_speeds,
        weights,
        np.full(4, veh.hover_speed**-2.0),
        dt=dt,
    )

    def drift(flown: fr.Vehicle) -> float:
        plant = MujocoPlant(flown, dt=dt, substeps=4)
        q = plant.reset(t.q, t.rotor_speeds)
        for k in range(steps):
            ref = t.q.copy()
            ref[0:3] += t.q[6:9] * k * dt
            q = plant.step(np.clip(ctrl.u_trim - (q - ref) @ ctrl.K.T, 0.0, 2.0 * veh.hover_speed))
        ref = t.q.copy()
        ref[0:3] += t.q[6:9] * steps * dt
        return float(np.abs(q - ref).max())

    assert drift(veh) > 0.5
    assert drift(veh.replace(rotor_inertia=veh.rotor_inertia / 100)) < 1e-4
    assert drift(veh.replace(motor=fr.Motor(time_constant=0.03))) < 1e-4
