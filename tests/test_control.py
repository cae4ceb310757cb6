"""The tracking controller (`fastrotor.control`): inversions, allocation, tracking, the designed
error dynamics, margins, batches, references, errors, the MuJoCo closed loop and the CLI.

Reference values come from closed forms written here (the N-E inversion, the sampled linear
error dynamics, the allocation matrix), never from the controller itself.
"""

import json
import math

import numpy as np
import pytest

import fastrotor as fr
import fastrotor.cli
from fastrotor import control as fc

VEH = fr.Vehicle.preset("paper")
GAINS = fc.Gains.triple_pole(1.0, 10.0, yaw=1.5)  # the experiment's nominal gains
HELIX = fc.Helix(radius=2.0, rate=1.2, climb=0.2, start=(0.0, 0.0, 1.0), yaw="tangent")
OFFSET = (0.05, -0.05, 0.05)


def on_reference(h=HELIX):
    return fc.reference_state(h, VEH, attitude_offset=OFFSET)


def skew_vehicle():
    inertia = np.array([[0.0131, 0.0007, -0.0004], [0.0007, 0.0142, 0.0009], [-0.0004, 0.0009, 0.0234]])
    return VEH.replace(inertia=inertia)


# ------------------------------------------------------------------------------- inversion


def ne_inversion(v, eta, eta_dot, a, sequence):
    """J (W a + W_dot eta_dot) + omega x J omega, from the package's W and dW/deta."""
    w = fr.w_matrix(eta, sequence=sequence)
    dw = fr.w_partials(eta, sequence=sequence)
    w_dot = np.einsum("...kij,...k->...ij", dw, eta_dot)
    omega = np.einsum("...ij,...j->...i", w, eta_dot)
    j = v.inertia
    lhs = np.einsum("ij,...j->...i", j, np.einsum("...ij,...j->...i", w, a) + np.einsum("...ij,...j->...i", w_dot, eta_dot))
    return lhs + np.cross(omega, np.einsum("ij,...j->...i", j, omega))


@pytest.mark.parametrize("sequence", fr.SEQUENCES)
def test_rel_torque_is_the_newton_euler_inversion(sequence):
    rng = np.random.default_rng(1)
    v = skew_vehicle()
    eta = rng.uniform(-1, 1, (200, 3))
    eta = eta[fr.singularity_distance(eta, sequence=sequence) > 0.2]
    eta_dot, a = rng.uniform(-1, 1, (2, len(eta), 3))
    ne = ne_inversion(v, eta, eta_dot, a, sequence)
    rel = fc.attitude_torque("rel", v, eta, eta_dot, a, sequence=sequence)
    np.testing.assert_allclose(rel, ne, rtol=1e-11, atol=1e-14)
    el = fc.attitude_torque("el", v, eta, eta_dot, a, sequence=sequence)
    assert np.max(np.abs(el - ne)) > 1e-4 * np.max(np.abs(ne))


def test_rel_on_the_ne_plant_gives_eta_ddot_cmd():
    """Continuous control, no saturation: N-E eta_ddot under the rel torque is eta_ddot_cmd."""
    rng = np.random.default_rng(2)
    v = skew_vehicle()
    eta = rng.uniform(-0.6, 0.6, (50, 3))
    eta_dot, a = rng.uniform(-1, 1, (2, 50, 3))
    torque = fc.attitude_torque("rel", v, eta, eta_dot, a)
    thrust = np.full(50, v.mass * v.gravity)
    u, sat = fc.allocate(v, thrust, torque, speed_limits=(0.0, 1e4))
    assert not sat.any()
    sim = fr.Simulator(v, model="ne", gyroscopic=False)
    q = np.zeros((50, 12))
    q[:, 3:6], q[:, 9:12] = eta, eta_dot
    eta_ddot = sim.derivative(q, u)[:, 9:12]
    np.testing.assert_allclose(eta_ddot, a, rtol=1e-9, atol=1e-10)


# ------------------------------------------------------------------------------ allocation


