"""Sweeps (`fastrotor.sweep`): every point equals its rollout alone, results do not depend on the
chunking nor on where they ran (a 2-process LocalCluster, a worker killed mid-sweep), failing
points carry their status, TOML specs and the CLI, bad input.

Expected values come from the public single-run API (`Simulator.rollout`, `ClosedLoop.run`,
`block_rmse`, numpy's seeded Generator), never from the sweep code itself.
"""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import fastrotor as fr
import fastrotor.sweep as sw
from fastrotor import control as fc
from fastrotor.sweep import cli as sweep_cli

xr = pytest.importorskip("xarray")

VEH = fr.Vehicle.preset("paper")
U = fr.Sinusoid.paper()
STEPS = 120
SING = np.pi / 2  # the zyx singular pitch: a point started there fails at step 0


def open_run(**kw):
    kw.setdefault("steps", STEPS)
    return sw.OpenLoopRun(VEH, kw.pop("u", U), **kw)


def alone(vehicle=VEH, q0=None, u=U, steps=STEPS, model="rel", record_every=None, on_error="nan"):
    sim = fr.Simulator(
        vehicle, model=model, record="final" if record_every is None else "all", record_every=record_every or 1
    )
    q = np.zeros(12) if q0 is None else q0
    out = sim.rollout(q, u, steps if isinstance(u, fr.Sinusoid) else None, on_error=on_error)
    return out[-1] if record_every is None else out


GRID = {"mass": [1.1, 1.25, 1.4], "q0.eta2": [0.0, 0.3, SING], "rotors.1.y": [-0.225, -0.25]}


def grid_vehicle(m, y):
    rotors = list(VEH.rotors)
    rotors[1] = fr.Rotor((rotors[1].position[0], y, rotors[1].position[2]), rotors[1].spin)
    return VEH.replace(mass=m, rotors=tuple(rotors))


# --------------------------------------------------------------------------- imports


