"""Regression tests of issue 15 (reliability): one test per finding, named after it.

The inputs that once crashed or hung the interpreter run in a subprocess with a timeout and a
4 GB address-space limit, so that an abort or a hang fails the test instead of the test run.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import fastrotor as fr
from fastrotor import control as ct

V = fr.Vehicle.preset("paper")
G = ct.Gains.triple_pole()

PRELUDE = """
import numpy as np, fastrotor as fr
from fastrotor import control as ct
V = fr.Vehicle.preset("paper")
G = ct.Gains.triple_pole()
"""


def limit_memory() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


def isolated(body: str, timeout: float = 60) -> str:
    """Runs ``body`` after the prelude in a fresh interpreter; returns ``RAISED <type> <msg>`` or
    ``RETURNED``; fails on a crash or a hang."""
    code = PRELUDE + textwrap.dedent(
        f"""
        try:
            {body}
        except Exception as exc:
            print("RAISED", type(exc).__name__, exc)
        else:
            print("RETURNED")
        """
    )
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
            preexec_fn=limit_memory,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"hung for more than {timeout} s: {body}")
    assert proc.returncode == 0, f"interpreter died ({proc.returncode}): {proc.stderr[-2000:]}"
    return proc.stdout.strip()


# -- crashes and hangs -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "body",
    [
        "fr.ClosedLoop(V).run(np.zeros(12), ct.Hover(), G, steps=10**12)",
        "fr.ClosedLoop(V).run(np.zeros(12), ct.Hover(), G, steps=2**62)",
        "fr.ClosedLoop(V).run_batch(np.zeros(12), ct.Hover(), [G, G], steps=10**12, record_every=1)",
        "fr.ClosedLoop(V).run_batch(np.zeros(12), ct.Hover(), [G], steps=2**62, record_every=1)",
        "fr.ClosedLoop(V).session(np.zeros(12), ct.Hover(), G, steps=10**12)",
        "fr.ClosedLoop(V).session(np.zeros(12), ct.Hover(), G, steps=2**62)",
    ],
)
def test_closed_loop_steps_beyond_memory_raise_not_abort(body):
    out = isolated(body)
    assert out.startswith("RAISED ValueError") and "steps" in out, out
    assert "PanicException" not in out


@pytest.mark.parametrize("points", [2**40, 2**62])
def test_margin_points_beyond_memory_raise_not_abort(points):
    out = isolated(f"fr.ClosedLoop(V).margin(np.zeros(12), ct.Hover(), G, steps=400, points={points})")
    assert out.startswith("RAISED ValueError") and "points" in out, out


@pytest.mark.parametrize("rel_tol", [1e-16, 1e-300, 5e-324])
def test_margin_rel_tol_below_one_ulp_is_rejected_not_looped(rel_tol):
    out = isolated(
        f"fr.ClosedLoop(V).margin(np.zeros(12), ct.Hover(), G, steps=400, points=2, rel_tol={rel_tol!r})", timeout=30
    )
    assert out.startswith("RAISED ValueError") and "rel_tol" in out, out


def test_margin_rel_tol_at_the_minimum_terminates():
    m = fr.ClosedLoop(V).margin(np.zeros(12), ct.Hover(), G, steps=100, points=2, rel_tol=1e-12, max_scale=64.0)
    assert m.margin <= m.unstable and (m.unstable == np.inf or m.unstable / m.margin - 1 <= 1e-12)


LONG_CALLS = {
    "rollout": "fr.Simulator(V, model='ne', record='final').rollout(np.zeros(12), fr.Sinusoid(offset=476.0), "
    "steps=10**11)",
    "rollout batch": "fr.Simulator(V, model='ne', record='final').rollout(np.zeros((64, 12)), "
    "fr.Sinusoid(offset=476.0), steps=10**10, threads=2)",
    "rollout reference kernel": "fr.Simulator(V, model='rel', kernel='reference', record='final').rollout("
    "np.zeros(12), fr.Sinusoid(offset=476.0), steps=10**11)",
    "closed loop": "fr.ClosedLoop(V).run(np.zeros(12), ct.Hover(), G, steps=10**11, record_every=None)",
    "closed loop batch": "fr.ClosedLoop(V).run_batch(np.zeros(12), ct.Hover(), [G] * 4, steps=10**10)",
    "margin": "fr.ClosedLoop(V).margin(np.zeros(12), ct.Hover(), G, steps=10**9, points=2)",
}


@pytest.mark.parametrize("name", sorted(LONG_CALLS))
def test_ctrl_c_interrupts_long_calls_within_a_second(name):
    code = PRELUDE + textwrap.dedent(
        f"""
        import signal, sys, time
        # Python installs its SIGINT handler only where SIGINT is not ignored at start, and a
        # shell ignores it for the commands it starts in the background (`pytest ... &`).
        signal.signal(signal.SIGINT, signal.default_int_handler)
        print("START", flush=True)
        tic = time.perf_counter()
        try:
            {LONG_CALLS[name]}
        except KeyboardInterrupt:
            print("INTERRUPTED", time.perf_counter() - tic, flush=True)
        else:
            print("RETURNED", flush=True)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "START"
        time.sleep(0.5)
        sent = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
        waited = time.perf_counter() - sent
    finally:
        proc.kill()
    assert out.startswith("INTERRUPTED"), (out, err[-2000:])
    assert waited < 1.0 + 1.0, f"{waited:.2f} s from SIGINT to exit"  # 1 s to stop, 1 s to exit