@pytest.mark.parametrize("kind", ["quad_plus", "quad_x", "hexa_x"])
def test_allocation_round_trips(kind):
    v = VEH.replace(rotors=fr.layout(kind, 0.25))
    rng = np.random.default_rng(3)
    thrust = v.mass * v.gravity * rng.uniform(0.7, 1.5, 100)
    torque = rng.uniform(-1, 1, (100, 3)) * np.array([0.2, 0.2, 0.02])
    u, sat = fc.allocate(v, thrust, torque, speed_limits=(0.0, 1e4))
    assert not sat.any()
    wrench = (v.allocation_matrix @ (u**2).T).T
    scale = np.maximum(thrust, np.linalg.norm(torque, axis=1))[:, None]
    assert np.max(np.abs(wrench - np.column_stack([thrust, torque])) / scale) < 1e-12
    # Saturation is counted and the speeds are clipped to the limits.
    u, sat = fc.allocate(v, np.array([0.0]), np.array([[1.0, 0.0, 0.0]]), speed_limits=(10.0, 600.0))
    assert sat[0] > 0 and u.min() >= 10.0 and u.max() <= 600.0


# -------------------------------------------------------------------------------- tracking


@pytest.mark.parametrize("comp", fc.COMPENSATIONS)
def test_every_compensation_tracks_the_helix(comp):
    # From rest at the start point (moderate gains; the start itself exceeds 0.5 rad, so the
    # run goes on through it), RMSE after the 5 s transient under 5 cm.
    q0 = np.zeros(12)
    q0[0:3] = HELIX.start
    q0[5] = HELIX.sample(0.0)["yaw"]
    loop = fc.ClosedLoop(VEH, compensation=comp, criterion=fc.Criterion(stop_on_violation=False))
    r = loop.run(q0, HELIX, fc.Gains.triple_pole(2.0, 10.0), duration=12.0)
    assert r.position_rmse < 0.05
    # From the reference state at the nominal gains: stable, and the RMSE is the records'.
    r = fc.ClosedLoop(VEH, compensation=comp).run(on_reference(), HELIX, GAINS, duration=12.0)
    assert r.stable and r.position_rmse < 0.05
    late = r.t >= 5.0 - 1e-9
    e = r.position_error[late]
    assert math.isclose(np.sqrt(np.mean(np.sum(e * e, axis=1))), r.position_rmse, rel_tol=1e-12)
    assert r.q.shape == (r.t.size, 12) and r.u.shape == (r.t.size, 4)


def predicted_error(e0, pid, period, samples):
    """Sampled linear error dynamics of the design: the output held over the period,
    e'' = -a_k, a_k = kp e_k + ki I_k + kd e'_k, I_{k+1} = I_k + T e_k."""
    e, ed, i = np.array(e0, float), np.zeros(3), np.zeros(3)
    out = [e.copy()]
    for _ in range(samples):
        a = pid.kp * e + pid.ki * i + pid.kd * ed
        i = i + period * e
        e = e + period * ed - 0.5 * period**2 * a
        ed = ed - period * a
        out.append(e.copy())
    return np.array(out)


def test_rel_attitude_error_obeys_the_designed_linear_dynamics():
    hover = fc.Hover(position=(0, 0, 1), yaw=0.0)
    gains = fc.Gains(fc.PID(0, 0, 0), fc.PID.triple_pole(8.0))  # no position feedback: level target
    q0 = np.zeros(12)
    q0[2] = 1.0
    q0[3:6] = (0.15, -0.1, 0.01)
    dev = {}
    for comp in ("rel", "el"):
        loop = fc.ClosedLoop(VEH, compensation=comp)
        r = loop.run(q0, hover, gains, duration=2.0)
        assert r.saturated_samples == 0
        pred = predicted_error(-q0[3:6], gains.attitude, loop.period, r.t.size - 1)
        meas = r.attitude_error
        norm_m, norm_p = np.linalg.norm(meas, axis=1), np.linalg.norm(pred, axis=1)
        checks = [np.argmin(np.abs(r.t - t)) for t in (0.1, 0.2, 0.4, 0.8)]
        decay = np.abs(norm_m[checks] - norm_p[checks]) / norm_p[checks]
        if comp == "rel":
            assert np.all(decay < 0.05), decay
        dev[comp] = np.max(np.linalg.norm(meas - pred, axis=1)) / norm_p[0]
    assert dev["rel"] < 1e-2
    assert dev["el"] > 5 * dev["rel"]


# --------------------------------------------------------------------------------- margins


