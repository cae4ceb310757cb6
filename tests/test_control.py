# mypy: disable-error-code="arg-type, list-item"
# (the bad-input table passes values of the wrong type on purpose)
"""The tracking controller's Python face (`fastrotor.control`): one smoke test per binding
(the physics is tested in Rust), the session for Python-stepped plants, references, bad inputs
and the MuJoCo closed loop. The experiment of ``fastrotor control`` is in test_experiments.py and test_experiment_runs.py.

Reference values come from closed forms written here (the N-E inversion, the allocation
matrix), never from the controller itself.
"""

import json
import math

import numpy as np
import pytest

import fastrotor as fr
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


# --------------------------------------------------------------------- bindings (smoke)
# The physics of the controller (inversions for every sequence, allocation on every layout,
# tracking with every compensation, the designed error dynamics, monotone margins, batches,
# divergence) is tested in Rust (crates/dynamics/tests/control.rs); here one smoke test per
# binding checks that Python passes its arguments and reads the results correctly.


def ne_inversion(v, eta, eta_dot, a, sequence):
    """J (W a + W_dot eta_dot) + omega x J omega, from the package's W and dW/deta."""
    w = fr.w_matrix(eta, sequence=sequence)
    dw = fr.w_partials(eta, sequence=sequence)
    w_dot = np.einsum("...kij,...k->...ij", dw, eta_dot)
    omega = np.einsum("...ij,...j->...i", w, eta_dot)
    j = v.inertia
    lhs = np.einsum(
        "ij,...j->...i", j, np.einsum("...ij,...j->...i", w, a) + np.einsum("...ij,...j->...i", w_dot, eta_dot)
    )
    return lhs + np.cross(omega, np.einsum("ij,...j->...i", j, omega))


def test_attitude_torque_binding():
    # A non-default sequence, a skewed inertia and broadcast shapes (..., 3): (4, 1, 3) x (5, 3).
    rng = np.random.default_rng(1)
    v = skew_vehicle()
    eta = rng.uniform(-0.5, 0.5, (4, 1, 3))
    eta_dot, a = rng.uniform(-1, 1, (2, 5, 3))
    rel = fc.attitude_torque("rel", v, eta, eta_dot, a, sequence="xzy")
    assert rel.shape == (4, 5, 3)
    e, ed, aa = np.broadcast_arrays(eta, eta_dot, a)
    np.testing.assert_allclose(rel, ne_inversion(v, e, ed, aa, "xzy"), rtol=1e-11, atol=1e-14)
    el = fc.attitude_torque("EL", v, eta, eta_dot, a, sequence="xzy")
    assert np.max(np.abs(el - rel)) > 1e-4 * np.max(np.abs(rel))


def test_allocate_binding():
    v = VEH.replace(rotors=fr.layout("hexa_x", 0.25))  # six rotors: the pseudo-inverse path
    rng = np.random.default_rng(3)
    thrust = v.mass * v.gravity * rng.uniform(0.7, 1.5, (2, 5))
    torque = rng.uniform(-1, 1, (2, 5, 3)) * np.array([0.2, 0.2, 0.02])
    u, sat = fc.allocate(v, thrust, torque, speed_limits=(0.0, 1e4))
    assert u.shape == (2, 5, 6) and sat.shape == (2, 5) and not sat.any()
    wrench = np.einsum("ij,...j->...i", v.allocation_matrix, u**2)
    np.testing.assert_allclose(
        wrench, np.concatenate([thrust[..., None], torque], axis=-1), rtol=0, atol=1e-12 * thrust.max()
    )
    # Saturation is counted and the speeds are clipped to the limits.
    u, sat = fc.allocate(v, np.array([0.0]), np.array([[1.0, 0.0, 0.0]]), speed_limits=(10.0, 600.0))
    assert sat[0] > 0 and u.min() >= 10.0 and u.max() <= 600.0


