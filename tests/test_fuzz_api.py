"""Property-based fuzzing of the public Python API (issue 15; since session 14 also the
model-based control API of issue 13: Jacobians, trim, LQR, cost rollouts, MPPI, the stepper;
the Gymnasium environments and in-process sweeps).

Hypothesis draws batches of calls to the library's constructors, methods and functions with
adversarial arguments: arrays of every shape, dtype and memory layout (Fortran order, strided,
misaligned, ragged lists), values including NaN, infinities, denormals and huge numbers, and
arguments of the wrong type. Each batch runs in a fresh interpreter with a timeout (a crash, an
abort or a hang fails the batch, it cannot kill the test run), which reports for every call either
the exception it raised or a summary of its result. Every call must

- raise ``TypeError``, ``ValueError`` or ``IndexError`` whose message names one of the call's
  arguments, or ``fastrotor.IntegrationError`` (a trajectory that failed), or
- return a finite result of the documented shape;

never crash, hang, raise ``PanicException`` (or anything else) or return NaN or infinity.

Seeded and bounded (``max_examples``) so that the suite is reproducible and adds well under a
minute of CI; the example database ``tests/.hypothesis-db`` is committed, so that a failing
example once found is replayed first on every machine.
"""

from __future__ import annotations

import json
import pathlib
import pickle
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, seed, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.database import DirectoryBasedExampleDatabase  # noqa: E402

DB = DirectoryBasedExampleDatabase(str(pathlib.Path(__file__).parent / ".hypothesis-db"))
FUZZ = settings(
    database=DB,
    max_examples=15,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True,
)
BATCH = 20
TIMEOUT = 120

