# mypy: disable-error-code="arg-type"
# (the tables below pass values of the wrong type on purpose)
"""Every kind of bad input raises ``TypeError`` or ``ValueError`` naming the argument (and, where
it has one, the received value); nothing crashes the interpreter.

One table: ``(id, callable, exception type, substrings that must all be in the message)``.
The nastiest inputs (sizes that overflow or exhaust memory) run in a subprocess, so that an
abort shows up as a failed test instead of killing the test run.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import fastrotor as fr

PAPER = fr.Vehicle.preset("paper")
SIM = fr.Simulator(PAPER)
Q0 = np.zeros(12)
U = np.full((5, 4), 476.0)
SIN = fr.Sinusoid(offset=476.0)
GOOD = {
    "mass": 1.0,
    "inertia": [0.01, 0.01, 0.02],
    "rotors": fr.layout("quad_x", 0.2),
    "k_thrust": 1e-5,
    "k_drag": 1e-7,
    "rotor_inertia": 1e-5,
}


def vehicle(**changes):
    return fr.Vehicle(**{**GOOD, **changes})


def q0_with(index, value):
    q = np.zeros(12)
    q[index] = value
    return q


def rollout(*args, sim=SIM, **kw):
    return lambda: sim.rollout(*args, **kw)


def speeds(value, shape=(5, 4)):
    return np.full(shape, value)


def u_inside_out():
    """A per-trajectory input that is a view into the ``out`` buffer it would be integrated
    into (read in place with the GIL released: must be refused, not raced)."""
    buf = np.full((2, 6, 12), 476.0)
    u = buf.reshape(-1)[: 2 * 5 * 4].reshape(2, 5, 4)
    return lambda: SIM.rollout(np.zeros((2, 12)), u, out=buf)


def session():
    from fastrotor import control as ct

    return fr.ClosedLoop(PAPER).session(np.zeros(12), ct.Hover(), ct.Gains.triple_pole(), steps=20)


def mppi(horizon=4, **kw):
    from fastrotor import control as ct

    return ct.MPPI(SIM, horizon, 8, fr.QuadraticCost(np.ones(12), np.ones(4), np.zeros(12)), **kw)


def batch_u_with_bad_drone():
    u = np.full((3, 5, 4), 476.0)
    u[2, 3, 1] = -1.0
    return u


CASES = [
    # -- wrong types ------------------------------------------------------------------------------
    ("dt str", lambda: fr.Simulator(PAPER, dt="0.01"), TypeError, ["dt", "'0.01'"]),
    ("dt None", lambda: fr.Simulator(PAPER, dt=None), TypeError, ["dt"]),
    ("u list of str", rollout(Q0, [["a"] * 4] * 5), TypeError, ["u"]),
    ("u str", rollout(Q0, "476"), TypeError, ["u"]),
    ("u callable", rollout(Q0, lambda t: np.ones(4)), TypeError, ["u", "Sinusoid"]),
    ("mass bool", lambda: vehicle(mass=True), TypeError, ["mass", "bool"]),
    ("mass str", lambda: vehicle(mass="1"), TypeError, ["mass"]),
    ("inertia str", lambda: vehicle(inertia="big"), TypeError, ["inertia"]),
    ("rotor not a Rotor", lambda: vehicle(rotors=[(0.1, 0.0, 0.0)] * 4), TypeError, ["rotors[0]", "Rotor"]),
    ("second rotor not a Rotor", lambda: vehicle(rotors=[fr.Rotor((0.1, 0, 0)), "rotor"]), TypeError, ["rotors[1]"]),
    ("rotors str", lambda: vehicle(rotors="xxxx"), TypeError, ["rotors"]),
    ("rotors None", lambda: vehicle(rotors=None), TypeError, ["rotors"]),
    ("rotor position str", lambda: fr.Rotor(("a", 0, 0)), TypeError, ["Rotor.position"]),
    ("vehicle not a Vehicle", lambda: fr.Simulator("paper"), TypeError, ["vehicle"]),
    ("model not str", lambda: fr.Simulator(PAPER, model=1), TypeError, ["model"]),
    ("sequence not str", lambda: fr.Simulator(PAPER, sequence=321), TypeError, ["sequence"]),
    ("gyroscopic int", lambda: fr.Simulator(PAPER, gyroscopic=1), TypeError, ["gyroscopic"]),
    (
        "rotor_acceleration str",
        lambda: fr.Simulator(PAPER, rotor_acceleration="yes"),
        TypeError,
        ["rotor_acceleration"],
    ),
    ("steps float", rollout(Q0, SIN, steps=3.0), TypeError, ["steps", "float"]),
    ("threads float", rollout(Q0, U, threads=1.5), TypeError, ["threads"]),
    ("record_every float", lambda: fr.Simulator(PAPER, record_every=2.0), TypeError, ["record_every"]),
    ("q0 str", rollout("zeros", U), TypeError, ["q0"]),
    ("Sinusoid str", lambda: fr.Sinusoid(offset="476"), TypeError, ["Sinusoid.offset"]),
    ("preset not str", lambda: fr.Vehicle.preset(1), TypeError, ["name"]),
    ("layout arm str", lambda: fr.layout("quad_x", "0.2"), TypeError, ["arm_length"]),
    ("duration str", lambda: SIM.steps_for("1"), TypeError, ["duration"]),
    ("eta str", lambda: fr.w_matrix("abc"), TypeError, ["eta"]),
    # -- wrong shapes -----------------------------------------------------------------------------
    ("q0 (11,)", rollout(np.zeros(11), U), ValueError, ["q0", "(11,)"]),
    ("q0 (2, 13)", rollout(np.zeros((2, 13)), U), ValueError, ["q0", "(2, 13)"]),
    ("q0 3-d", rollout(np.zeros((1, 1, 12)), U), ValueError, ["q0"]),
    ("q0 scalar", rollout(0.0, U), ValueError, ["q0"]),
    ("u 3 rotors for 4", rollout(Q0, speeds(476.0, (5, 3))), ValueError, ["u", "(5, 3)"]),
    ("u 1-d", rollout(Q0, np.full(4, 476.0)), ValueError, ["u", "(4,)"]),
    (
        "u batch of 3 for q0 batch of 2",
        rollout(np.zeros((2, 12)), speeds(476.0, (3, 5, 4))),
        ValueError,
        ["u", "(3, 5, 4)"],
    ),
    ("u batch for a single q0", rollout(Q0, speeds(476.0, (2, 5, 4))), ValueError, ["u"]),
    ("Sinusoid for 3 rotors", rollout(Q0, fr.Sinusoid(offset=[476.0] * 3), steps=3), ValueError, ["u", "3"]),
    (
        "Sinusoid lengths differ",
        lambda: fr.Sinusoid(offset=[1.0, 2.0, 3.0], amplitude=[0.0, 0.0]),
        ValueError,
        ["Sinusoid", "[2, 3]"],
    ),
    ("Sinusoid 2-d", lambda: fr.Sinusoid(offset=np.ones((2, 2))), ValueError, ["Sinusoid.offset"]),
    ("inertia (2, 2)", lambda: vehicle(inertia=np.eye(2)), ValueError, ["inertia", "(2, 2)"]),
    ("inertia (4,)", lambda: vehicle(inertia=[1.0, 1.0, 1.0, 1.0]), ValueError, ["inertia", "(4,)"]),
    ("rotor position (2,)", lambda: fr.Rotor((0.1, 0.0)), ValueError, ["Rotor.position", "(2,)"]),
    ("layout spins wrong count", lambda: fr.layout("quad_x", 0.2, spins=[1, -1]), ValueError, ["spins"]),
    ("derivative q (11,)", lambda: SIM.derivative(np.zeros(11), np.zeros(4)), ValueError, ["q", "(11,)"]),
    ("derivative u (3,)", lambda: SIM.derivative(np.zeros(12), np.zeros(3)), ValueError, ["u", "(3,)"]),
    ("derivative u_dot (3,)", lambda: SIM.derivative(np.zeros(12), np.ones(4), np.ones(3)), ValueError, ["u_dot"]),
    ("kinematics eta (4,)", lambda: fr.rotation_matrix(np.zeros(4)), ValueError, ["eta", "(4,)"]),
    ("coriolis inertia (2, 2)", lambda: fr.coriolis(np.zeros(3), np.zeros(3), np.eye(2)), ValueError, ["inertia"]),
    (
        "coriolis eta_dot shape",
        lambda: fr.coriolis(np.zeros((2, 3)), np.zeros((3, 3)), np.eye(3)),
        ValueError,
        ["eta_dot"],
    ),
    ("rmse shapes", lambda: fr.rmse(np.zeros((3, 2)), np.zeros((4, 2))), ValueError, ["a and b"]),
    # -- bad values -------------------------------------------------------------------------------
    ("dt 0", lambda: fr.Simulator(PAPER, dt=0.0), ValueError, ["dt", "got 0"]),
    ("dt negative", lambda: fr.Simulator(PAPER, dt=-0.01), ValueError, ["dt", "-0.01"]),
    ("dt NaN", lambda: fr.Simulator(PAPER, dt=math.nan), ValueError, ["dt", "NaN"]),
    ("dt inf", lambda: fr.Simulator(PAPER, dt=math.inf), ValueError, ["dt", "inf"]),
    ("u negative", rollout(Q0, speeds(-1.0)), ValueError, ["u[0, 0, 0]", "-1"]),
    ("u NaN", rollout(Q0, speeds(math.nan)), ValueError, ["u[", "NaN"]),
    ("u inf", rollout(Q0, speeds(math.inf)), ValueError, ["u[", "inf"]),
    ("u negative in drone 2", rollout(np.zeros((3, 12)), batch_u_with_bad_drone()), ValueError, ["u[2, 3, 1]", "-1"]),
    ("derivative u negative", lambda: SIM.derivative(np.zeros(12), -np.ones(4)), ValueError, ["u[0, 0]"]),
    ("derivative u NaN", lambda: SIM.derivative(np.zeros(12), np.full(4, math.nan)), ValueError, ["u[0, 0]", "NaN"]),
    ("Sinusoid negative offset", rollout(Q0, fr.Sinusoid(offset=-1.0), steps=3), ValueError, ["offset[0]", "-1"]),
    ("Sinusoid NaN offset", rollout(Q0, fr.Sinusoid(offset=math.nan), steps=3), ValueError, ["offset[0]", "NaN"]),
    (
        "Sinusoid NaN amplitude",
        rollout(Q0, fr.Sinusoid(offset=476.0, amplitude=[0, 0, math.nan, 0]), steps=3),
        ValueError,
        ["amplitude[2]", "NaN"],
    ),
    (
        "Sinusoid inf omega",
        rollout(Q0, fr.Sinusoid(offset=476.0, omega=math.inf), steps=3),
        ValueError,
        ["omega[0]", "inf"],
    ),
    (
        "Sinusoid NaN phase",
        rollout(Q0, fr.Sinusoid(offset=476.0, phase=math.nan), steps=3),
        ValueError,
        ["phase[0]", "NaN"],
    ),
    (
        "Sinusoid offset < |amplitude|",
        rollout(Q0, fr.Sinusoid(offset=[476.0, 476.0, 400.0, 476.0], amplitude=[0, 0, -500.0, 0]), steps=3),
        ValueError,
        ["offset[2]", "amplitude[2]", "400"],
    ),
    ("model unknown", lambda: fr.Simulator(PAPER, model="lagrange"), ValueError, ["model", 'got "lagrange"']),
    ("scheme unknown", lambda: fr.Simulator(PAPER, scheme="ode6"), ValueError, ["scheme", 'got "ode6"']),
    ("sequence unknown", lambda: fr.Simulator(PAPER, sequence="xxy"), ValueError, ["sequence", "xxy"]),
    ("kinematics sequence unknown", lambda: fr.w_matrix(np.zeros(3), "abc"), ValueError, ["sequence", "abc"]),
    (
        "coriolis sequence unknown",
        lambda: fr.coriolis(np.zeros(3), np.zeros(3), np.eye(3), "zz"),
        ValueError,
        ["sequence"],
    ),
    ("preset unknown", lambda: fr.Vehicle.preset("tricopter"), ValueError, ["preset", "tricopter"]),
    ("layout unknown", lambda: fr.layout("tri", 0.2), ValueError, ["kind", 'got "tri"']),
    ("layout arm negative", lambda: fr.layout("quad_x", -0.2), ValueError, ["arm_length", "-0.2"]),
    (
        "inertia not SPD",
        lambda: vehicle(inertia=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]),
        ValueError,
        ["inertia", "positive-definite"],
    ),
    (
        "inertia not symmetric",
        lambda: vehicle(inertia=[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]),
        ValueError,
        ["inertia", "symmetric"],
    ),
    ("inertia zero", lambda: vehicle(inertia=np.zeros((3, 3))), ValueError, ["inertia"]),
    ("inertia NaN", lambda: vehicle(inertia=[math.nan, 1.0, 1.0]), ValueError, ["inertia", "NaN"]),
    ("inertia negative diagonal", lambda: vehicle(inertia=[0.01, -0.01, 0.02]), ValueError, ["inertia"]),
    ("coriolis inertia not SPD", lambda: fr.coriolis(np.zeros(3), np.zeros(3), -np.eye(3)), ValueError, ["inertia"]),
    ("mass 0", lambda: vehicle(mass=0.0), ValueError, ["mass", "got 0"]),
    ("mass negative", lambda: vehicle(mass=-1.0), ValueError, ["mass", "-1"]),
    ("mass NaN", lambda: vehicle(mass=math.nan), ValueError, ["mass", "NaN"]),
    ("mass inf", lambda: vehicle(mass=math.inf), ValueError, ["mass", "inf"]),
    ("k_thrust 0", lambda: vehicle(k_thrust=0.0), ValueError, ["k_thrust"]),
    ("k_thrust negative", lambda: vehicle(k_thrust=-1e-5), ValueError, ["k_thrust"]),
    ("k_drag negative", lambda: vehicle(k_drag=-1e-9), ValueError, ["k_drag"]),
    ("rotor_inertia negative", lambda: vehicle(rotor_inertia=-1e-9), ValueError, ["rotor_inertia"]),
    ("gravity NaN", lambda: vehicle(gravity=math.nan), ValueError, ["gravity"]),
    ("replace with bad mass", lambda: PAPER.replace(mass=-2.0), ValueError, ["mass"]),
    ("zero rotors", lambda: vehicle(rotors=[]), ValueError, ["rotors"]),
    (
        "duplicate rotor positions",
        lambda: vehicle(rotors=[fr.Rotor((0.1, 0, 0)), fr.Rotor((0, 0.1, 0)), fr.Rotor((0.1, 0, 0), -1)]),
        ValueError,
        ["rotors[2].position", "rotors[0]"],
    ),
    ("rotor position NaN", lambda: vehicle(rotors=[fr.Rotor((math.nan, 0, 0))]), ValueError, ["rotors[0].position"]),
    ("spin 0", lambda: fr.Rotor((0.1, 0.0, 0.0), 0), ValueError, ["spin", "0"]),
    ("spin 2", lambda: fr.Rotor((0.1, 0.0, 0.0), 2), ValueError, ["spin", "2"]),
    ("spin -2", lambda: fr.Rotor((0.1, 0.0, 0.0), -2), ValueError, ["spin"]),
    ("layout spin 0", lambda: fr.layout("quad_x", 0.2, spins=[1, -1, 0, -1]), ValueError, ["spin"]),
    ("steps missing for a Sinusoid", rollout(Q0, SIN), ValueError, ["steps", "Sinusoid"]),
    ("steps negative", rollout(Q0, SIN, steps=-1), ValueError, ["steps", "-1"]),
    ("steps disagree with u rows", rollout(Q0, U, steps=4), ValueError, ["steps", "5", "4"]),
    (
        "record_every does not divide steps",
        rollout(Q0, U, sim=fr.Simulator(PAPER, record_every=3)),
        ValueError,
        ["record_every", "3"],
    ),
    ("record_every 0", lambda: fr.Simulator(PAPER, record_every=0), ValueError, ["record_every", "0"]),
    ("record unknown", lambda: fr.Simulator(PAPER, record="last"), ValueError, ["record", 'got "last"']),
    ("threads 0", rollout(Q0, U, threads=0), ValueError, ["threads", "0"]),
    ("threads negative", rollout(Q0, U, threads=-2), ValueError, ["threads", "-2"]),
    ("on_error unknown", rollout(Q0, U, on_error="ignore"), ValueError, ["on_error", "'ignore'"]),
    ("q0 with NaN", rollout(q0_with(4, math.nan), U), ValueError, ["q0", "nan"]),
    ("q0 with inf", rollout(q0_with(9, math.inf), U), ValueError, ["q0", "inf"]),
    ("q0 batch with NaN", rollout(np.vstack([np.zeros(12), q0_with(0, math.nan)]), U), ValueError, ["q0", "[1, 0]"]),
    (
        "singularity_tolerance negative",
        lambda: fr.Simulator(PAPER, singularity_tolerance=-1.0),
        ValueError,
        ["singularity_tolerance"],
    ),
    (
        "singularity_tolerance NaN",
        lambda: fr.Simulator(PAPER, singularity_tolerance=math.nan),
        ValueError,
        ["singularity_tolerance"],
    ),
    ("duration not a multiple of dt", lambda: SIM.steps_for(0.015), ValueError, ["duration", "0.015"]),
    ("duration negative", lambda: SIM.steps_for(-1.0), ValueError, ["duration"]),
    ("times negative", lambda: SIM.times(-1), ValueError, ["steps"]),
    ("u is a view of out", u_inside_out(), ValueError, ["out", "in use"]),
    # Found by tests/test_fuzz_api.py's strategies at 200 examples (session 14): numpy's own
    # messages, which named no argument.
    ("spins a 0-d array", lambda: fr.layout("quad_x", 0.2, np.array(0.0)), TypeError, ["spins", "array(0.)"]),
    ("session q empty 2-D", lambda: session().update(np.zeros((0, 0))), ValueError, ["q", "(12,)", "(0, 0)"]),
    ("session q of 13", lambda: session().update(np.zeros(13)), ValueError, ["q", "(12,)", "(13,)"]),
    ("mppi seed negative", lambda: mppi(seed=-97), ValueError, ["seed", "-97"]),
    ("mppi seed float", lambda: mppi(seed=1.5), TypeError, ["seed", "1.5"]),
    ("mppi horizon beyond memory", lambda: mppi(horizon=10**15), ValueError, ["horizon", "memory"]),
    ("session q of strings", lambda: session().update(["a"] * 12), TypeError, ["q", "real numbers"]),
]


@pytest.mark.parametrize(("make", "exc", "words"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_raises_naming_the_argument(make, exc, words):
    with pytest.raises(exc) as info:
        make()
    assert type(info.value) is exc, f"expected exactly {exc.__name__}, got {type(info.value).__name__}: {info.value}"
    message = str(info.value)
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"


def test_the_table_is_complete():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))
    kinds = {c[2] for c in CASES}
    assert kinds == {TypeError, ValueError}


def test_bad_input_leaves_no_state_behind():
    """A failed call does not poison the simulator: the next good call gives the same result."""
    before = SIM.rollout(Q0, U)
    for _, make, exc, _ in CASES:
        with pytest.raises(exc):
            make()
    np.testing.assert_array_equal(SIM.rollout(Q0, U), before)


KERNELS = ["reference"] + [k for k in ("avx2", "avx512") if fr.Simulator(PAPER).kernel in (k, "avx512")]


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("path", ["stored", "final", "cost", "motors"])
@pytest.mark.parametrize(
    ("bad", "shown"),
    [(math.nan, "NaN"), (math.inf, "inf"), (-math.inf, "-inf"), (-1.0, "-1"), (-5e-324, "-4.94066e-324")],
)
def test_a_bad_speed_is_named_wherever_it_sits(kernel, path, bad, shown):
    """Per-trajectory speeds are checked as the rollout reads them (no pass of their own): a bad
    one raises the same error anywhere, also in a row no kernel reads because every trajectory
    of its chunk had already failed (the first 9 here reach the singularity within a few steps,
    ``on_error="nan"``), and the error names the first bad speed in row-major order."""
    batch, steps = 20, 40
    q0 = np.zeros((batch, 12))
    q0[:9, 4], q0[:9, 10] = 1.3, 25.0
    u = np.full((batch, steps, 4), 476.0)
    u[3, steps - 1, 2] = bad  # in a stopped chunk: never read
    u[15, 1, 0] = -2.0  # read
    motor = fr.Motor(time_constant=0.03) if path == "motors" else None
    veh = PAPER if motor is None else PAPER.replace(motor=motor)
    sim = fr.Simulator(veh, record="final" if path == "final" else "all", kernel=kernel)
    cost = fr.QuadraticCost(np.ones(12), np.full(4, 1e-3), np.zeros(12)) if path == "cost" else None
    kw = {"cost": cost} if cost is not None else {}
    with pytest.raises(ValueError, match=r"u\[3, 39, 2\]") as err:
        sim.rollout(q0, u, on_error="nan", **kw)
    assert str(err.value).endswith(f"got {shown}")
    u[3, steps - 1, 2] = 476.0
    with pytest.raises(ValueError, match=r"u\[15, 1, 0\].*-2"):
        sim.rollout(q0, u, on_error="nan", **kw)
    u[15, 1, 0] = 476.0
    q = sim.rollout(q0, u, on_error="nan", **kw)
    last = q[:, -1] if q.ndim == 3 else q  # the final samples, or the costs
    assert np.isnan(last[:9]).all() and np.isfinite(last[9:]).all()


def test_valid_edge_cases_are_accepted():
    """Not errors: zero steps, an empty batch, zero rotor speeds, a spin given as 1.0, a
    diagonal inertia as three numbers, scheme/model aliases and upper-case names."""
    assert SIM.rollout(Q0, np.zeros((0, 4))).shape == (1, 12)
    assert SIM.rollout(np.zeros((0, 12)), SIN, steps=3).shape == (0, 4, 12)
    assert np.isfinite(SIM.rollout(Q0, np.zeros((5, 4)))).all()
    assert fr.Rotor((0.1, 0.0, 0.0), 1.0).spin == 1
    assert vehicle(inertia=[0.01, 0.01, 0.02]) == vehicle(inertia=np.diag([0.01, 0.01, 0.02]))
    for alias, name in [("rk4", "ode4"), ("Heun", "ode2"), ("BS3", "ode3"), ("dp5", "ode5"), ("euler", "ode1")]:
        assert fr.Simulator(PAPER, scheme=alias).scheme == name
    for alias, name in [("newton-euler", "ne"), ("Euler_Lagrange", "el"), ("revised-euler-lagrange", "rel")]:
        assert fr.Simulator(PAPER, model=alias).model == name
    np.testing.assert_array_equal(fr.Simulator(PAPER, sequence="ZYX").rollout(Q0, U), SIM.rollout(Q0, U))


# -- the nastiest inputs, each in its own interpreter ----------------------------------------------

NASTY_PRELUDE = textwrap.dedent(
    """
    import numpy as np, fastrotor as fr
    sim = fr.Simulator(fr.Vehicle.preset("paper"))
    q0 = np.zeros(12)
    """
)


def run_isolated(body: str) -> subprocess.CompletedProcess:
    code = NASTY_PRELUDE + textwrap.dedent(
        f"""
        try:
            {body}
        except (TypeError, ValueError, MemoryError) as exc:
            print("RAISED", type(exc).__name__, exc)
        else:
            print("RETURNED")
        """
    )
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False, preexec_fn=limit_memory
    )


def limit_memory() -> None:
    """4 GB of address space: an over-sized allocation fails at once instead of swapping."""
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


NASTY_OK = [
    (
        "u from a zero-stride view",
        "sim.rollout(q0, np.lib.stride_tricks.as_strided(np.zeros(4), (3, 4), (0, 8)) - 1.0)",
        "u[",
    ),
    ("object array of None", "sim.rollout(q0, np.array([[None] * 4] * 3, dtype=object))", "u"),
    ("nested ragged list", "sim.rollout(q0, [[476.0] * 4, [476.0] * 3])", "u"),
]


@pytest.mark.parametrize(("body", "word"), [c[1:] for c in NASTY_OK], ids=[c[0] for c in NASTY_OK])
def test_nasty_inputs_raise_cleanly_in_a_subprocess(body, word):
    proc = run_isolated(body)
    assert proc.returncode == 0, f"interpreter died ({proc.returncode}): {proc.stderr[-2000:]}"
    assert proc.stdout.startswith("RAISED"), proc.stdout + proc.stderr[-2000:]
    assert word in proc.stdout


# Regression: these once aborted the interpreter, panicked or silently returned 0 samples
# (unchecked (steps + 1) * 12 and an infallible allocation in the rollout).
NASTY_STEPS = [
    ("steps 1e11 exhausts memory", "sim.rollout(q0, fr.Sinusoid(offset=476.0), steps=10**11)"),
    ("steps 2**62 overflows the sample count", "sim.rollout(q0, fr.Sinusoid(offset=476.0), steps=2**62)"),
    ("steps 2**64 - 1 overflows steps + 1", "sim.rollout(q0, fr.Sinusoid(offset=476.0), steps=2**64 - 1)"),
    ("steps 2**63 - 1 overflows the sample count", "sim.rollout(q0, fr.Sinusoid(offset=476.0), steps=2**63 - 1)"),
]


def test_derivative_rejects_a_non_finite_state():
    q = np.zeros(12)
    q[7] = np.nan
    with pytest.raises(ValueError, match=r"q must be finite, got nan at q\[7\]"):
        fr.Simulator(PAPER).derivative(q, np.full(4, 476.0))


def test_thread_count_is_bounded():
    sim = fr.Simulator(PAPER)
    with pytest.raises(ValueError, match="threads"):
        sim.rollout(np.zeros(12), np.full((3, 4), 476.0), threads=100_000)


@pytest.mark.parametrize("body", [c[1] for c in NASTY_STEPS], ids=[c[0] for c in NASTY_STEPS])
def test_huge_step_counts_raise_cleanly_in_a_subprocess(body):
    proc = run_isolated(body)
    assert proc.returncode == 0, f"interpreter died ({proc.returncode})"
    assert proc.stdout.startswith("RAISED"), proc.stdout + proc.stderr[-500:]
    assert "steps" in proc.stdout