# -- silent garbage ----------------------------------------------------------------------------

SIM = fr.Simulator(V)


@pytest.mark.parametrize(
    ("name", "call", "word"),
    [
        ("u_dot nan", lambda: SIM.derivative(np.zeros(12), np.full(4, 400.0), [np.nan, 0, 0, 0]), "u_dot"),
        ("u nan", lambda: SIM.derivative(np.zeros(12), [np.nan, 400.0, 400.0, 400.0]), "u"),
        ("rates 1e200", lambda: SIM.derivative(np.r_[np.zeros(9), 1e200, 1e200, 1e200], np.full(4, 400.0)), "q"),
        ("u 1e200", lambda: SIM.derivative(np.zeros(12), np.full(4, 1e200)), "u"),
        ("coriolis 1e200", lambda: fr.coriolis([0.1, 0.2, 0.3], [1e200, 1e200, 1e200], np.eye(3)), "eta_dot"),
        (
            "attitude_torque 1e200",
            lambda: ct.attitude_torque("rel", V, [0.1, 0.2, 0.3], [1e200] * 3, [0.0] * 3),
            "eta_dot",
        ),
        ("rotation_matrix nan", lambda: fr.rotation_matrix([np.nan, 0.0, 0.0]), "eta"),
    ],
)
def test_derivative_and_kinematics_check_outputs_not_only_inputs(name, call, word):
    with pytest.raises(ValueError, match=word):
        call()


def vehicle_with(**changes):
    fields = {
        "mass": 1.0,
        "inertia": [0.01, 0.01, 0.02],
        "rotors": fr.layout("quad_x", 0.2),
        "k_thrust": 1e-5,
        "k_drag": 1e-7,
        "rotor_inertia": 1e-5,
    }
    return fr.Vehicle(**{**fields, **changes})


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("mass", 5e-324),
        ("mass", 1e-310),
        ("mass", 1e300),
        ("inertia", [5e-324, 5e-324, 5e-324]),
        ("inertia", [1.0, 1.0, 1e-300]),
        ("k_thrust", 1e308),
        ("k_drag", 1e-320),
        ("rotor_inertia", 1e305),
        ("gravity", 1e308),
    ],
)
def test_extreme_vehicles_are_bounded_not_only_finite(field, value):
    with pytest.raises(ValueError, match=field) as info:
        vehicle_with(**{field: value})
    assert len(str(info.value)) < 300, str(info.value)


def test_layout_spins_must_be_plus_minus_one_not_truncated():
    with pytest.raises(ValueError, match=r"spins\[0\]"):
        fr.layout("quad_x", 0.2, [1.9, -1.9, 1.9, -1.9])
    with pytest.raises(TypeError, match=r"spins\[1\]"):
        fr.layout("quad_x", 0.2, [1, "x", 1, -1])
    assert [r.spin for r in fr.layout("quad_x", 0.2, [1.0, -1.0, 1, -1])] == [1, -1, 1, -1]