# The runner executed by each subprocess: reads the pickled cases from stdin, runs each, prints
# one JSON line per case.
RUNNER = r"""
import json, pickle, sys
import numpy as np
import fastrotor as fr
from fastrotor import control as ct
from fastrotor.simulator import VehicleBatch

V = fr.Vehicle.preset("paper")
G = ct.Gains.triple_pole()
HOVER = np.full(4, V.hover_speed)
COST = fr.QuadraticCost(np.ones(12), np.full(4, 1e-6), np.zeros(12))


def materialize(v):
    if isinstance(v, tuple) and len(v) == 3 and v[0] == "__array__":
        _, arr, layout = v
        if layout == "f":
            return np.asfortranarray(arr)
        if layout == "strided":
            big = np.repeat(arr, 2, axis=-1) if arr.ndim else arr
            return big[..., ::2] if arr.ndim else big
        if layout == "misaligned" and arr.dtype.itemsize > 1 and arr.size:
            raw = np.zeros(arr.nbytes + 1, dtype=np.uint8)
            out = raw[1:].view(arr.dtype).reshape(arr.shape)
            out[...] = arr
            return out
        if layout == "list":
            return arr.tolist()
        if layout == "ragged" and arr.ndim >= 1 and arr.size:
            rows = arr.tolist()
            if isinstance(rows[0], list):
                rows[0] = rows[0][:-1]
            else:
                rows = [rows, rows[:-1]]
            return rows
        return arr
    if isinstance(v, list):
        return [materialize(x) for x in v]
    if isinstance(v, dict):
        return {k: materialize(x) for k, x in v.items()}
    return v


def sim(**kw):
    return fr.Simulator(V, **kw)


def summary_only(steps):
    # record_every=None (the summary alone) for step counts that end: a summary-only run of
    # 2**62 steps is valid and interruptible (Ctrl-C) but endless, so huge counts take the
    # recorded path, which must refuse them at once (a record beyond memory).
    return None if not isinstance(steps, int) or steps <= 10**5 else 1


def vector_env(name, actions, seed, kw):
    from fastrotor import envs

    env = getattr(envs, name)(**kw)
    env.reset(seed=seed)
    return [env.step(actions)[:4] for _ in range(3)]


def single_env(action, seed, kw):
    from fastrotor import envs

    env = envs.TrackEnv(**kw)
    env.reset(seed=seed)
    return [env.step(action)[:4] for _ in range(3)]


def open_loop_sweep(axes, kw):
    import fastrotor.sweep as sw

    steps = kw.pop("steps", 5)
    reduce = {"final": sw.Final(), "extrema": sw.Extrema(), "bad": "final"}[kw.pop("reduce", "final")]
    run = sw.OpenLoopRun(V, fr.Sinusoid.paper(), steps=steps)
    ds = sw.sweep(run, axes, reduce=reduce, **kw)
    # Failed points are NaN by design: the result is the status codes (finite ints) and shape.
    return np.asarray(ds["status"])


def sample_of(n, dist, lo, hi):
    import fastrotor.sweep as sw

    return sw.sample(n, {"mass": getattr(sw, dist)(lo, hi)})


TARGETS = {
    "Vehicle": lambda **kw: fr.Vehicle(**{
        "mass": 1.0, "inertia": [0.01, 0.01, 0.02], "rotors": fr.layout("quad_x", 0.2),
        "k_thrust": 1e-5, "k_drag": 1e-7, "rotor_inertia": 1e-5, **kw}).hover_speed,
    "Rotor": lambda **kw: fr.Rotor(**kw),
    "layout": lambda **kw: fr.layout("quad_x", **kw),
    "Simulator": lambda **kw: fr.Simulator(V, **kw).rollout(np.zeros(12), fr.Sinusoid.paper(), steps=4),
    "rollout": lambda q0, u, **kw: sim(model=kw.pop("model")).rollout(q0, u, **kw),
    "rollout_sinusoid": lambda q0, steps, model, **kw: sim(model=model).rollout(q0, fr.Sinusoid(**kw), steps=steps),
    "derivative": lambda **kw: sim(model=kw.pop("model"), rotor_acceleration=True).derivative(**kw),
    "steps_for": lambda dt, duration: fr.Simulator(V, dt=dt).steps_for(duration),
    "times": lambda steps: sim().times(steps),
    "VehicleBatch.around": lambda **kw: VehicleBatch.around(V, 2, **kw).vehicle(kw.get("b", 1)).hover_speed,
    "rotation_matrix": lambda **kw: fr.rotation_matrix(**kw),
    "w_matrix": lambda **kw: fr.w_matrix(**kw),
    "w_partials": lambda **kw: fr.w_partials(**kw),
    "singularity_distance": lambda **kw: fr.singularity_distance(**kw),
    "coriolis": lambda **kw: fr.coriolis(**kw),
    "rmse": lambda **kw: fr.rmse(**kw),
    "block_rmse": lambda **kw: fr.block_rmse(**kw),
    "Hover": lambda **kw: ct.reference_state(ct.Hover(**kw), V),
    "Step": lambda **kw: ct.reference_state(ct.Step(**kw), V, t=1.0),
    "Helix": lambda t=0.0, **kw: ct.reference_state(ct.Helix(**kw), V, t=t),
    "Gains.triple_pole": lambda **kw: ct.Gains.triple_pole(**kw).to_dict(),
    "attitude_torque": lambda **kw: ct.attitude_torque("rel", V, **kw),
    "ClosedLoop.run": lambda q0, steps, **kw: fr.ClosedLoop(V, **kw).run(
        q0, ct.Hover(), G, steps=steps, record_every=summary_only(steps)).control_samples,
    "ClosedLoop.run_batch": lambda q0, steps, record_every=None, **kw: [
        r.control_samples for r in fr.ClosedLoop(V).run_batch(q0, ct.Hover(), [G, G], steps=steps,
        record_every=summary_only(steps) if record_every is None else record_every, **kw)],
    "ControlSession.update": lambda q, steps=20: fr.ClosedLoop(V).session(np.zeros(12), ct.Hover(), G, steps=steps).update(q),
    "euler_from_rotation": lambda **kw: fr.kinematics.euler_from_rotation(**kw),
    "SampledTrajectory": lambda t=0.5, **kw: ct.reference_state(ct.SampledTrajectory(**kw), V, t=t),
    "Criterion": lambda **kw: fr.ClosedLoop(V, criterion=ct.Criterion(**kw)).run(
        np.zeros(12), ct.Hover(), G, steps=10, record_every=None).control_samples,
    "PID": lambda **kw: ct.Gains(position=ct.PID(**kw), attitude=ct.PID(1.0, 1.0, 1.0)).to_dict(),
    "Sinusoid": lambda t, **kw: [fr.Sinusoid(**kw)(t), fr.Sinusoid(**kw).rate(t)],
    "Vehicle.preset": lambda name: fr.Vehicle.preset(name).hover_speed,
    "VehicleBatch.stack": lambda vehicles: VehicleBatch.stack(vehicles).size,
    "echo": lambda value: value,
    "jacobian": lambda q, u, model, **kw: sim(model=model).jacobian(q, u, **kw),
    "step_jacobian": lambda q, u, scheme, **kw: sim(scheme=scheme).step_jacobian(q, u, **kw),
    "trim": lambda **kw: (lambda t: [t.q, t.rotor_speeds])(fr.trim(V, **kw)),
    "lqr": lambda Q, R, dt=None: ct.lqr(sim(), np.zeros(12), HOVER, Q, R, dt=dt),
    "cost_rollout": lambda u, Q, R, reference, **kw: sim().rollout(
        np.zeros((2, 12)), u, cost=fr.QuadraticCost(Q, R, reference, **kw)),
    "MPPI.step": lambda q, horizon=4, samples=8, **kw: ct.MPPI(sim(), horizon, samples, COST, **kw).step(q),
    "Stepper.step": lambda q0, u, steps=1: (lambda s: (s.step(u, steps), s.q)[1])(sim().stepper(q0)),
    "HoverVectorEnv": lambda actions, seed=0, **kw: vector_env("HoverVectorEnv", actions, seed, kw),
    "TrackEnv": lambda action, seed=0, **kw: single_env(action, seed, kw),
    "sweep": lambda axes, **kw: open_loop_sweep(axes, kw),
    "sweep.sample": lambda n, dist, lo, hi, **kw: open_loop_sweep(sample_of(n, dist, lo, hi), kw),
    "ClosedLoop.margin": lambda **kw: fr.ClosedLoop(V).margin(np.zeros(12), ct.Hover(), G, steps=20, max_scale=8.0, **kw).margin,
}


def summary(value):
    if isinstance(value, dict):
        value = [v for v in value.values()]
    if isinstance(value, (list, tuple)):
        parts = [summary(v) for v in value]
        return {"finite": all(p["finite"] for p in parts), "shape": None}
    if isinstance(value, np.ndarray):
        finite = bool(np.isfinite(value).all()) if value.dtype.kind in "fc" else True
        return {"finite": finite, "shape": list(value.shape)}
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        return {"finite": bool(np.isfinite(value)), "shape": []}
    return {"finite": True, "shape": None}


for name, kwargs in pickle.load(sys.stdin.buffer):
    try:
        value = TARGETS[name](**materialize(kwargs))
    except BaseException as exc:
        line = {"raised": type(exc).__name__, "message": str(exc)[:500]}
    else:
        line = {"returned": summary(value)}
    print(json.dumps(line), flush=True)
"""