def test_closed_loop_run_binding():
    loop = fc.ClosedLoop(VEH, compensation="rel")
    r = loop.run(on_reference(), HELIX, GAINS, duration=8.0)
    assert r.stable and r.violation_time is None and r.position_rmse < 0.05
    assert r.t.shape == (r.control_samples,) and r.q.shape == (r.t.size, 12) and r.u.shape == (r.t.size, 4)
    np.testing.assert_allclose(np.diff(r.t), loop.period, rtol=1e-9)
    # The summary's RMSE is the records' after the transient.
    late = r.t >= loop.transient - 1e-9
    e = r.position_error[late]
    assert math.isclose(np.sqrt(np.mean(np.sum(e * e, axis=1))), r.position_rmse, rel_tol=1e-12)
    s = r.summary()
    assert s["stable"] is True and s["position_rmse"] == r.position_rmse
    # Fewer records, the same run.
    every = loop.run(on_reference(), HELIX, GAINS, duration=8.0, record_every=4)
    np.testing.assert_array_equal(every.q, r.q[::4])
    bare = loop.run(on_reference(), HELIX, GAINS, duration=8.0, record_every=None)
    assert bare.t is None and bare.q is None and bare.position_rmse == r.position_rmse


def test_margin_binding():
    loop = fc.ClosedLoop(VEH, compensation="el")
    q0 = on_reference()
    m = loop.margin(q0, HELIX, GAINS, scaling="ki", duration=6.0, rel_tol=1e-2)
    assert 1.0 < m.margin < m.unstable < math.inf and m.unstable / m.margin - 1 <= 1e-2
    assert m.scaling == "ki" and m.evaluations >= m.batches >= 1 and m.monotone
    assert m.to_dict()["unstable"] == m.unstable
    # The reported scales are the ones the search ran: stable at the margin, not at the bound.
    at = lambda s: loop.run(q0, HELIX, GAINS.scaled(ki=s), duration=6.0, record_every=None)  # noqa: E731
    assert at(m.margin).stable
    assert not at(m.unstable).stable


def test_batch_equals_one_by_one():
    loop = fc.ClosedLoop(VEH, compensation="el")
    q0 = on_reference()
    gains = [GAINS, GAINS.scaled(attitude=80.0), GAINS.scaled(ki=50.0)]
    batch = loop.run_batch(q0, HELIX, gains, duration=4.0, record_every=5, threads=2)
    assert [r.stable for r in batch] == [True, False, False]
    for g, b in zip(gains, batch):
        one = loop.run(q0, HELIX, g, duration=4.0, record_every=5)
        assert json.dumps(one.summary()) == json.dumps(b.summary())
        for f in ("t", "q", "u", "attitude_error", "eta_ref", "p_ref"):
            assert np.array_equal(getattr(one, f), getattr(b, f), equal_nan=True), f
    # A diverging trajectory is reported, not raised, with NaN records after its stop.
    r = batch[2]
    assert r.status in ("attitude_limit", "saturated", "non_finite", "singularity")
    assert r.violation_time is not None and r.violation_time < 4.0
    np.testing.assert_array_equal(np.all(np.isfinite(r.q), axis=1), r.t <= r.violation_time)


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
        (
            lambda: fc.ClosedLoop(VEH).run(np.zeros(12), HELIX, GAINS, duration=1.0, record_every=3),
            ValueError,
            "record_every",
        ),
        (lambda: fc.ClosedLoop(VEH).run_batch(np.zeros(12), HELIX, GAINS, duration=1.0), TypeError, "gains"),
        (lambda: fc.ClosedLoop(VEH).run_batch(np.zeros(12), HELIX, [GAINS, 3], duration=1.0), TypeError, "gains[1]"),
        (
            lambda: fc.ClosedLoop(VEH).margin(np.zeros(12), HELIX, GAINS, scaling="kd", duration=1.0),
            ValueError,
            "scaling",
        ),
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
        (
            lambda: fc.attitude_torque("literature", VEH, np.zeros(3), np.zeros(3), np.zeros(3)),
            ValueError,
            "compensation",
        ),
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