@pytest.mark.parametrize("scaling", fc.SCALINGS)
@pytest.mark.parametrize("comp", fc.COMPENSATIONS)
def test_gain_sweep_is_monotone_at_the_margin(comp, scaling):
    loop = fc.ClosedLoop(VEH, compensation=comp)
    q0 = on_reference()
    m = loop.margin(q0, HELIX, GAINS, scaling=scaling, duration=10.0, rel_tol=5e-3)
    assert 1.0 < m.margin < m.unstable < math.inf
    assert m.unstable / m.margin - 1 <= 5e-3
    at = lambda s: loop.run(q0, HELIX, fc._scale(GAINS, scaling, s), duration=10.0, record_every=None)  # noqa: E731
    assert at(0.95 * m.margin).stable
    assert not at(1.05 * m.margin).stable


def test_batch_equals_one_by_one():
    loop = fc.ClosedLoop(VEH, compensation="el")
    q0 = on_reference()
    gains = [GAINS.scaled(attitude=s) for s in (0.5, 1.0, 3.0, 30.0, 80.0)] + [GAINS.scaled(ki=50.0)]
    batch = loop.run_batch(q0, HELIX, gains, duration=6.0, record_every=5, threads=2)
    assert any(r.stable for r in batch) and not all(r.stable for r in batch)
    for g, b in zip(gains, batch):
        one = loop.run(q0, HELIX, g, duration=6.0, record_every=5)
        assert one.summary() == b.summary() or json.dumps(one.summary()) == json.dumps(b.summary())
        for f in ("t", "q", "u", "attitude_error", "eta_ref", "p_ref"):
            assert np.array_equal(getattr(one, f), getattr(b, f), equal_nan=True), f


def test_a_diverging_trajectory_is_reported_not_raised():
    loop = fc.ClosedLoop(VEH, compensation="el")
    r = loop.run(on_reference(), HELIX, GAINS.scaled(ki=50.0), duration=4.0)
    assert not r.stable and r.status in ("attitude_limit", "saturated", "non_finite", "singularity")
    assert r.violation_time is not None and r.violation_time < 4.0
    finite = np.all(np.isfinite(r.q), axis=1)
    np.testing.assert_array_equal(finite, r.t <= r.violation_time)  # NaN rows after the stop
    # Going on through the violation, it still reports the first one.
    go_on = loop.run(on_reference(), HELIX, GAINS.scaled(ki=50.0), duration=4.0, criterion=fc.Criterion(stop_on_violation=False))
    assert go_on.status == r.status and go_on.violation_time == r.violation_time
    assert go_on.control_samples > r.control_samples