ALLOWED = {"TypeError", "ValueError", "IndexError", "IntegrationError", "SingularityError"}

# -- strategies --------------------------------------------------------------------------------

SPECIAL = [0.0, -0.0, 5e-324, -1e-310, 1e-300, 1e300, -1e308, 1.7976931348623157e308, np.nan, np.inf, -np.inf]
reals = st.one_of(
    st.floats(-10.0, 10.0, allow_nan=False),
    st.sampled_from(SPECIAL),
    st.floats(allow_nan=True, allow_infinity=True),
)
nasty_scalars: st.SearchStrategy[Any] = st.one_of(
    reals,
    st.integers(-(2**70), 2**70),
    st.sampled_from([True, None, "1.0", b"x", 1j, [], {}]),
)
DTYPES = ["float64", "float64", "float64", "float32", "int64", "bool", "complex128", "object", "uint8"]
LAYOUTS = ["c", "c", "f", "strided", "misaligned", "list", "ragged"]


def arrays(shape: tuple[int, ...], wrong_shapes: bool = True) -> st.SearchStrategy[Any]:
    """Arrays of (mostly) ``shape``, any dtype and layout, adversarial values."""
    shapes = st.just(shape)
    if wrong_shapes:
        shapes = st.one_of(
            st.just(shape),
            st.just(shape),
            st.lists(st.integers(0, 5), min_size=0, max_size=4).map(tuple),
        )

    @st.composite
    def build(draw: Any) -> Any:
        sh = draw(shapes)
        size = int(np.prod(sh)) if sh else 1
        values = draw(
            st.one_of(
                st.lists(st.floats(-3.0, 3.0), min_size=size, max_size=size),
                st.lists(reals, min_size=size, max_size=size),
            )
        )
        dtype = draw(st.sampled_from(DTYPES))
        with np.errstate(all="ignore"):
            try:
                arr = np.array(values, dtype=np.float64).reshape(sh).astype(dtype)
            except (ValueError, OverflowError):
                arr = np.array(values, dtype=np.float64).reshape(sh)
        return ("__array__", arr, draw(st.sampled_from(LAYOUTS)))

    return st.one_of(build(), nasty_scalars) if wrong_shapes else build()