def test_import_fastrotor_and_sweep_need_numpy_only():
    code = (
        "import sys, fastrotor, fastrotor.sweep; "
        "bad = [m for m in ('dask', 'distributed', 'xarray', 'zarr', 'tqdm', 'netCDF4') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


# --------------------------------------------------------------------- in-process points


def test_grid_points_equal_their_rollouts_alone_and_fail_with_status():
    ds = sw.sweep(open_run(), GRID, reduce=[sw.Final(), sw.Stability()], chunk=5)
    assert ds.final.dims == ("mass", "q0.eta2", "rotors.1.y", "state")
    assert ds["mass"].attrs["units"] == "kg" and ds["q0.eta2"].attrs["units"] == "rad"
    assert list(ds.state.values) == list(sw.STATE)
    for m in GRID["mass"]:
        for e in GRID["q0.eta2"]:
            for y in GRID["rotors.1.y"]:
                pt = ds.sel({"mass": m, "q0.eta2": e, "rotors.1.y": y})
                q0 = np.zeros(12)
                q0[4] = e
                expect = alone(grid_vehicle(m, y), q0)
                if e == SING:
                    assert sw.STATUS[int(pt.status)] == "singularity"
                    assert int(pt.status_step) == 0 and float(pt.status_time) == 0.0
                    assert np.isnan(pt.final.values).all() and np.isnan(float(pt.singularity_margin))
                    assert not bool(pt.stable)
                else:
                    np.testing.assert_array_equal(pt.final.values, expect)
                    assert int(pt.status) == 0 and int(pt.status_step) == -1 and np.isnan(float(pt.status_time))
                    assert bool(pt.stable)
                    full = alone(grid_vehicle(m, y), q0, record_every=1)
                    assert float(pt.singularity_margin) == pytest.approx(
                        np.min(np.pi / 2 - np.abs(full[:, 4])), abs=1e-12
                    )


def test_non_finite_point_reports_the_step():
    # A huge initial yaw rate overflows at the first step: non-finite at step 1, t = dt.
    run = open_run()
    ds = sw.sweep(run, {"q0.eta3_dot": [0.0, 1e300]}, reduce=sw.Final())
    assert [sw.STATUS[s] for s in ds.status.values] == ["ok", "non_finite"]
    assert ds.status_step.values.tolist() == [-1, 1]
    assert ds.status_time.values[1] == pytest.approx(run.dt)
    assert np.isfinite(ds.final.values[0]).all() and np.isnan(ds.final.values[1]).all()


@pytest.mark.parametrize("chunk", [1, 4, 7, 4096])
def test_in_process_result_does_not_depend_on_the_chunk(chunk):
    red = [sw.Final(), sw.Stability(), sw.Extrema(["z", "eta2"], every=10)]
    ref = sw.sweep(open_run(), GRID, reduce=red, chunk=3)
    xr.testing.assert_identical(sw.sweep(open_run(), GRID, reduce=red, chunk=chunk), ref)


def test_sinusoid_axes_per_rotor_and_held_input_axes():
    # Sinusoid: one batched call per distinct sinusoid within a chunk.
    ds = sw.sweep(
        open_run(),
        {"u.offset.0": [475.5, 476.5], "u.amplitude": [0.0, 0.2], "mass": [1.2, 1.3]},
        reduce=sw.Final(),
        chunk=3,
    )
    for o in (475.5, 476.5):
        for a in (0.0, 0.2):
            for m in (1.2, 1.3):
                off = U.offset.copy()
                off[0] = o
                u = fr.Sinusoid(offset=off, amplitude=a, omega=U.omega, phase=U.phase)
                got = ds.final.sel({"u.offset.0": o, "u.amplitude": a, "mass": m}).values
                np.testing.assert_array_equal(got, alone(VEH.replace(mass=m), u=u))
    # Held arrays: u.add / u.scale per point, per rotor.
    base = U(np.arange(STEPS) * 0.01)
    run = open_run(u=base, steps=None)
    ds = sw.sweep(run, {"u.add.2": [0.0, 1.5], "u.scale": [1.0, 1.001]}, reduce=sw.Final(), chunk=3)
    for d in (0.0, 1.5):
        for s in (1.0, 1.001):
            u = base * s
            u[:, 2] += d
            np.testing.assert_array_equal(ds.final.sel({"u.add.2": d, "u.scale": s}).values, alone(u=u))


def test_block_rmse_samples_and_extrema_equal_the_direct_computation():
    red = [
        sw.BlockRMSE(reference="ne"),
        sw.Samples(every=30),
        sw.Extrema(["z", "eta1_dot"], stats=["min", "mean"], every=2),
    ]
    ds = sw.sweep(open_run(model="el"), {"q0.eta1": [0.0, 0.4]}, reduce=red, chunk=1)
    assert ds.q.dims == ("q0.eta1", "time", "state")
    np.testing.assert_allclose(ds.time.values, np.arange(0, STEPS + 1, 30) * 0.01)
    for e in (0.0, 0.4):
        q0 = np.zeros(12)
        q0[3] = e
        a = alone(q0=q0, model="el", record_every=1)
        b = alone(q0=q0, model="ne", record_every=1)
        rm = fr.block_rmse(a, b)
        pt = ds.sel({"q0.eta1": e})
        for k, v in rm.items():
            assert float(pt[f"rmse_{k}"]) == pytest.approx(v, rel=1e-12, abs=1e-300)
        np.testing.assert_array_equal(pt.q.values, a[::30])
        np.testing.assert_array_equal(pt["min"].values, a[::2][:, [2, 9]].min(axis=0))
        np.testing.assert_allclose(pt["mean"].values, a[::2][:, [2, 9]].mean(axis=0), rtol=1e-14)


def test_records_larger_than_the_budget_run_as_several_calls(monkeypatch):
    from fastrotor.sweep import runs

    ref = sw.sweep(open_run(), GRID, reduce=[sw.Samples(every=10), sw.Stability()], chunk=18)
    monkeypatch.setattr(runs, "RECORD_BUDGET", 3 * (STEPS + 1) * 12 * 8)  # 3 points per call
    xr.testing.assert_identical(
        sw.sweep(open_run(), GRID, reduce=[sw.Samples(every=10), sw.Stability()], chunk=18), ref
    )


# --------------------------------------------------------------------------- closed loop

HELIX = fc.Helix(radius=2.0, rate=1.2, climb=0.2, start=(0.0, 0.0, 1.0), yaw="tangent")
GAINS = fc.Gains.triple_pole(1.0, 10.0, yaw=1.5)
Q0 = fc.reference_state(HELIX, VEH, attitude_offset=(0.05, -0.05, 0.05))
CL_STEPS = 600


def closed_run(**kw):
    return sw.ClosedLoopRun(fr.ClosedLoop(VEH, **kw), HELIX, GAINS, q0=Q0, steps=CL_STEPS)


CL_GRID = {"scale.attitude.kp": [1.0, 60.0], "gains.attitude.ki.0": [0.0, 1000.0], "mass": [1.2, 1.3]}


def test_runs_pickled_for_workers_keep_the_vehicles_motor_drag_and_gyroscopic_sum():
    # What a Dask worker receives: the run rebuilt from its pickle. The rebuilt vehicle must be
    # the same vehicle, not the rigid-body part of it (a worker would fly ideal actuators).
    import pickle

    veh = VEH.replace(
        motor=fr.Motor(time_constant=0.03),
        drag=fr.Drag(linear=(0.1, 0.2, 0.3), parasitic=(0.01, 0.02, 0.03), rotor=(1e-3, 2e-3)),
        gyroscopic_sum="unsigned",
    )
    for run in (
        sw.OpenLoopRun(veh, U, steps=STEPS),
        sw.ClosedLoopRun(fr.ClosedLoop(veh), HELIX, GAINS, q0=Q0, steps=CL_STEPS),
    ):
        back = pickle.loads(pickle.dumps(run))
        assert back.vehicle.to_dict() == veh.to_dict(), type(run).__name__


def test_closed_loop_points_equal_their_runs_alone():
    ds = sw.sweep(closed_run(), CL_GRID, reduce=[sw.Stability(), sw.Tracking(), sw.Final()], chunk=3)
    statuses = set()
    for s in CL_GRID["scale.attitude.kp"]:
        for ki in CL_GRID["gains.attitude.ki.0"]:
            for m in CL_GRID["mass"]:
                a = GAINS.attitude
                akp = a.kp * s
                aki = a.ki.copy()
                aki[0] = ki
                g = fc.Gains(GAINS.position, fc.PID(akp, aki, a.kd))
                loop = fr.ClosedLoop(VEH.replace(mass=m), speed_limits=fr.ClosedLoop(VEH).speed_limits)
                r = loop.run(Q0, HELIX, g, steps=CL_STEPS, record_every=CL_STEPS // 2)
                pt = ds.sel({"scale.attitude.kp": s, "gains.attitude.ki.0": ki, "mass": m})
                code = "ok" if r.status == "bounded" else r.status
                statuses.add(code)
                assert sw.STATUS[int(pt.status)] == code
                assert bool(pt.stable) == r.stable
                assert float(pt.max_attitude_error) == r.max_attitude_error
                assert float(pt.attitude_margin) == 0.5 - r.max_attitude_error
                np.testing.assert_array_equal(pt.final.values, r.q[-1])
                if r.violation_time is not None:
                    assert float(pt.status_time) == r.violation_time
    assert "ok" in statuses and len(statuses) > 1  # the grid holds stable and unstable points


def test_gain_margin_equals_closed_loop_margin():
    run = closed_run(compensation="el")
    ds = sw.sweep(run, {"reference.rate": [0.8, 1.6]}, reduce=sw.GainMargin(rel_tol=1e-2, max_scale=200.0))
    assert ds["reference.rate"].attrs["units"] == "rad/s"
    for rate, got in zip((0.8, 1.6), ds.gain_margin.values):
        h = fc.Helix(radius=2.0, rate=rate, climb=0.2, start=(0.0, 0.0, 1.0), yaw="tangent")
        m = run.loop.margin(Q0, h, GAINS, steps=CL_STEPS, rel_tol=1e-2, max_scale=200.0)
        assert got == m.margin


# ---------------------------------------------------------------------------- sampling


def test_sample_draws_all_points_from_one_seeded_generator():
    dists = {
        "mass": sw.Uniform(1.1, 1.4),
        "q0.eta1": sw.Normal(0.0, 0.1),
        "k_drag": sw.LogUniform(2e-7, 4e-7),
        "gravity": sw.Choice([9.78, 9.81]),
    }
    s = sw.sample(11, dists)
    rng = np.random.default_rng(5)
    expect = {
        "mass": rng.uniform(1.1, 1.4, 11),
        "q0.eta1": rng.normal(0.0, 0.1, 11),
        "k_drag": np.exp(rng.uniform(np.log(2e-7), np.log(4e-7), 11)),
        "gravity": rng.choice([9.78, 9.81], 11),
    }
    ds = sw.sweep(open_run(), s, reduce=sw.Final(), seed=5, chunk=4)
    assert ds.final.dims == ("point", "state")
    for k, v in expect.items():
        np.testing.assert_array_equal(ds[k].values, v)
    for b in (0, 7):
        v = VEH.replace(mass=expect["mass"][b], k_drag=expect["k_drag"][b], gravity=expect["gravity"][b])
        q0 = np.zeros(12)
        q0[3] = expect["q0.eta1"][b]
        np.testing.assert_array_equal(ds.final.values[b], alone(v, q0))
    other = sw.sweep(open_run(), s, reduce=sw.Final(), seed=6, chunk=4)
    assert not np.array_equal(other.mass.values, ds.mass.values)
    xr.testing.assert_identical(sw.sweep(open_run(), s, reduce=sw.Final(), seed=5, chunk=11), ds)


def test_scipy_distribution_stands_in():
    stats = pytest.importorskip("scipy.stats")
    ds = sw.sweep(open_run(), sw.sample(4, {"mass": stats.uniform(1.1, 0.3)}), reduce=sw.Final(), seed=3)
    np.testing.assert_array_equal(
        ds.mass.values, stats.uniform(1.1, 0.3).rvs(size=4, random_state=np.random.default_rng(3))
    )


# ----------------------------------------------------------------------------- storage


def test_dataset_round_trips_through_zarr_and_netcdf(tmp_path):
    ds = sw.sweep(open_run(), GRID, reduce=[sw.Final(), sw.Stability(), sw.Extrema(["z"])])
    assert "open-loop rollouts" in ds.attrs["description"] and '"model": "rel"' in ds.attrs["run"]
    assert ds.status.attrs["flag_meanings"].split() == list(sw.STATUS)
    ds.to_netcdf(tmp_path / "r.nc")
    with xr.open_dataset(tmp_path / "r.nc") as back:
        xr.testing.assert_identical(back.load(), ds)
    ds.to_zarr(tmp_path / "r.zarr", consolidated=False)
    xr.testing.assert_identical(xr.open_zarr(tmp_path / "r.zarr", consolidated=False).load(), ds)


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "axes, match",
    [
        ({"masss": [1.0]}, "masss"),
        ({"rotors.4.x": [0.1]}, r"rotor index must be an int in 0\.\.3"),
        ({"q0.phi": [0.1]}, "q0.phi"),
        ({"u.add": [1.0]}, "u.offset"),
        ({"gains.attitude.kp": [1.0]}, "open-loop"),
        ({"mass": [1.2, -1.0]}, r"axes\['mass'\] holds -1.0"),
        ({"u.offset": [400.0], "u.offset.1": [400.0]}, "same quantity"),
        ({"mass": []}, r"axes\['mass'\] must have shape"),
        ({"mass": [1.2, np.nan]}, "finite"),
        ({"u.amplitude": [1000.0]}, "amplitude"),
        ({"rotors.0.spin": [1.0, 0.5]}, "spin"),
    ],
)
def test_bad_axes_name_the_axis(axes, match):
    with pytest.raises(ValueError, match=match):
        sw.sweep(open_run(), axes, reduce=sw.Final())


def test_invalid_sampled_combination_names_the_chunk():
    # Each extreme alone is a valid inertia; xx = 0.005 with xy = 0.01 is not positive definite.
    s = sw.sample(64, {"inertia.xx": sw.Uniform(0.005, 0.02), "inertia.xy": sw.Uniform(-0.01, 0.01)})
    with pytest.raises(ValueError, match=r"sweep points \d+\.\.\d+ \(indices below count from point \d+\): .*inertia"):
        sw.sweep(open_run(), s, reduce=sw.Final(), chunk=16)


def test_bad_arguments():
    with pytest.raises(ValueError, match="chunk must be an int >= 1"):
        sw.sweep(open_run(), {"mass": [1.2]}, reduce=sw.Final(), chunk=0)
    with pytest.raises(TypeError, match="run must be"):
        sw.sweep(fr.Simulator(VEH), {"mass": [1.2]}, reduce=sw.Final())
    with pytest.raises(TypeError, match="reduce must be"):
        sw.sweep(open_run(), {"mass": [1.2]}, reduce="final")
    with pytest.raises(ValueError, match="BlockRMSE applies to open_loop"):
        sw.sweep(closed_run(), {"scale.attitude": [1.0]}, reduce=sw.BlockRMSE())
    with pytest.raises(ValueError, match="every 7 steps, which must divide the run's 120"):
        sw.sweep(open_run(), {"mass": [1.2]}, reduce=sw.Samples(every=7))
    with pytest.raises(ValueError, match="both produce the variable 'min'"):
        sw.sweep(open_run(), {"mass": [1.2]}, reduce=[sw.Extrema(["z"]), sw.Extrema(["x"])])
    with pytest.raises(ValueError, match="Extrema.components"):
        sw.Extrema(["phi"])
    with pytest.raises(ValueError, match="Uniform.high must be > low"):
        sw.Uniform(2.0, 1.0)
    with pytest.raises(TypeError, match=r"dists\['mass'\]"):
        sw.sample(3, {"mass": (1.0, 2.0)})
    with pytest.raises(ValueError, match="reference"):
        sw.sweep(closed_run(), {"reference.radiuss": [1.0]}, reduce=sw.Stability())
    with pytest.raises(ValueError, match=r"steps must equal the number of input rows N = 5"):
        sw.OpenLoopRun(VEH, np.full((5, 4), 476.0), steps=6)
    # More points than memory holds: named, not NumPy's MemoryError or "array is too big"
    # (found by tests/test_fuzz_api.py, session 14).
    with pytest.raises(ValueError, match=r"a sample's n values of each axis must fit in memory, got n = 4.6"):
        sw.sweep(open_run(), sw.sample(2**62, {"mass": sw.Normal(1.2, 0.1)}), reduce=sw.Final())


def test_results_beyond_memory_are_named(monkeypatch):
    """The results' arrays are allocated when the first chunk returns: a grid whose results
    do not fit raises a ValueError naming the points and the variable (NumPy's allocation made
    to fail here; a grid that large would otherwise run its first chunk first)."""
    from fastrotor.sweep import execute

    class NoRoom:
        def __getattr__(self, name):
            return getattr(np, name)

        @staticmethod
        def empty(*args, **kwargs):
            raise MemoryError("no room")

    monkeypatch.setattr(execute, "np", NoRoom())
    with pytest.raises(ValueError, match=r"the results of axes' 2 points must fit in memory, got final of shape"):
        sw.sweep(open_run(), {"mass": [1.2, 1.3]}, reduce=sw.Final())


# ------------------------------------------------------------------------- spec and CLI

SPEC = """
[run]
kind = "open_loop"
vehicle = { preset = "paper", mass = 1.25 }
steps = 60
u = "paper"
[axes]
mass = { start = 1.1, stop = 1.3, num = 3 }
"q0.eta2" = [0.0, 1.5707963267948966]
[reduce]
final = {}
stability = true
[sweep]
chunk = 2
"""


def test_spec_runs_what_the_api_runs(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SPEC)
    spec = sw.load_spec(path)
    ds = spec.run_sweep()
    run = sw.OpenLoopRun(VEH.replace(mass=1.25), U, steps=60)
    xr.testing.assert_identical(
        ds,
        sw.sweep(run, {"mass": np.linspace(1.1, 1.3, 3), "q0.eta2": [0.0, SING]}, reduce=[sw.Final(), sw.Stability()]),
    )
    assert (ds.status.values[:, 1] == sw.STATUS.index("singularity")).all()


CLOSED_SPEC = """
[run]
kind = "closed_loop"
steps = 200
attitude_offset = [0.05, -0.05, 0.05]
reference = { kind = "helix", radius = 2.0, rate = 1.2, climb = 0.2, start = [0.0, 0.0, 1.0], yaw = "tangent" }
gains = { position_pole = 1.0, attitude_pole = 10.0, yaw_pole = 1.5 }
[sample]
n = 4
dists = { "scale.attitude.kp" = { loguniform = [0.5, 2.0] } }
[reduce]
tracking = {}
[sweep]
seed = 3
"""


def test_closed_loop_spec_equals_the_api(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(CLOSED_SPEC)
    ds = sw.load_spec(path).run_sweep()
    run = sw.ClosedLoopRun(fr.ClosedLoop(VEH), HELIX, GAINS, q0=Q0, steps=200)
    xr.testing.assert_identical(
        ds, sw.sweep(run, sw.sample(4, {"scale.attitude.kp": sw.LogUniform(0.5, 2.0)}), reduce=sw.Tracking(), seed=3)
    )


@pytest.mark.parametrize(
    "edit, key",
    [
        (("steps = 60", 'steps = "x"'), "run.steps"),
        (('kind = "open_loop"', 'kind = "open"'), "run.kind"),
        (("mass = 1.25 }", "mas = 1.25 }"), "run.vehicle.mas"),
        (('u = "paper"', "u = { amplitude = 1.0 }"), "run.u.offset"),
        (("num = 3", "num = 0"), "axes.mass.num"),
        (('"q0.eta2" = [', '"q0.phi" = ['), "axes"),
        (("final = {}", "finale = {}"), "reduce.finale"),
        (("stability = true", "stability = { evry = 2 }"), "reduce.stability"),
        (("chunk = 2", "chunks = 2"), "sweep.chunks"),
        (("[sweep]", "[sweeep]"), "sweeep"),
        (("steps = 60", "steps = 60\ndt = -1.0"), "run"),
    ],
)
def test_spec_errors_name_the_key(tmp_path, edit, key):
    text = SPEC.replace(*edit)
    assert text != SPEC
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(sw.spec.SpecError, match=f"sweep spec: {key}"):
        sw.load_spec(path)
    assert sweep_cli.main(["sweep", str(path), "--in-process"]) == 2


def test_spec_file_errors(tmp_path):
    with pytest.raises(sw.spec.SpecError, match="cannot read"):
        sw.load_spec(tmp_path / "missing.toml")
    (tmp_path / "t.toml").write_text("[run\n")
    with pytest.raises(sw.spec.SpecError, match="not valid TOML"):
        sw.load_spec(tmp_path / "t.toml")
    with pytest.raises(sw.spec.SpecError, match="exactly one of \\[axes\\]"):
        sw.load_spec({"run": {"kind": "open_loop", "steps": 1}, "reduce": {"final": {}}})


def test_cli_in_process_writes_netcdf(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SPEC)
    assert sweep_cli.main(["sweep", str(path), "--in-process", "--out", str(tmp_path / "r.nc")]) == 0
    out = capsys.readouterr().out
    assert "status: ok 3, singularity 3" in out
    with xr.open_dataset(tmp_path / "r.nc") as ds:
        assert ds.final.shape == (3, 2, 12)
    assert sweep_cli.main(["sweep", str(path), "--in-process", "--out", str(tmp_path / "r.txt")]) == 2


# ----------------------------------------------------------------------------- cluster


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.mark.parametrize("chunk", [5, 64])
def test_cluster_grid_is_bit_identical_to_in_process(client, chunk):
    red = [sw.Final(), sw.Stability(), sw.Extrema(["z"], every=10)]
    local = sw.sweep(open_run(), GRID, reduce=red, chunk=4096)
    xr.testing.assert_identical(sw.sweep(open_run(), GRID, reduce=red, client=client, chunk=chunk), local)


def test_cluster_large_job_travels_as_one_task(client, monkeypatch):
    from fastrotor.sweep import execute

    monkeypatch.setattr(execute, "JOB_INLINE_BYTES", 0)  # as for long held inputs
    base = U(np.arange(STEPS) * 0.01)
    run = open_run(u=base, steps=None)
    axes = {"u.add.1": [0.0, 2.0], "mass": [1.2, 1.3, 1.4]}
    xr.testing.assert_identical(
        sw.sweep(run, axes, reduce=sw.Final(), client=client, chunk=2), sw.sweep(run, axes, reduce=sw.Final())
    )


@pytest.mark.parametrize("chunk", [3, 50])
def test_cluster_sample_is_bit_identical_to_in_process(client, chunk):
    s = sw.sample(
        50, {"mass": sw.Uniform(1.1, 1.4), "q0.eta2": sw.Uniform(-1.2, 1.2), "u.offset.3": sw.Choice([476.0, 476.5])}
    )
    local = sw.sweep(open_run(), s, reduce=[sw.Final(), sw.BlockRMSE()], seed=11)
    xr.testing.assert_identical(
        sw.sweep(open_run(), s, reduce=[sw.Final(), sw.BlockRMSE()], seed=11, client=client, chunk=chunk), local
    )


def test_cluster_closed_loop_is_bit_identical_to_in_process(client):
    local = sw.sweep(closed_run(), CL_GRID, reduce=[sw.Stability(), sw.Tracking()], chunk=8)
    xr.testing.assert_identical(
        sw.sweep(closed_run(), CL_GRID, reduce=[sw.Stability(), sw.Tracking()], client=client, chunk=3), local
    )


def test_cluster_cli_with_scheduler_address(client, tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SPEC)
    addr = client.scheduler.address
    assert sweep_cli.main(["sweep", str(path), "--scheduler", addr, "--out", str(tmp_path / "r.zarr")]) == 0
    assert "status: ok 3, singularity 3" in capsys.readouterr().out
    xr.testing.assert_identical(
        xr.open_zarr(tmp_path / "r.zarr", consolidated=False).load(), sw.load_spec(path).run_sweep()
    )


def test_worker_killed_mid_sweep_loses_and_duplicates_nothing(client):
    # 16 chunks of 1.3 M steps each; a worker process is killed while it runs one, after two
    # chunks have come back. Dask reschedules the lost chunk; the result is assembled by chunk.
    run = open_run(steps=20000)
    axes = {"mass": np.linspace(1.1, 1.4, 16), "q0.eta2": [0.0, 0.1, 0.2, SING], "q0.eta1": np.linspace(-0.3, 0.3, 16)}
    red = sw.Final()
    local = sw.sweep(run, axes, reduce=red, chunk=64)
    pids = client.run(os.getpid)  # worker address -> its process id
    before = set(pids)
    box = {}

    def go():
        box["ds"] = sw.sweep(run, axes, reduce=red, client=client, chunk=64)

    def chunks(dask_scheduler):
        return sum(1 for k in dask_scheduler.tasks if "fastrotor-sweep-chunk" in str(k))

    th = threading.Thread(target=go)
    th.start()
    victim = None
    seen = 0
    deadline = time.monotonic() + 120
    while victim is None and th.is_alive() and time.monotonic() < deadline:
        left = client.run_on_scheduler(chunks)
        seen = max(seen, left)
        busy = [w for w, keys in client.processing().items() if any("fastrotor-sweep-chunk" in str(k) for k in keys)]
        if busy and seen == 16 and left <= 14:
            victim = busy[0]
        else:
            time.sleep(0.01)
    assert victim is not None, "the sweep ended before a worker could be killed mid-sweep"
    os.kill(pids[victim], signal.SIGKILL)  # the worker process dies mid-chunk
    th.join(timeout=300)
    assert not th.is_alive()
    assert victim in before and victim not in set(client.scheduler_info()["workers"])
    xr.testing.assert_identical(box["ds"], local)
    assert (box["ds"].status.sel({"q0.eta2": SING}) == sw.STATUS.index("singularity")).all()
    client.wait_for_workers(2, timeout=60)


# ---------------------------------------------------------------------------- gain map


def test_gain_map_example_shows_the_larger_rel_region(tmp_path):
    import importlib.util

    path = os.path.join(os.path.dirname(__file__), os.pardir, "examples", "gain_map.py")
    spec = importlib.util.spec_from_file_location("gain_map_example", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    maps = mod.gain_map(6, 6.0, progress=False)
    el, rel = maps["el"], maps["rel"]
    assert el.stable.dims == ("scale.attitude.kp", "scale.attitude.ki")
    # Nominal gains: both stable; Kp at 14.5 x nominal (beyond E-L's limit on this helix, within
    # r-E-L's): E-L leaves the attitude bound, r-E-L stays stable.
    near = {"scale.attitude.kp": 1.0, "scale.attitude.ki": 1.0}
    assert bool(el.stable.sel(near, method="nearest")) and bool(rel.stable.sel(near, method="nearest"))
    high = {"scale.attitude.kp": 14.5, "scale.attitude.ki": 0.01}
    assert not bool(el.stable.sel(high, method="nearest")) and bool(rel.stable.sel(high, method="nearest"))
    assert int(rel.stable.sum()) > int(el.stable.sum())
    mod.plot(maps, str(tmp_path / "map.png"))
    assert (tmp_path / "map.png").stat().st_size > 10_000