def test_control_session_drives_an_external_plant():
    """The session a Python-stepped plant uses gives the Rust closed loop's trajectory, here
    with the N-E plant stepped one control period at a time by fastrotor.Simulator."""
    loop = fc.ClosedLoop(VEH, compensation="rel")
    q0 = on_reference()
    steps = loop.steps_for(3.0)
    ref = loop.run(q0, HELIX, GAINS, steps=steps)
    sim = fr.Simulator(VEH, model="ne", dt=loop.dt)
    sess = loop.session(q0, HELIX, GAINS, steps=steps)
    q = q0
    for _ in range(steps // loop.control_every):
        u = sess.update(q)
        q = sim.rollout(q, np.tile(u, (loop.control_every, 1)))[-1]
    sess.update(q)
    got = sess.result()
    assert got.status == ref.status
    np.testing.assert_allclose(got.q, ref.q, atol=1e-9)
    np.testing.assert_allclose(got.u, ref.u, rtol=1e-9)


# ------------------------------------------------------------------------------ references


def test_references_sample_and_initial_state():
    s = HELIX.sample(np.array([0.0, 1.0]))
    np.testing.assert_allclose(s["p"][0], HELIX.start)
    h = 1e-5
    p = HELIX.sample(np.array([1.0 - h, 1.0 + h]))
    np.testing.assert_allclose((p["p"][1] - p["p"][0]) / (2 * h), s["v"][1], atol=1e-8)
    np.testing.assert_allclose((p["a"][1] - p["a"][0]) / (2 * h), s["jerk"][1], atol=1e-8)
    assert math.isclose(s["yaw"][1], math.atan2(s["v"][1][1], s["v"][1][0]), abs_tol=1e-12)
    held = fc.Helix(yaw="held", yaw0=0.3).sample(2.0)
    assert held["yaw"] == 0.3 and held["yaw_rate"] == 0.0
    step = fc.Step(start=(0, 0, 0), end=(1, 2, 3), time=1.0, yaw_end=0.5)
    assert step.sample(0.5)["p"].tolist() == [0, 0, 0] and step.sample(1.0)["yaw"] == 0.5
    samp = fc.SampledTrajectory(p=[[0, 0, 0], [1, 0, 0]], dt=0.5, yaw=[0.0, 1.0])
    assert samp.sample(0.25)["p"][0] == 0.5 and samp.sample(9.0)["yaw"] == 1.0
    # On the reference: position, velocity, and the attitude whose thrust axis gives p_ddot.
    q = fc.reference_state(HELIX, VEH)
    r = fr.rotation_matrix(q[3:6], sequence="zyx")
    need = s["a"][0] + [0, 0, VEH.gravity]
    np.testing.assert_allclose(r[:, 2], need / np.linalg.norm(need), atol=1e-14)
    np.testing.assert_allclose(q[6:9], s["v"][0])
    # ... and that attitude's rate: the tangent yaw turns at the helix rate, roll stays put.
    np.testing.assert_allclose(q[9:12], [0.0, 0.0, HELIX.rate], atol=1e-6)


def test_sampled_reference_is_tracked_like_the_analytic_one():
    t = np.arange(0, 12.001, 0.01)
    s = HELIX.sample(t)
    samp = fc.SampledTrajectory(
        p=s["p"], v=s["v"], a=s["a"], jerk=s["jerk"], snap=s["snap"], yaw=s["yaw"], yaw_rate=s["yaw_rate"], dt=0.01
    )
    loop = fc.ClosedLoop(VEH)
    a = loop.run(on_reference(), HELIX, GAINS, duration=10.0, record_every=None)
    b = loop.run(on_reference(), samp, GAINS, duration=10.0, record_every=None)
    assert b.stable and abs(a.position_rmse - b.position_rmse) < 1e-3


# -------------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "make, exc, word",
    [
        (lambda: fc.ClosedLoop(VEH, compensation="ne"), ValueError, "compensation"),
        (lambda: fc.ClosedLoop(VEH, plant="simscape"), ValueError, "plant"),
        (lambda: fc.ClosedLoop("paper"), TypeError, "vehicle"),
        (lambda: fc.ClosedLoop(VEH, control_every=0), ValueError, "control_every"),
        (lambda: fc.ClosedLoop(VEH, dt=-1.0), ValueError, "dt"),
        (lambda: fc.ClosedLoop(VEH, speed_limits=(100.0, 10.0)), ValueError, "u_max"),
        (lambda: fc.ClosedLoop(VEH, speed_limits=(1, 2, 3)), ValueError, "speed_limits"),
        (lambda: fc.ClosedLoop(VEH, max_tilt=2.0), ValueError, "max_tilt"),
        (lambda: fc.ClosedLoop(VEH, criterion=fc.Criterion(max_attitude_error=0.0)), ValueError, "max_attitude_error"),
        (lambda: fc.ClosedLoop(VEH, criterion="strict"), TypeError, "criterion"),
        (lambda: fc.ClosedLoop(VEH, sequence="abc"), ValueError, "sequence"),
        (lambda: fc.ClosedLoop(VEH.replace(rotors=fr.layout("quad_plus", 0.2)[:3])), ValueError, "vehicle.rotors"),
        (lambda: fc.ClosedLoop(VEH).run(np.zeros(11), HELIX, GAINS, duration=1.0), ValueError, "q0"),
        (lambda: fc.ClosedLoop(VEH).run(np.zeros(12), "helix", GAINS, duration=1.0), TypeError, "reference"),
        (lambda: fc.ClosedLoop(VEH).run(np.zeros(12), HELIX, {"kp": 1}, duration=1.0), TypeError, "gains"),
        (lambda: fc.ClosedLoop(VEH).run(np.zeros(12), HELIX, GAINS, duration=1.0005), ValueError, "duration"),
        (lambda: fc.ClosedLoop(VEH).run(np.zeros(12), HELIX, GAINS, steps=3), ValueError, "steps"),
        (lambda: fc.ClosedLoop(VEH).run(np.zeros(12), HELIX, GAINS), ValueError, "duration"),
        (lambda: fc.ClosedLoop(VEH).run(np.zeros(12), HELIX, GAINS, duration=1.0, record_every=3), ValueError, "record_every"),
        (lambda: fc.ClosedLoop(VEH).run_batch(np.zeros(12), HELIX, GAINS, duration=1.0), TypeError, "gains"),
        (lambda: fc.ClosedLoop(VEH).run_batch(np.zeros(12), HELIX, [GAINS, 3], duration=1.0), TypeError, "gains[1]"),
        (lambda: fc.ClosedLoop(VEH).margin(np.zeros(12), HELIX, GAINS, scaling="kd", duration=1.0), ValueError, "scaling"),
        (lambda: fc.ClosedLoop(VEH).margin(np.zeros(12), HELIX, GAINS, duration=1.0, growth=1.0), ValueError, "growth"),
        (lambda: fc.PID(kp=-1, ki=0, kd=0), ValueError, "PID.kp"),
        (lambda: fc.PID(kp=[1, 2], ki=0, kd=0), ValueError, "PID.kp"),
        (lambda: fc.PID(kp="x", ki=0, kd=0), TypeError, "PID.kp"),
        (lambda: fc.Gains(fc.PID(1, 1, 1), (1, 1, 1)), TypeError, "Gains.attitude"),
        (lambda: fc.Helix(radius=-1.0), ValueError, "radius"),
        (lambda: fc.Helix(radius=0.0, yaw="tangent"), ValueError, "yaw"),
        (lambda: fc.Helix(yaw="up"), ValueError, "yaw"),
        (lambda: fc.Helix(start=(0, 0)), ValueError, "start"),
        (lambda: fc.Hover(position=(0, 0, np.nan)), ValueError, "position"),
        (lambda: fc.SampledTrajectory(p=np.zeros((4, 3)), dt=0.0), ValueError, "dt"),
        (lambda: fc.SampledTrajectory(p=np.zeros((4, 3)), v=np.zeros((3, 3)), dt=0.1), ValueError, "v"),
        (lambda: fc.SampledTrajectory(p=np.zeros((4, 2)), dt=0.1), ValueError, "p"),
        (lambda: fc.allocate(VEH, np.ones(2), np.zeros((3, 3))), ValueError, "torque"),
        (lambda: fc.attitude_torque("literature", VEH, np.zeros(3), np.zeros(3), np.zeros(3)), ValueError, "compensation"),
    ],
)
def test_bad_inputs_name_the_argument(make, exc, word):
    with pytest.raises(exc, match=word.replace("[", r"\[").replace("]", r"\]")):
        make()