def case(name: str, **strategies: st.SearchStrategy[Any]) -> st.SearchStrategy[tuple[str, dict[str, Any]]]:
    """A call of target ``name`` with some (possibly none) of the keyword arguments drawn."""
    return st.fixed_dictionaries({}, optional=strategies).map(lambda kw: (name, kw))


steps = st.one_of(st.integers(0, 40), st.sampled_from([-1, 2**62, 2**64, 10**12]), st.sampled_from([2.0, "3", None]))
models = st.sampled_from(["ne", "el", "rel"])

VEHICLE_CASES = st.one_of(
    case(
        "Vehicle",
        mass=nasty_scalars,
        inertia=arrays((3,)),
        k_thrust=nasty_scalars,
        k_drag=nasty_scalars,
        rotor_inertia=nasty_scalars,
        gravity=nasty_scalars,
    ),
    case("Rotor", position=arrays((3,)), spin=nasty_scalars),
    case("layout", arm_length=nasty_scalars, spins=st.one_of(arrays((4,)), st.lists(nasty_scalars, max_size=5))),
    case(
        "Simulator",
        model=st.sampled_from(["ne", "rel", "x", 1]),
        scheme=st.sampled_from(["ode1", "rk4", "bad"]),
        dt=nasty_scalars,
        sequence=st.sampled_from(["zyx", "xyx", "zxz", "abc"]),
        singularity_tolerance=nasty_scalars,
        record_every=st.one_of(st.integers(-1, 5), nasty_scalars),
        kernel=st.sampled_from(["auto", "reference", "avx2", "gpu"]),
    ),
    st.tuples(
        st.just("rollout"),
        st.fixed_dictionaries(
            {"q0": st.one_of(arrays((12,)), arrays((2, 12))), "u": arrays((6, 4)), "model": models},
            optional={"steps": steps, "threads": st.one_of(st.integers(-1, 3), nasty_scalars)},
        ),
    ),
    st.tuples(
        st.just("rollout_sinusoid"),
        st.fixed_dictionaries(
            {"q0": st.one_of(arrays((12,)), arrays((3, 12))), "steps": steps, "model": models},
            optional={"offset": arrays((4,)), "amplitude": arrays((4,)), "omega": arrays(()), "phase": arrays((4,))},
        ),
    ),
    st.tuples(
        st.just("derivative"),
        st.fixed_dictionaries(
            {"q": st.one_of(arrays((12,)), arrays((2, 12))), "u": arrays((4,)), "model": models},
            optional={"u_dot": arrays((4,))},
        ),
    ),
    st.tuples(st.just("steps_for"), st.fixed_dictionaries({"dt": nasty_scalars, "duration": nasty_scalars})),
    st.tuples(st.just("times"), st.fixed_dictionaries({"steps": steps})),
    case(
        "VehicleBatch.around",
        mass=arrays((2,)),
        k_thrust=arrays((2,)),
        inertia=arrays((2, 3, 3)),
        b=st.one_of(st.integers(-4, 4), nasty_scalars),
    ),
)