def test_reference_nan_time_and_fields_are_rejected_when_made():
    with pytest.raises(ValueError, match="t must be finite"):
        ct.reference_state(ct.Helix(), V, t=np.nan)
    with pytest.raises(ValueError, match="yaw"):
        ct.Hover(yaw=np.nan)
    with pytest.raises(ValueError, match="time"):
        ct.Step(start=[0, 0, 0], end=[1, 0, 0], time=np.nan)
    with pytest.raises(ValueError, match="yaw_end"):
        ct.Step(start=[0, 0, 0], end=[1, 0, 0], time=1.0, yaw_end=np.inf)


def test_failed_rollout_keeps_no_result_buffer_alive_in_a_reference_cycle():
    import gc

    sim = fr.Simulator(V, model="rel")

    def fail() -> None:
        try:
            sim.rollout(np.zeros(12), fr.Sinusoid.paper(), steps=26000)
        except fr.IntegrationError as exc:
            tb = exc.__traceback__
            while tb is not None and tb.tb_frame.f_code.co_name != "rollout":
                tb = tb.tb_next
            assert tb is not None
            # No local of the raising frame holds the result, the failures or the exception.
            held = set(tb.tb_frame.f_locals) & {"result", "failures", "err"}
            assert not held, held
            del tb
        else:
            pytest.fail("the rollout did not fail")

    fail()
    gc.collect()
    gc.disable()
    try:
        for _ in range(3):
            fail()
        # Everything the failures made (exception, traceback, frames, buffers) was freed by
        # reference counting alone: nothing is left for the cyclic collector.
        assert gc.collect() == 0
    finally:
        gc.enable()


# -- unclear errors ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "call", "word"),
    [
        ("rollout q0", lambda: SIM.rollout([[0.0] * 12, [0.0] * 11], fr.Sinusoid.paper(), steps=3), "q0"),
        ("rollout u", lambda: SIM.rollout(np.zeros(12), [[476.0] * 4, [476.0] * 3]), "u"),
        ("derivative q", lambda: SIM.derivative([[0.0] * 12, [0.0]], np.full(4, 400.0)), "q"),
        ("rotation_matrix eta", lambda: fr.rotation_matrix([[0.0] * 3, [0.0] * 2]), "eta"),
        ("vehicle inertia", lambda: vehicle_with(inertia=[[1.0, 0, 0], [0, 1.0]]), "inertia"),
    ],
)
def test_ragged_lists_name_the_argument(name, call, word):
    with pytest.raises(ValueError, match=f"{word} must be a rectangular array"):
        call()


@pytest.mark.parametrize(
    ("call", "word"),
    [
        (lambda: SIM.steps_for(np.inf), "duration"),
        (lambda: SIM.steps_for(1e308), "duration"),
        (lambda: SIM.steps_for(np.nan), "duration"),
        (lambda: SIM.steps_for(-1.0), "duration"),
        (lambda: fr.Simulator(V, dt=1e-310).steps_for(60), "duration"),
        (lambda: fr.ClosedLoop(V).steps_for(np.inf), "duration"),
        (lambda: fr.ClosedLoop(V).run(np.zeros(12), ct.Hover(), G, duration=np.inf), "duration"),
        (lambda: fr.ClosedLoop(V).run(np.zeros(12), ct.Hover(), G, duration=1e300), "duration"),
    ],
)
def test_steps_for_non_finite_or_huge_durations_raise_value_error(call, word):
    with pytest.raises(ValueError, match=word) as info:
        call()
    assert len(str(info.value)) < 200, str(info.value)


def test_out_with_wrong_dimensions_or_misaligned_names_the_problem():
    samples = SIM.times(3).size
    with pytest.raises(ValueError, match=r"out must have shape \(B, samples, 12\)"):
        SIM.rollout(np.zeros((2, 12)), fr.Sinusoid.paper(), steps=3, out=np.zeros((2 * samples, 12)))
    with pytest.raises(ValueError, match=r"out must have shape \(samples, 12\)"):
        SIM.rollout(np.zeros(12), fr.Sinusoid.paper(), steps=3, out=np.zeros(samples * 12))
    raw = np.zeros(samples * 12 * 8 + 1, dtype=np.uint8)
    misaligned = raw[1:].view(np.float64).reshape(samples, 12)
    assert misaligned.flags.c_contiguous and not misaligned.flags.aligned
    with pytest.raises(ValueError, match="misaligned"):
        SIM.rollout(np.zeros(12), fr.Sinusoid.paper(), steps=3, out=misaligned)