# ---------------------------------------------------------------------------------- MuJoCo


def test_mujoco_plant_tracks_and_agrees_with_ne():
    pytest.importorskip("mujoco")
    q0 = on_reference()
    ne = fc.ClosedLoop(VEH, compensation="rel").run(q0, HELIX, GAINS, duration=8.0)
    mj = fc.ClosedLoop(VEH, plant="mujoco", compensation="rel").run(q0, HELIX, GAINS, duration=8.0)
    assert mj.stable and mj.position_rmse < 0.05
    assert np.max(np.abs(mj.q[:, 0:3] - ne.q[:, 0:3])) < 0.02
    assert mj.extra["max_rotor_speed_deviation"] < 0.05
    # A diverging MuJoCo run is reported, not raised.
    bad = fc.ClosedLoop(VEH, plant="mujoco", compensation="el").run(q0, HELIX, GAINS.scaled(ki=50.0), duration=2.0)
    assert not bad.stable


# ------------------------------------------------------------------------------ experiment


def test_cli_quick_writes_results(tmp_path, capsys):
    (tmp_path / "results.json").write_text(json.dumps({"other": {"kept": True}}))
    rc = fr.cli.main(["control", "--quick", "--plants", "ne", "--out", str(tmp_path)])
    assert rc == 0
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["other"] == {"kept": True}
    c = data["control"]
    for comp in fc.COMPENSATIONS:
        assert c["tracking_rmse"]["ne"][comp] < 0.05
        assert c["margins"]["ne"][comp] > 1.0 and c["margins_ki"]["ne"][comp] > 1.0
    assert set(c["margin_ratio"]["ne"]) == {"attitude", "ki"}
    for name in c["figures"]:
        assert (tmp_path / name).stat().st_size > 10_000
    assert "margin" in capsys.readouterr().out