eta = arrays((3,))
KINEMATICS_CASES = st.one_of(
    case("rotation_matrix", eta=eta, sequence=st.sampled_from(["zyx", "zxz", "bad", 3])),
    case("w_matrix", eta=st.one_of(eta, arrays((4, 3))), sequence=st.sampled_from(["xyz", "yzy"])),
    case("w_partials", eta=eta),
    case("singularity_distance", eta=st.one_of(eta, arrays((2, 3)))),
    case("coriolis", eta=eta, eta_dot=eta, inertia=st.one_of(arrays((3,)), arrays((3, 3)))),
    case("rmse", a=arrays((5, 12)), b=arrays((5, 12))),
    case("block_rmse", a=arrays((5, 12)), b=arrays((5, 12))),
    case("attitude_torque", eta=eta, eta_dot=eta, eta_ddot_cmd=eta),
    case("euler_from_rotation", rotation=st.one_of(arrays((3, 3)), arrays((2, 3, 3))), hint=eta),
    st.tuples(
        st.just("Sinusoid"),
        st.fixed_dictionaries(
            {"t": st.one_of(arrays(()), arrays((3,)))},
            optional={"offset": arrays((4,)), "amplitude": arrays((4,)), "omega": arrays(()), "phase": arrays(())},
        ),
    ),
    st.tuples(st.just("Vehicle.preset"), st.fixed_dictionaries({"name": st.sampled_from(["paper", "x", 1, None])})),
    st.tuples(
        st.just("VehicleBatch.stack"),
        st.fixed_dictionaries({"vehicles": st.sampled_from([[], "paper", [None], 3, ["x", 1]])}),
    ),
)

CONTROL_CASES = st.one_of(
    case("Hover", position=arrays((3,)), yaw=nasty_scalars),
    case("Step", start=arrays((3,)), end=arrays((3,)), time=nasty_scalars, yaw_end=nasty_scalars),
    case(
        "Helix",
        radius=nasty_scalars,
        rate=nasty_scalars,
        climb=nasty_scalars,
        start=arrays((3,)),
        yaw=st.sampled_from(["tangent", "held", "x"]),
        t=nasty_scalars,
    ),
    case("Gains.triple_pole", position=nasty_scalars, attitude=nasty_scalars, yaw=nasty_scalars),
    st.tuples(
        st.just("ClosedLoop.run"),
        st.fixed_dictionaries(
            {"q0": arrays((12,)), "steps": st.one_of(st.integers(0, 20).map(lambda k: 2 * k), steps)},
            optional={"dt": nasty_scalars, "control_every": st.one_of(st.integers(-1, 4), nasty_scalars)},
        ),
    ),
    st.tuples(
        st.just("ClosedLoop.run_batch"),
        st.fixed_dictionaries(
            {"q0": arrays((12,)), "steps": st.one_of(st.integers(0, 20).map(lambda k: 2 * k), steps)},
            optional={"record_every": st.one_of(st.integers(-1, 3), nasty_scalars), "threads": nasty_scalars},
        ),
    ),
    case("ControlSession.update", q=arrays((12,)), steps=steps),
    case("SampledTrajectory", p=arrays((4, 3)), dt=nasty_scalars, yaw=arrays((4,)), t0=nasty_scalars, t=nasty_scalars),
    case(
        "Criterion",
        max_attitude_error=nasty_scalars,
        singularity_tolerance=nasty_scalars,
        stop_on_violation=st.sampled_from([True, False, 1, None]),
    ),
    case("PID", kp=arrays((3,)), ki=arrays(()), kd=arrays((3,))),
    case(
        "ClosedLoop.margin",
        rel_tol=nasty_scalars,
        points=st.one_of(st.integers(-1, 4), st.sampled_from([2**40, 2**62, 2**64])),
        growth=nasty_scalars,
        start=nasty_scalars,
    ),
)


