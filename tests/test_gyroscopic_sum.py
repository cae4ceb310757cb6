"""The gyroscopic-sum switch ``Vehicle.gyroscopic_sum`` (docs/design.md sections 2 and 7):
validated, carried by every path that carries a vehicle (files, batches, fits, the closed loop,
the MuJoCo plant), and the unsigned MuJoCo plant agrees with the unsigned models.

N-E = r-E-L under it: ``tests/test_equivalence.py::test_unsigned_gyroscopic_sum_keeps_rel_equal_to_ne``.
"""

from __future__ import annotations

import numpy as np
import pytest

import fastrotor as fr
from fastrotor.simulator import VehicleBatch


def luukkonen(gyroscopic_sum: str = "signed") -> fr.Vehicle:
    return fr.Vehicle.preset("luukkonen").replace(gyroscopic_sum=gyroscopic_sum)


def test_default_names_and_validation():
    assert fr.GYROSCOPIC_SUMS == ("signed", "unsigned")
    for name in fr.PRESETS:
        assert fr.Vehicle.preset(name).gyroscopic_sum == "signed"
    assert luukkonen("UNSIGNED").gyroscopic_sum == "unsigned"
    assert luukkonen("unsigned") != luukkonen("signed")
    assert luukkonen("unsigned") == luukkonen(" unsigned ")
    with pytest.raises(ValueError, match=r"gyroscopic_sum must be 'signed' .* or 'unsigned' .*got 'absolute'"):
        luukkonen("absolute")
    with pytest.raises(TypeError, match=r"gyroscopic_sum must be one of \['signed', 'unsigned'\].*got int 1"):
        luukkonen(1)
    with pytest.raises(ValueError, match="gyroscopic_sum"):
        VehicleBatch.around(luukkonen(), 2).__class__(
            **{**VehicleBatch.around(luukkonen(), 2).fields(), "gyroscopic_sum": "x"}
        )


def test_files_and_dicts_round_trip(tmp_path):
    v = luukkonen("unsigned")
    assert v.to_dict()["gyroscopic_sum"] == "unsigned"
    path = tmp_path / "v.toml"
    v.to_toml(path)
    assert 'gyroscopic_sum = "unsigned"' in path.read_text()
    assert fr.Vehicle.from_toml(path) == v
    # Files written before the switch existed read as signed.
    text = "\n".join(line for line in path.read_text().splitlines() if not line.startswith("gyroscopic_sum"))
    path.write_text(text)
    assert fr.Vehicle.from_toml(path).gyroscopic_sum == "signed"


def test_batches_carry_it():
    v = luukkonen("unsigned")
    b = VehicleBatch.around(v, 3, mass=[0.4, 0.45, 0.5])
    assert b.gyroscopic_sum == "unsigned" and b.vehicle(1).gyroscopic_sum == "unsigned"
    assert VehicleBatch.stack([v, v]).gyroscopic_sum == "unsigned"
    with pytest.raises(ValueError, match=r"vehicles\[1\]\.gyroscopic_sum must be 'unsigned'"):
        VehicleBatch.stack([v, luukkonen()])


def _tumble(v: fr.Vehicle, **kw):
    sim = fr.Simulator(v, model="rel", dt=0.01, **kw)
    q0 = np.zeros(12)
    q0[9:12] = [0.3, -0.2, 0.4]
    return sim, q0


def test_rollouts_batches_and_kernels_follow_the_vehicle():
    signed, unsigned = luukkonen(), luukkonen("unsigned")
    u = fr.Sinusoid.paper()
    for kernel in fr.KERNELS:
        if kernel != "reference" and kernel not in ("auto",):
            try:
                fr.Simulator(signed, kernel=kernel)
            except ValueError:
                continue  # not on this CPU
        sim_s, q0 = _tumble(signed, kernel=kernel)
        sim_u, _ = _tumble(unsigned, kernel=kernel)
        a, b = sim_s.rollout(q0, u, steps=200), sim_u.rollout(q0, u, steps=200)
        assert np.max(np.abs(a - b)) > 1e-3, kernel
        # Per-trajectory vehicles: the batch row equals the vehicle flown alone, bit for bit.
        batch = VehicleBatch.around(unsigned, 3, mass=[0.46, 0.468, 0.47])
        rows = sim_s.rollout(np.tile(q0, (3, 1)), u, steps=200, vehicles=batch)
        alone = fr.Simulator(batch.vehicle(1), model="rel", dt=0.01, kernel=kernel).rollout(q0, u, steps=200)
        assert np.array_equal(rows[1], alone), kernel
        assert np.array_equal(rows[1], b), kernel