def test_absurd_rotor_positions_are_rejected_as_absurd_not_duplicate():
    with pytest.raises(ValueError, match=r"rotors\[1\]\.position.*magnitude") as info:
        vehicle_with(rotors=[fr.Rotor((0, 0, 0), -1), fr.Rotor((1e200, 0, 0), 1)])
    assert "distinct" not in str(info.value) and len(str(info.value)) < 300


def test_block_rmse_vehicle_index_and_rotor_spin_errors_name_the_argument():
    from fastrotor.simulator import VehicleBatch

    with pytest.raises(ValueError, match="b must have shape"):
        fr.block_rmse(np.zeros((5, 12)), np.ones(12))
    with pytest.raises(IndexError, match="b must index one of the batch's 2 vehicles"):
        VehicleBatch.around(V, 2).vehicle(5)
    with pytest.raises(TypeError, match="Rotor.spin"):
        fr.Rotor((0.1, 0, 0), spin=np.array([1, 1]))
    with pytest.raises(ValueError, match="Rotor.spin"):
        fr.Rotor((0.1, 0, 0), spin=2)


def test_messages_format_numbers():
    with pytest.raises(ValueError) as info:
        SIM.times(-(10**300))
    assert len(str(info.value)) < 120, str(info.value)
    with pytest.raises(ValueError) as info:
        vehicle_with(mass=-(10.0**300) / 3)
    assert len(str(info.value)) < 150, str(info.value)


# -- the CLI -----------------------------------------------------------------------------------


def cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "fastrotor.cli", *args], capture_output=True, text=True, timeout=600, cwd=cwd
    )


def assert_one_line_error(proc: subprocess.CompletedProcess, rc: int) -> None:
    assert proc.returncode == rc, (proc.returncode, proc.stderr[-2000:])
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fastrotor: error: "), proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("args", "rc"),
    [
        (["simulate", "--sequence", "zxz", "--duration", "1"], 1),
        (["simulate", "--dt", "0.5", "--duration", "100"], 1),
        (["simulate", "--dt", "1e-310"], 2),
        (["simulate", "--duration", "inf"], 2),
        (["simulate", "--duration", "nan"], 2),
    ],
)
def test_cli_simulate_errors_are_one_line(args, rc):
    assert_one_line_error(cli(*args), rc)


@pytest.mark.slow
def test_cli_simulate_long_duration_reports_the_unresolved_step():
    proc = cli("simulate", "--duration", "300")
    assert_one_line_error(proc, 1)
    assert "trajectory 0" in proc.stderr and "step" in proc.stderr


@pytest.mark.parametrize("command", ["reproduce", "control"])
def test_cli_bad_output_directories_fail_before_computing(command, tmp_path):
    existing = tmp_path / "file"
    existing.write_text("x")
    for out in (str(existing), "/dev/null/x", "/proc/x", "/proc", ""):
        tic = time.perf_counter()
        proc = cli(command, "--out", out, "--quick", cwd=tmp_path)
        assert_one_line_error(proc, 2)
        assert "--out" in proc.stderr
        assert time.perf_counter() - tic < 30, f"{command} --out {out!r} computed before failing"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_cli_control_with_no_plants_is_a_usage_error():
    proc = cli("control", "--plants", ",")
    assert_one_line_error(proc, 2)
    assert "--plants" in proc.stderr


def test_cli_debug_shows_the_traceback():
    proc = cli("--debug", "simulate", "--duration", "inf")
    assert proc.returncode != 0 and "Traceback" in proc.stderr


# -- the singularity-resolution criterion -----------------------------------------------------


@pytest.mark.parametrize("kernel", ["auto", "reference"])
def test_unresolved_step_near_the_singularity_is_reported_not_returned(kernel):
    sim = fr.Simulator(V, model="rel", kernel=kernel)
    with pytest.raises(fr.SingularityError, match="does not resolve") as info:
        sim.rollout(np.zeros(12), fr.Sinusoid.paper(), steps=25188)
    err = info.value
    assert isinstance(err, fr.IntegrationError)
    assert (err.trajectory, err.step) == (0, 25187) and err.time == pytest.approx(251.87)
    q = sim.rollout(np.zeros(12), fr.Sinusoid.paper(), steps=25188, on_error="nan")
    good = q[: err.step]
    assert np.isfinite(good).all() and np.isnan(q[err.step :]).all()
    assert np.abs(good[:, 3:6]).max() < 100 and np.abs(good[:, 9:12]).max() < 1e3