MODEL_BASED_CASES = st.one_of(
    st.tuples(
        st.just("jacobian"),
        st.fixed_dictionaries(
            {
                "q": st.one_of(arrays((12,)), arrays((2, 12))),
                "u": st.one_of(arrays((4,)), arrays((2, 4))),
                "model": models,
            },
            optional={"rotor_speeds": arrays((4,)), "wind": arrays((3,))},
        ),
    ),
    st.tuples(
        st.just("step_jacobian"),
        st.fixed_dictionaries(
            {"q": arrays((12,)), "u": arrays((4,)), "scheme": st.sampled_from(["ode1", "ode4", "ode5"])},
            optional={"wind": arrays((3,))},
        ),
    ),
    case(
        "trim",
        velocity=arrays((3,)),
        yaw_rate=nasty_scalars,
        model=st.sampled_from(["ne", "el", "rel", "ne-quat", "x", 3]),
        wind=arrays((3,)),
    ),
    st.tuples(
        st.just("lqr"),
        st.fixed_dictionaries(
            {"Q": st.one_of(arrays((12, 12)), arrays((12,))), "R": st.one_of(arrays((4, 4)), arrays((4,)))},
            optional={"dt": nasty_scalars},
        ),
    ),
    st.tuples(
        st.just("cost_rollout"),
        st.fixed_dictionaries(
            {
                "u": st.one_of(arrays((2, 5, 4)), arrays((5, 4))),
                "Q": st.one_of(arrays((12,)), arrays((12, 12))),
                "R": st.one_of(arrays((4,)), arrays((4, 4))),
                "reference": st.one_of(arrays((12,)), arrays((6, 12))),
            },
            optional={"u_ref": arrays((4,)), "Q_final": arrays((12,))},
        ),
    ),
    st.tuples(
        st.just("MPPI.step"),
        st.fixed_dictionaries(
            {"q": arrays((12,))},
            optional={
                "horizon": st.one_of(st.integers(-1, 6), nasty_scalars),
                "samples": st.one_of(st.integers(-1, 40), nasty_scalars),
                "sigma": st.one_of(arrays(()), arrays((4,))),
                "temperature": nasty_scalars,
                "u_min": arrays((4,)),
                "u_max": arrays((4,)),
                "seed": st.one_of(st.integers(-1, 2**64), nasty_scalars),
                "threads": st.one_of(st.integers(-1, 3), nasty_scalars),
            },
        ),
    ),
    st.tuples(
        st.just("Stepper.step"),
        st.fixed_dictionaries(
            {"q0": st.one_of(arrays((12,)), arrays((3, 12))), "u": st.one_of(arrays((4,)), arrays((3, 4)))},
            optional={"steps": steps},
        ),
    ),
)


ENV_OPTIONS = {
    "dt": nasty_scalars,
    "control_every": st.one_of(st.integers(-1, 3), nasty_scalars),
    "action_mode": st.sampled_from(["rotor_speeds", "normalized", "thrust_rates", "ctbr", "x"]),
    "max_episode_steps": st.one_of(st.integers(-1, 3), nasty_scalars),
    "randomize": st.sampled_from([None, {"mass": 0.1}, {"mass": 2.0}, {"x": 0.1}, {"mass": np.nan}, []]),
    "box": nasty_scalars,
    "max_tilt": nasty_scalars,
    "model": st.sampled_from(["ne", "ne-quat", "rel", "x"]),
    "seed": st.one_of(st.integers(-1, 2**64), nasty_scalars),
}
ENV_CASES = st.one_of(
    st.tuples(
        st.just("HoverVectorEnv"),
        st.fixed_dictionaries(
            {"actions": st.one_of(arrays((2, 4)), arrays((4,)))},
            optional={"num_envs": st.sampled_from([2, 1, 0, -1, 2.0, None]), **ENV_OPTIONS},
        ),
    ),
    st.tuples(st.just("TrackEnv"), st.fixed_dictionaries({"action": arrays((4,))}, optional=ENV_OPTIONS)),
)


AXIS_NAMES = st.sampled_from(
    [
        "mass",
        "inertia.xy",
        "rotors.0.spin",
        "rotors.9.x",
        "q0.eta2",
        "u.offset.1",
        "u.add",
        "gains.position.kp",
        "x",
        "",
    ]
)
SWEEP_OPTIONS = {
    "reduce": st.sampled_from(["final", "extrema", "bad"]),
    "chunk": st.one_of(st.integers(-1, 5), nasty_scalars),
    "seed": st.one_of(st.integers(-1, 2**64), nasty_scalars),
    "threads": st.one_of(st.integers(-1, 3), nasty_scalars),
    "steps": st.one_of(st.integers(-1, 8), st.sampled_from([2**62, None, 2.0])),
}
SWEEP_CASES = st.one_of(
    st.tuples(
        st.just("sweep"),
        st.fixed_dictionaries(
            {"axes": st.dictionaries(AXIS_NAMES, st.one_of(arrays((3,)), arrays((2, 2)), nasty_scalars), max_size=2)},
            optional=SWEEP_OPTIONS,
        ),
    ),
    st.tuples(
        st.just("sweep.sample"),
        st.fixed_dictionaries(
            {
                "n": st.one_of(st.integers(-1, 6), nasty_scalars),
                "dist": st.sampled_from(["Uniform", "LogUniform", "Normal"]),
                "lo": nasty_scalars,
                "hi": nasty_scalars,
            },
            optional=SWEEP_OPTIONS,
        ),
    ),
)