def test_unsigned_torque_is_the_documented_formula():
    """At eta = 0 (W = I), eta_ddot(unsigned) - eta_ddot(signed) = J^-1 (-Jr (omega x e3) (U - S))."""
    signed, unsigned = luukkonen(), luukkonen("unsigned")
    q = np.zeros(12)
    q[9:12] = [0.7, -1.1, 0.3]
    u = np.array([470.0, 480.0, 475.0, 478.0])
    spins = np.array([r.spin for r in signed.rotors], dtype=float)
    d_s = fr.Simulator(signed, model="ne").derivative(q, u)
    d_u = fr.Simulator(unsigned, model="ne").derivative(q, u)
    dm = -signed.rotor_inertia * np.cross(q[9:12], [0.0, 0.0, 1.0]) * (u.sum() - spins @ u)
    np.testing.assert_allclose(d_u[9:12] - d_s[9:12], np.linalg.solve(signed.inertia, dm), rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(d_u[:9], d_s[:9])


def test_identify_keeps_the_switch():
    from fastrotor import identify

    true = luukkonen("unsigned")
    tables = identify.error_tables(true, (0.01,), duration=5.0)
    signed_tables = identify.error_tables(luukkonen(), (0.01,), duration=5.0)
    assert tables["0.01"]["el"]["eta"] != signed_tables["0.01"]["el"]["eta"]
    fit = identify.fit_tables(
        true.replace(rotor_inertia=2.5e-5), {"0.01": {"el": tables["0.01"]["el"]}}, ["rotor_inertia"], duration=5.0
    )
    assert fit.vehicle.gyroscopic_sum == "unsigned"
    assert fit.values["rotor_inertia"] == pytest.approx(true.rotor_inertia, rel=1e-4)


mujoco = pytest.importorskip("mujoco")


def test_unsigned_mujoco_plant_agrees_with_the_unsigned_models():
    """The MuJoCo plant with every hinge spinning one way (its own multibody dynamics, not our
    formula) agrees with N-E and r-E-L under the unsigned sum to integration error, and is far
    from the signed models."""
    from fastrotor.mujoco import MujocoPlant

    dt, n = 1e-3, 500
    unsigned = luukkonen("unsigned")
    q0 = np.zeros(12)
    q0[9:12] = [0.5, -0.8, 0.6]
    u = np.tile(unsigned.hover_speed * np.array([1.01, 0.99, 1.0, 1.005]), (n, 1))
    plant = MujocoPlant(unsigned, dt=dt)
    r = plant.rollout(q0, u)
    assert r.max_rotor_speed_deviation < 1e-5
    # The hinges all spin counter-clockwise (qvel > 0) while the yaw drag keeps its spins.
    assert np.all(plant.data.qvel[plant._hinge_dof] > 0)
    errs = {}
    for g in ("unsigned", "signed"):
        for model in ("ne", "rel"):
            ours = fr.Simulator(luukkonen(g), model=model, scheme="ode4", dt=dt).rollout(q0, u)
            errs[g, model] = float(np.max(np.abs(ours[:, 9:12] - r.q[:, 9:12])))
    for model in ("ne", "rel"):
        assert errs["unsigned", model] < 1e-5, errs
        assert errs["signed", model] > 100 * errs["unsigned", model], errs


def test_unsigned_mujoco_rotor_acceleration_reaction():
    """Rotors 1 (s = +1) and 2 (s = -1) pump together: the signed momentum rate cancels, the
    unsigned one is 2 Jr u_dot; MuJoCo's unsigned plant follows the unsigned model with the
    rotor-acceleration reaction on (u_dot exact for the sinusoid), not the one without."""
    from fastrotor.mujoco import MujocoPlant

    v = luukkonen("unsigned")
    dt, n = 1e-4, 2000
    h = v.hover_speed
    sine = fr.Sinusoid(offset=[h, h, h, h + 0.05], amplitude=[40.0, 40.0, 0.0, 0.0], omega=20.0)
    t_mid = dt * (np.arange(n) + 0.5)
    r = MujocoPlant(v, dt=dt).rollout(np.zeros(12), sine(t_mid))
    yaw = {}
    for ra in (True, False):
        q = fr.Simulator(v, model="ne", scheme="ode4", dt=dt, rotor_acceleration=ra).rollout(
            np.zeros(12), sine, steps=n
        )
        yaw[ra] = q[:, 11]
    effect = np.max(np.abs(yaw[True] - yaw[False]))
    assert effect > 1e-2
    assert np.max(np.abs(r.q[:, 11] - yaw[True])) < 1e-2 * effect


def test_closed_loop_plant_follows_it():
    """The closed-loop plants take the vehicle's sum (the Rust plant and its controller's
    gyroscopic compensation through the vehicle, the MuJoCo plant through its hinges): a hover
    recovering from an attitude and rate offset differs between the signed and unsigned vehicle."""
    from fastrotor.control import Hover

    gains = fr.Gains.triple_pole(position=1.0, attitude=10.0, yaw=1.5)
    q0 = np.zeros(12)
    q0[3:6] = [0.05, -0.05, 0.05]
    q0[9:12] = [1.0, -1.0, 0.5]
    out = {}
    for g in ("signed", "unsigned"):
        for plant in ("ne", "mujoco"):
            loop = fr.ClosedLoop(luukkonen(g), plant=plant, compensation="rel", dt=1e-3, control_every=2)
            res = loop.run(q0, Hover(position=[0.0, 0.0, 0.0]), gains, duration=1.0)
            assert res.q is not None and res.status == "bounded", (g, plant, res.status)
            out[g, plant] = np.asarray(res.q)
    for plant in ("ne", "mujoco"):
        assert np.max(np.abs(out["signed", plant] - out["unsigned", plant])) > 1e-5, plant