@pytest.mark.parametrize("kernel", ["auto", "reference"])
@pytest.mark.parametrize("model", ["ne", "el", "rel"])
@pytest.mark.parametrize("sequence", fr.SEQUENCES)
def test_two_crossings_of_the_singularity_within_one_step_are_detected(kernel, model, sequence):
    proper = sequence[0] == sequence[2]
    q0 = np.zeros(12)
    q0[4] = 0.3 if not proper else 0.3 + np.pi / 2  # 1.27 rad from the singular value
    q0[10] = 2 * np.pi / 0.01  # a full turn of the middle angle per step
    sim = fr.Simulator(V, model=model, scheme="ode1", sequence=sequence, kernel=kernel)
    with pytest.raises(fr.SingularityError) as info:
        sim.rollout(q0, np.full((1, 4), V.hover_speed))
    assert info.value.step == 1


@pytest.mark.parametrize("model", ["ne", "el", "rel"])
def test_sweep_of_pitch_rates_never_steps_across_the_singularity_unseen(model):
    rates = np.linspace(50.0, 3000.0, 300)
    q0 = np.zeros((rates.size, 12))
    q0[:, 4] = 0.3
    q0[:, 10] = rates
    for kernel in ("auto", "reference"):
        sim = fr.Simulator(V, model=model, scheme="ode1", kernel=kernel)
        q = sim.rollout(q0, np.full((1, 4), V.hover_speed), on_error="nan")
        end = q[:, -1]
        ok = np.isfinite(end).all(axis=1)
        # Every trajectory that survived its step stayed on the start's side of the singularity
        # and moved the middle angle by less than its distance from it.
        assert (np.abs(end[ok, 4] - 0.3) < np.cos(0.3)).all()
        assert (np.abs(end[ok, 4]) < np.pi / 2).all()


def test_resolution_criterion_leaves_regular_rollouts_bit_identical():
    sim = fr.Simulator(V, model="ne", scheme="ode4")
    rng = np.random.default_rng(15)
    q0 = np.zeros((40, 12))
    q0[:, 3:6] = rng.normal(0, 0.3, (40, 3))
    a = sim.rollout(q0, fr.Sinusoid.paper(), steps=500)
    ref = fr.Simulator(V, model="ne", scheme="ode4", kernel="reference")
    b = np.stack([ref.rollout(x, fr.Sinusoid.paper(), steps=500) for x in q0[:3]])
    assert np.isfinite(a).all()
    np.testing.assert_allclose(a[:3], b, rtol=1e-9, atol=1e-9)


# -- found by the fuzzing suite ----------------------------------------------------------------


def test_fuzz_found_negative_gravity_has_no_hover_speed_and_is_rejected():
    with pytest.raises(ValueError, match="gravity"):
        vehicle_with(gravity=-1.0)
    assert vehicle_with(gravity=0.0).hover_speed == 0.0


def test_fuzz_found_times_beyond_memory_raise_value_error():
    with pytest.raises(ValueError, match="steps"):
        SIM.times(10**12)
    with pytest.raises(ValueError, match="steps"):
        fr.Simulator(V, record_every=2).times(3)


def test_fuzz_found_huge_triple_poles_raise_value_error_naming_the_argument():
    for name in ("position", "attitude", "yaw"):
        with pytest.raises(ValueError, match=name):
            ct.Gains.triple_pole(**{name: 1e300})


def test_fuzz_found_rmse_of_non_finite_or_overflowing_trajectories_raises():
    with pytest.raises(ValueError, match="b must be finite"):
        fr.rmse(np.zeros((2, 3)), np.full((2, 3), np.inf))
    with pytest.raises(ValueError, match="a and b"):
        fr.rmse(np.full((2, 3), 1e300), np.full((2, 3), -1e300))


def test_fuzz_found_sinusoid_at_nan_time_raises():
    with pytest.raises(ValueError, match="t must be finite"):
        fr.Sinusoid(offset=476.0)(np.nan)
    with pytest.raises(ValueError, match="t must be finite"):
        fr.Sinusoid.paper().rate([0.0, np.inf])


def test_fuzz_found_vehicle_batch_stack_of_a_non_sequence_names_vehicles():
    from fastrotor.simulator import VehicleBatch

    with pytest.raises(TypeError, match="vehicles must be a sequence"):
        VehicleBatch.stack(3)