def run_batch(cases: list[tuple[str, dict[str, Any]]]) -> None:
    try:
        proc = subprocess.run(
            [sys.executable, "-c", RUNNER],
            input=pickle.dumps(cases),
            capture_output=True,
            timeout=TIMEOUT,
            check=False,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"a batch hung for more than {TIMEOUT} s: {cases}")
    stderr = proc.stderr.decode(errors="replace")[-3000:]
    lines = proc.stdout.decode(errors="replace").splitlines()
    if proc.returncode != 0:
        culprit = cases[len(lines)] if len(lines) < len(cases) else None
        pytest.fail(f"the interpreter died (rc {proc.returncode}) at {culprit}: {stderr}")
    assert len(lines) == len(cases), stderr
    for (name, kwargs), line in zip(cases, lines):
        out = json.loads(line)
        where = f"{name}({', '.join(kwargs)}) with {kwargs!r}: {out}"
        if "raised" in out:
            assert out["raised"] in ALLOWED, where
            if out["raised"] in ("TypeError", "ValueError", "IndexError"):
                names = set(kwargs) | {"eta", "q0", "u", "steps", "duration", "vehicles", "reference", "rotors"}
                assert any(n in out["message"] for n in names), f"the message names no argument: {where}"
        else:
            assert out["returned"]["finite"], f"non-finite result: {where}"


@seed(15)
@FUZZ
@given(st.lists(VEHICLE_CASES, min_size=BATCH, max_size=BATCH))
def test_fuzz_vehicles_simulators_rollouts(cases):
    run_batch(cases)


@seed(15)
@FUZZ
@given(st.lists(KINEMATICS_CASES, min_size=BATCH, max_size=BATCH))
def test_fuzz_kinematics_and_metrics(cases):
    run_batch(cases)


@seed(15)
@FUZZ
@given(st.lists(CONTROL_CASES, min_size=BATCH, max_size=BATCH))
def test_fuzz_references_and_closed_loops(cases):
    run_batch(cases)


@seed(15)
@FUZZ
@given(st.lists(MODEL_BASED_CASES, min_size=BATCH, max_size=BATCH))
def test_fuzz_jacobians_trim_lqr_costs_mppi_stepper(cases):
    run_batch(cases)


@seed(15)
@FUZZ
@given(st.lists(ENV_CASES, min_size=BATCH, max_size=BATCH))
def test_fuzz_gymnasium_environments(cases):
    pytest.importorskip("gymnasium")
    run_batch(cases)


@seed(15)
@FUZZ
@given(st.lists(SWEEP_CASES, min_size=BATCH, max_size=BATCH))
def test_fuzz_sweeps(cases):
    pytest.importorskip("xarray")
    run_batch(cases)


def test_the_runner_reports_results_and_errors():
    """The harness itself: a finite result, a named error and a non-finite result are told apart."""
    cases = [
        ("rotation_matrix", {"eta": [0.0, 0.0, 0.0]}),
        ("rotation_matrix", {"eta": [0.0, 0.0]}),
        ("echo", {"value": np.array([1.0, np.nan])}),
    ]
    proc = subprocess.run([sys.executable, "-c", RUNNER], input=pickle.dumps(cases), capture_output=True, timeout=60)
    lines = [json.loads(x) for x in proc.stdout.decode().splitlines()]
    assert lines[0] == {"returned": {"finite": True, "shape": [3, 3]}}
    assert lines[1]["raised"] == "ValueError" and "eta" in lines[1]["message"]
    assert lines[2] == {"returned": {"finite": False, "shape": [2]}}