def test_mujoco_side_by_side_equals_one_by_one():
    pytest.importorskip("mujoco")
    q0 = on_reference()
    loops = {c: fc.ClosedLoop(VEH, plant="mujoco", compensation=c) for c in ("el", "rel")}
    tilted = fc.Helix(radius=2.0, rate=1.8, climb=0.0, start=(0.0, 0.0, 1.0), yaw="held")
    jobs = [
        fc.Job(loops["rel"], q0, HELIX, GAINS),
        fc.Job(loops["el"], fc.reference_state(tilted, VEH), tilted, GAINS),
        fc.Job(loops["el"], q0, HELIX, GAINS.scaled(ki=50.0)),  # diverges, stops early
    ]
    together = fc.run_together(jobs, steps=3000, record_every=5)
    assert [r.stable for r in together] == [True, True, False]
    for j, r in zip(jobs, together):
        one = j.loop.run(j.q0, j.reference, j.gains, steps=3000, record_every=5)
        assert one.status == r.status and one.violation_time == r.violation_time
        np.testing.assert_allclose(r.q, one.q, rtol=0, atol=1e-12, equal_nan=True)
        assert r.extra["max_rotor_speed_deviation"] == pytest.approx(one.extra["max_rotor_speed_deviation"], abs=1e-12)
    # ClosedLoop.run_batch on MuJoCo flies side by side too.
    batch = loops["rel"].run_batch(q0, HELIX, [GAINS, GAINS.scaled(ki=50.0)], steps=3000)
    assert [r.stable for r in batch] == [True, False]
    other = fc.ClosedLoop(VEH.replace(mass=1.3), plant="mujoco")
    with pytest.raises(ValueError, match="share the vehicle"):
        fc.run_together([jobs[0], fc.Job(other, q0, HELIX, GAINS)], steps=10)
    with pytest.raises(TypeError, match="jobs"):
        fc.run_together(jobs[0], steps=10)


def test_mujoco_side_by_side_per_job_steps_and_threads():
    """run_together with one step count per job: each job flies its own length, equal to its
    run alone (a job of 0 steps is its start); the MuJoCo batch's rollout threads (GIL released,
    MuJoCo's pool) change nothing in the results; bad counts are named."""
    pytest.importorskip("mujoco")
    from fastrotor import mujoco as fm

    q0 = on_reference()
    loop = fc.ClosedLoop(VEH.replace(motor=fr.Motor(time_constant=0.03)), plant="mujoco", compensation="rel")
    jobs = [fc.Job(loop, q0, HELIX, GAINS.scaled(attitude=s)) for s in (1.0, 2.0, 3.0)]
    together = fc.run_together(jobs, steps=[600, 200, 0], record_every=5)
    assert [r.control_samples for r in together] == [301, 101, 1]
    for j, r, n in zip(jobs, together, (600, 200, 0)):
        one = loop.run(j.q0, j.reference, j.gains, steps=n, record_every=5)
        np.testing.assert_allclose(r.q, one.q, rtol=0, atol=1e-12)
    plant = loop._mujoco_plant()
    out = {}
    for threads in (1, 2):
        batch = fm.MujocoPlantBatch(plant, 3, threads=threads)
        assert batch.threads == threads
        batch.reset(np.stack([q0] * 3), np.full((3, 4), 480.0))
        for _ in range(50):
            q = batch.step(np.array([[480.0, 481.0, 479.0, 480.5]]) * (1.0 + 0.01 * np.arange(3))[:, None])
        out[threads] = q
    np.testing.assert_array_equal(out[1], out[2])
    assert fm.MujocoPlantBatch(plant, 1, threads=4).threads == 1
    with pytest.raises(ValueError, match="threads"):
        fm.MujocoPlantBatch(plant, 2, threads=0)
    with pytest.raises(ValueError, match="steps"):
        fc.run_together(jobs, steps=[10, 10])
    with pytest.raises(ValueError, match="steps"):
        fc.run_together(jobs, steps=[10, -2, 10])


def test_mujoco_side_by_side_carries_the_motor():
    """With a first-order motor the batch steps every copy's motor state (MujocoPlantBatch) as
    the single plant does, starting, like the Rust plant, from the hover speeds; both plants
    then fly the same closed loop to integration error (rotor-acceleration torque on the N-E
    plant), and the motor is felt (the run differs from the ideal actuators')."""
    pytest.importorskip("mujoco")
    veh = VEH.replace(motor=fr.Motor(time_constant=0.03))
    q0 = on_reference()
    loop = fc.ClosedLoop(veh, plant="mujoco", compensation="rel")
    jobs = [fc.Job(loop, q0, HELIX, GAINS), fc.Job(loop, q0, HELIX, GAINS.scaled(attitude=3.0))]
    together = fc.run_together(jobs, steps=2000, record_every=5)
    for j, r in zip(jobs, together):
        one = loop.run(j.q0, j.reference, j.gains, steps=2000, record_every=5)
        np.testing.assert_allclose(r.q, one.q, rtol=0, atol=1e-12)
        assert r.extra["max_rotor_speed_deviation"] == pytest.approx(one.extra["max_rotor_speed_deviation"], abs=1e-12)
        ne = fc.ClosedLoop(veh, compensation="rel", rotor_acceleration=True).run(
            j.q0, j.reference, j.gains, steps=2000, record_every=5
        )
        assert np.max(np.abs(r.q[:, 3:6] - ne.q[:, 3:6])) < 2e-4
    ideal = fc.ClosedLoop(VEH, plant="mujoco", compensation="rel").run(q0, HELIX, GAINS, steps=2000, record_every=5)
    assert np.max(np.abs(ideal.q[:, 3:6] - together[0].q[:, 3:6])) > 1e-3


def test_motor_lead():
    """The lead on the command (ClosedLoop(motor_lead=)): named errors without a motor or with a
    bad time constant; with a 70 ms motor it makes the commands lead the allocated speeds (the
    commanded speeds move more than without it) and the loop still tracks the helix."""
    with pytest.raises(ValueError, match="motor_lead"):
        fc.ClosedLoop(VEH, motor_lead=0.01)
    slow = VEH.replace(motor=fr.Motor(time_constant=0.07))
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="motor_lead"):
            fc.ClosedLoop(slow, motor_lead=bad)
    with pytest.raises(TypeError, match="motor_lead"):
        fc.ClosedLoop(slow, motor_lead="fast")
    q0 = on_reference()
    plain = fc.ClosedLoop(slow, compensation="rel", rotor_acceleration=True)
    lead = plain.replace(motor_lead=0.01)
    assert lead.motor_lead == 0.01 and plain.motor_lead is None
    a = plain.run(q0, HELIX, GAINS, duration=8.0)
    b = lead.run(q0, HELIX, GAINS, duration=8.0)
    assert a.stable and b.stable and b.position_rmse < 0.05
    assert np.std(np.diff(b.u, axis=0)) > 2.0 * np.std(np.diff(a.u, axis=0))


# ------------------------------------------------------------- the attitude loop alone


def test_attitude_hold_rejects_bad_angles():
    with pytest.raises(ValueError, match="attitude_hold"):
        fc.ClosedLoop(VEH, attitude_hold=(0.9, 0.0, 0.0))  # beyond max_tilt 0.8
    with pytest.raises(ValueError, match="attitude_hold"):
        fc.ClosedLoop(VEH, attitude_hold=(0.1, 0.2))
    assert fc.ClosedLoop(VEH, attitude_hold=(0.1, 0.2, 0.3)).replace(compensation="el").attitude_hold.tolist() == [
        0.1,
        0.2,
        0.3,
    ]


@pytest.mark.parametrize("hold", [(0.0, 0.0, 0.0), (0.4, -0.3, 0.5)])
def test_rel_attitude_loop_is_exactly_linear_in_the_continuous_limit(hold):
    """r-E-L's inversion makes the attitude loop eta_ddot = Kp e + Ki int(e) + Kd e_dot; its
    characteristic polynomial s^3 + kd s^2 + kp s + ki is stable iff ki < kp kd (Routh-Hurwitz),
    so with control period = step = 0.2 ms the Ki-alone margin is kp kd / ki = 9 for triple-pole
    gains (every axis), level or tilted, to 5%. E-L at the tilt is not (checked to move)."""
    q0 = np.zeros(12)
    q0[3:6] = np.add(hold, OFFSET)
    kp, ki, kd = GAINS.attitude.kp, GAINS.attitude.ki, GAINS.attitude.kd
    routh = kp * kd / ki
    np.testing.assert_allclose(routh, 9.0)
    loop = fc.ClosedLoop(VEH, compensation="rel", dt=2e-4, control_every=1, attitude_hold=hold)
    m = loop.margin(q0, fc.Hover(), GAINS, scaling="ki", duration=20.0, rel_tol=5e-3)
    assert m.margin == pytest.approx(9.0, rel=0.05)
    if any(hold):
        el = loop.replace(compensation="el").margin(q0, fc.Hover(), GAINS, scaling="ki", duration=20.0, rel_tol=5e-3)
        assert abs(el.margin / m.margin - 1) > 0.05
