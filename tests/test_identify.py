"""System identification (issue 16): fastrotor.identify fits vehicle parameters to trajectories
and to error tables. Synthetic flights of known vehicles, short and coarse to keep CPU small."""

from __future__ import annotations

import doctest
import subprocess
import sys
import warnings

import numpy as np
import pytest

import fastrotor as fr
from fastrotor import identify
from fastrotor.identify import IdentifiabilityWarning

TRUE = fr.Vehicle.preset("luukkonen")
DT = 0.01
#: Rotor speeds around Luukkonen's hover (620 rad/s) that roll, pitch and yaw the vehicle.
EXCITING = fr.Sinusoid(offset=[625, 605, 615, 635], amplitude=[25, 20, 15, 20], omega=[3, 5, 4, 7], phase=[0, 1, 2, 3])
#: Measurement noise per state (m, rad, m/s, rad/s).
SIGMA = np.array([1e-3] * 6 + [1e-2] * 6)
TRUTH = {
    "mass": 0.468,
    "inertia.xx": 4.856e-3,
    "inertia.yy": 4.856e-3,
    "inertia.zz": 8.801e-3,
    "k_drag": 1.14e-7,
    "rotor_inertia": 3.357e-5,
}


def flight(vehicle, u, steps, q0=None, noise=None, seed=0, model="ne"):
    q = fr.Simulator(vehicle, model=model, dt=DT).rollout(np.zeros(12) if q0 is None else q0, u, steps=steps)
    if noise is not None:
        q = q + np.random.default_rng(seed).normal(size=q.shape) * noise
    return q


#: A wrong starting guess for every parameter of TRUTH.
GUESS = dict(mass=0.4, inertia=[4e-3, 5.5e-3, 9e-3], k_drag=1.5e-7, rotor_inertia=2e-5)


def guess_sim(model="ne", **changes):
    """A simulator of the true vehicle with ``changes`` (the parameters to be fitted)."""
    return fr.Simulator(TRUE.replace(**changes), model=model, dt=DT)


def assert_within(fit, truth, sigmas=4.0, max_relative_sigma=0.05):
    for name, value in truth.items():
        err, sd = fit.values[name] - value, fit.stderr[name]
        assert fit.identifiable[name], (name, fit.summary())
        assert abs(err) < sigmas * sd, (name, err, sd, fit.summary())
        assert sd < max_relative_sigma * abs(value), (name, sd, value)


# -- recovering known parameters -------------------------------------------------------------------


def test_recovers_parameters_of_a_noisy_flight_within_the_stated_uncertainty():
    q = flight(TRUE, EXCITING, 80, noise=SIGMA, seed=1)
    fit = identify.fit_trajectories(
        guess_sim(**GUESS), np.zeros(12), EXCITING, q, list(TRUTH), weights=1 / SIGMA, absolute_sigma=True
    )
    assert fit.success
    assert_within(fit, TRUTH)
    # the estimated noise level agrees with the true one (weights = 1/sigma: residual variance ~ 1)
    assert 0.8 < 2 * fit.cost / (fit.residuals.size - len(TRUTH)) < 1.2
    assert fit.vehicle.mass == pytest.approx(fit.values["mass"]) and fit.vehicle.k_thrust == TRUE.k_thrust
    np.testing.assert_allclose(np.diag(fit.vehicle.inertia), [fit.values[f"inertia.{a}"] for a in ("xx", "yy", "zz")])
    np.testing.assert_allclose(np.diag(fit.correlation), 1.0)
    assert fit.covariance.shape == (6, 6) and np.allclose(fit.covariance, fit.covariance.T)
    # every Jacobian evaluates its 6 candidates in one rollout: rollouts ~ iterations, not x parameters
    assert fit.rollouts <= 2 * fit.iterations + 4
    assert fit.trajectories >= 6 * fit.iterations
    assert fit.predicted[0].shape == q.shape
    np.testing.assert_allclose(fit.errors[0], fit.predicted[0] - q)


def test_standard_errors_match_the_spread_over_noise_draws():
    """Over 24 noise draws, the fitted values scatter as the reported standard errors say."""
    truth = {"mass": TRUE.mass, "inertia.zz": TRUE.inertia[2, 2]}
    clean = flight(TRUE, EXCITING, 40)
    sim = guess_sim(mass=0.4, inertia=[4.856e-3, 4.856e-3, 8e-3])
    errs, sds = [], []
    for seed in range(24):
        q = clean + np.random.default_rng(100 + seed).normal(size=clean.shape) * SIGMA
        fit = identify.fit_trajectories(sim, np.zeros(12), EXCITING, q, list(truth), weights=1 / SIGMA)
        errs.append([fit.values[n] - v for n, v in truth.items()])
        sds.append([fit.stderr[n] for n in truth])
    errs, sds = np.array(errs), np.array(sds)
    z = errs / sds
    assert np.mean(np.abs(z) < 2) >= 0.8  # ~95% expected
    spread = errs.std(axis=0, ddof=1)
    np.testing.assert_allclose(spread, sds.mean(axis=0), rtol=0.5)


def test_noise_free_flight_recovers_parameters_to_high_precision_with_central_differences():
    q = flight(TRUE, EXCITING, 60)
    fit = identify.fit_trajectories(guess_sim(**GUESS), np.zeros(12), EXCITING, q, list(TRUTH), jacobian="central")
    for name, value in TRUTH.items():
        assert fit.values[name] == pytest.approx(value, rel=1e-6), name
    assert fit.cost < 1e-18


def test_partial_noisy_states_positions_and_angles_only_with_missing_samples():
    q = flight(TRUE, EXCITING, 80, noise=SIGMA, seed=2)
    q[::7, 0:3] = np.nan  # dropped position samples
    q[:, 6:] = 1e3  # rates are not measured: garbage that must not be used
    truth = {k: TRUTH[k] for k in ("mass", "inertia.xx", "inertia.yy", "inertia.zz", "k_drag")}
    sim = guess_sim(**{**GUESS, "rotor_inertia": TRUE.rotor_inertia})
    fit = identify.fit_trajectories(sim, np.zeros(12), EXCITING, q, list(truth), states=["p", "eta"], weights=1 / SIGMA)
    assert_within(fit, truth)
    assert fit.residuals.size == 81 * 6 - 12 * 3
    assert np.isnan(fit.errors[0][:, 6:]).all() and np.isnan(fit.errors[0][0, 0:3]).all()
    # the same selection as indices and as a mask
    by_index = identify.fit_trajectories(
        sim, np.zeros(12), EXCITING, q, list(truth), states=[0, 1, 2, 3, 4, 5], weights=1 / SIGMA
    )
    mask = np.zeros(q.shape, bool)
    mask[:, :6] = True
    by_mask = identify.fit_trajectories(sim, np.zeros(12), EXCITING, q, list(truth), states=mask, weights=1 / SIGMA)
    for other in (by_index, by_mask):
        assert other.values == pytest.approx(fit.values, rel=1e-9)


def test_several_flights_of_mixed_inputs_and_lengths():
    rng = np.random.default_rng(3)
    second = fr.Sinusoid(offset=[610, 630, 620, 615], amplitude=[10, 30, 5, 25], omega=[6, 2, 3, 5])
    held = 620 + rng.uniform(-30, 30, (50, 4))
    held_short = 620 + rng.uniform(-30, 30, (30, 4))
    q0s = [np.zeros(12), np.r_[0, 0, 1, 0.1, -0.1, 0.2, 0, 0, 0, 0.5, 0, 0], np.zeros(12), np.zeros(12)]
    inputs = [EXCITING, second, held, held_short]
    steps = [40, 60, 50, 30]
    measured = [flight(TRUE, u, s, q0=x) for u, s, x in zip(inputs, steps, q0s)]
    fit = identify.fit_trajectories(guess_sim(**GUESS), q0s, inputs, measured, list(TRUTH), jacobian="central")
    for name, value in TRUTH.items():
        assert fit.values[name] == pytest.approx(value, rel=1e-6), name
    assert [p.shape for p in fit.predicted] == [m.shape for m in measured]
    # 3 rollout calls per evaluation: one per distinct Sinusoid, one for all held-array flights
    assert fit.rollouts % 3 == 0
    # flights add information: the first flight alone gives larger standard errors
    q_noisy = [m + np.random.default_rng(10 + i).normal(size=m.shape) * SIGMA for i, m in enumerate(measured)]
    names = ["mass", "inertia.xx", "inertia.yy"]
    sim = guess_sim(mass=0.4, inertia=[4e-3, 5.5e-3, TRUE.inertia[2, 2]])
    both = identify.fit_trajectories(sim, q0s, inputs, q_noisy, names, weights=1 / SIGMA)
    one = identify.fit_trajectories(sim, q0s[0], inputs[0], q_noisy[0], names, weights=1 / SIGMA)
    assert all(both.stderr[n] < one.stderr[n] for n in names)


def test_per_flight_steps_masks_and_weights():
    second = fr.Sinusoid(offset=[610, 630, 620, 615], amplitude=[10, 30, 5, 25], omega=[6, 2, 3, 5])
    measured = [flight(TRUE, EXCITING, 30), flight(TRUE, second, 40)]
    masks = [np.ones((31, 12), bool), np.zeros((41, 12), bool)]
    masks[1][:, :3] = True  # only positions in the second flight
    weights = [np.full((31, 12), 2.0), np.ones((41, 12))]
    sim = guess_sim(mass=0.4, inertia=[4e-3, 5.5e-3, 9e-3])
    names = ["mass", "inertia.xx", "inertia.yy", "inertia.zz"]
    fit = identify.fit_trajectories(
        sim, np.zeros(12), [EXCITING, second], measured, names, steps=[30, 40], states=masks, weights=weights
    )
    assert fit.residuals.size == 31 * 12 + 41 * 3
    for n, v in zip(names, [TRUE.mass, *np.diag(TRUE.inertia)]):
        assert fit.values[n] == pytest.approx(v, rel=1e-6), n
    with pytest.raises(ValueError, match=r"states\[1\] must be a boolean mask of shape \(41, 12\)"):
        identify.fit_trajectories(sim, np.zeros(12), [EXCITING, second], measured, names, states=[masks[0], masks[0]])
    with pytest.raises(ValueError, match=r"steps\[1\] must equal the number of input rows 40"):
        identify.fit_trajectories(
            sim, np.zeros(12), np.full((40, 4), 620.0), [measured[1], measured[1]], names, steps=[40, 41]
        )


def test_full_inertia_with_products_of_inertia():
    j = np.array([[5.0e-3, 4e-4, -3e-4], [4e-4, 6.0e-3, 2e-4], [-3e-4, 2e-4, 9.0e-3]])
    true = TRUE.replace(inertia=j)
    q = flight(true, EXCITING, 60)
    names = ["inertia.xx", "inertia.yy", "inertia.zz", "inertia.xy", "inertia.xz", "inertia.yz"]
    fit = identify.fit_trajectories(fr.Simulator(TRUE, model="ne", dt=DT), np.zeros(12), EXCITING, q, names)
    np.testing.assert_allclose(fit.vehicle.inertia, j, rtol=1e-6, atol=1e-10)
    assert fit.values["inertia.xz"] == pytest.approx(-3e-4, rel=1e-5)


def test_arm_length_and_rotor_positions_and_the_other_models():
    arm = TRUE.replace(rotors=fr.layout("quad_plus", 0.25))
    q = flight(arm, EXCITING, 50, model="rel")
    fit = identify.fit_trajectories(fr.Simulator(TRUE, model="rel", dt=DT), np.zeros(12), EXCITING, q, ["arm_length"])
    assert fit.values["arm_length"] == pytest.approx(0.25, rel=1e-7)
    moved = TRUE.replace(rotors=(fr.Rotor((0.2, 0.01, 0.0), 1),) + TRUE.rotors[1:])
    q = flight(moved, EXCITING, 50, model="el")
    fit = identify.fit_trajectories(
        fr.Simulator(TRUE, model="el", dt=DT), np.zeros(12), EXCITING, q, ["rotors[0].x", "rotors[0].y"]
    )
    assert fit.values["rotors[0].x"] == pytest.approx(0.2, rel=1e-6)
    assert fit.values["rotors[0].y"] == pytest.approx(0.01, rel=1e-5)


# -- identifiability ---------------------------------------------------------------------------------


def hover_data(noise=1e-3):
    t = np.arange(60) * DT
    u = np.repeat((TRUE.hover_speed + 10 * np.sin(4 * t))[:, None], 4, axis=1)  # equal speeds: no moments
    return u, flight(TRUE, u, 60, noise=noise, seed=4)


def test_hover_only_data_flags_the_inertia_and_still_fits_the_mass():
    u, q = hover_data()
    sim = fr.Simulator(TRUE.replace(mass=0.5), model="ne", dt=DT)
    with pytest.warns(IdentifiabilityWarning, match=r"inertia\.xx=inertia\.yy, inertia\.zz"):
        fit = identify.fit_trajectories(sim, np.zeros(12), u, q, ["mass", ("inertia.xx", "inertia.yy"), "inertia.zz"])
    assert fit.identifiable == {"mass": True, "inertia.xx=inertia.yy": False, "inertia.zz": False}
    assert not fit.all_identifiable
    assert np.isinf(fit.stderr["inertia.zz"]) and np.isnan(fit.correlation[0, 2])
    assert abs(fit.values["mass"] - TRUE.mass) < 4 * fit.stderr["mass"]
    assert "NOT IDENTIFIABLE" in fit.summary()
    assert any(set(d) >= {"inertia.zz"} for d in fit.unidentifiable_directions)


def test_scaling_every_mass_like_parameter_together_is_one_direction():
    """Trajectories under known speeds see only ratios (k/m, k l/J, b/J, Jr/J): scaling m, k,
    b, J and Jr by one factor changes nothing, and the fit says which direction."""
    q = flight(TRUE, EXCITING, 80, noise=SIGMA, seed=5)
    names = ["mass", "k_thrust", "inertia.xx", "inertia.yy", "inertia.zz", "k_drag", "rotor_inertia"]
    with pytest.warns(IdentifiabilityWarning, match="mass, k_thrust"):
        fit = identify.fit_trajectories(guess_sim(**GUESS), np.zeros(12), EXCITING, q, names, weights=1 / SIGMA)
    assert not any(fit.identifiable.values())
    (direction,) = fit.unidentifiable_directions
    np.testing.assert_allclose([direction[n] for n in names], direction["mass"], rtol=1e-3)  # equal relative changes
    # the ratios are determined even though the values are not
    assert fit.values["k_thrust"] / fit.values["mass"] == pytest.approx(TRUE.k_thrust / TRUE.mass, rel=1e-3)
    # with the thrust coefficient known (a thrust stand), the rest is identifiable
    fit = identify.fit_trajectories(
        guess_sim(**GUESS), np.zeros(12), EXCITING, q, [n for n in names if n != "k_thrust"], weights=1 / SIGMA
    )
    assert fit.all_identifiable


# -- constraints ---------------------------------------------------------------------------------------


def test_triangle_inequality_is_enforced_when_the_data_want_to_violate_it():
    """Data from an unphysical inertia (J_zz > J_xx + J_yy, allowed by Vehicle which checks
    only SPD): the fit ends on the physical limit J_zz = J_xx + J_yy, not beyond."""
    bad = TRUE.replace(inertia=[4e-3, 4e-3, 1.2e-2])
    q = flight(bad, EXCITING, 60)
    fit = identify.fit_trajectories(
        fr.Simulator(TRUE, model="ne", dt=DT), np.zeros(12), EXCITING, q, ["inertia.xx", "inertia.yy", "inertia.zz"]
    )
    xx, yy, zz = (fit.values[f"inertia.{a}"] for a in ("xx", "yy", "zz"))
    assert zz <= xx + yy + 1e-15
    assert zz == pytest.approx(xx + yy, rel=1e-6)  # the constraint is active
    assert fit.at_bound["inertia.zz"]
    # one entry free, bounded by the others: J_zz stops at J_xx + J_yy
    q = flight(TRUE.replace(inertia=[4.856e-3, 4.856e-3, 1.2e-2]), EXCITING, 60)
    fit1 = identify.fit_trajectories(fr.Simulator(TRUE, model="ne", dt=DT), np.zeros(12), EXCITING, q, ["inertia.zz"])
    assert fit1.values["inertia.zz"] == pytest.approx(2 * TRUE.inertia[0, 0], rel=1e-9)
    assert fit1.at_bound["inertia.zz"]


def test_rotor_inertia_fits_inside_j():
    """n Jr <= J_zz: data from rotors too heavy for the frame (allowed by Vehicle) make a fit of
    Jr alone stop on the bound J_zz / n; with J_zz fitted too, candidates beyond it are not
    valid vehicles; a start beyond it is an error naming the constraint."""
    from fastrotor.identify.parameters import Parametrization

    n, jzz = TRUE.n_rotors, TRUE.inertia[2, 2]
    heavy = TRUE.replace(rotor_inertia=1.5 * jzz / n)
    q = flight(heavy, EXCITING, 60)
    fit = identify.fit_trajectories(fr.Simulator(TRUE, model="ne", dt=DT), np.zeros(12), EXCITING, q, ["rotor_inertia"])
    assert fit.values["rotor_inertia"] == pytest.approx(jzz / n, rel=1e-9)
    assert fit.at_bound["rotor_inertia"]
    # The same data from a feasible Jr just inside the bound: recovered, not at the bound.
    inside = TRUE.replace(rotor_inertia=0.8 * jzz / n)
    fit = identify.fit_trajectories(
        fr.Simulator(TRUE, model="ne", dt=DT), np.zeros(12), EXCITING, flight(inside, EXCITING, 60), ["rotor_inertia"]
    )
    assert fit.values["rotor_inertia"] == pytest.approx(0.8 * jzz / n, rel=1e-6)
    assert not fit.at_bound["rotor_inertia"]
    # Both fitted: a candidate with n Jr > J_zz is not a valid vehicle, one inside is.
    p = Parametrization(TRUE, ["inertia.zz", "rotor_inertia"])
    theta = np.array([[jzz, 0.9 * jzz / n], [jzz, 1.1 * jzz / n], [0.5 * jzz, 0.6 * jzz / n]])
    _, valid = p.fields(theta)
    np.testing.assert_array_equal(valid, [True, False, False])
    with pytest.raises(ValueError, match=r"n Jr <= J_zz"):
        Parametrization(TRUE, ["rotor_inertia"], x0={"rotor_inertia": 1.1 * jzz / n})
    with pytest.raises(ValueError, match=r"n Jr <= J_zz"):
        Parametrization(TRUE, ["rotor_inertia"], bounds={"rotor_inertia": (1.1 * jzz / n, 1.0)})
    with pytest.raises(ValueError, match=r"n Jr <= J_zz"):
        Parametrization(heavy, ["inertia.zz"])


def test_flat_body_limit_is_reachable_and_bounds_hold():
    flat = TRUE.replace(inertia=[4e-3, 5e-3, 9e-3])  # J_zz = J_xx + J_yy exactly
    q = flight(flat, EXCITING, 50)
    fit = identify.fit_trajectories(
        guess_sim(inertia=[4.5e-3, 4.5e-3, 8e-3]), np.zeros(12), EXCITING, q, ["inertia.xx", "inertia.yy", "inertia.zz"]
    )
    assert fit.at_bound["inertia.zz"]
    np.testing.assert_allclose(
        np.diag(fit.vehicle.inertia), [4e-3, 5e-3, 9e-3], rtol=2e-5
    )  # trf converges slowly onto a bound
    # a user bound that excludes the truth is respected
    fit = identify.fit_trajectories(
        guess_sim(mass=0.4), np.zeros(12), EXCITING, flight(TRUE, EXCITING, 50), ["mass"], bounds={"mass": (0.3, 0.45)}
    )
    assert fit.values["mass"] == pytest.approx(0.45, rel=1e-6) and fit.at_bound["mass"]
    # k_drag >= 0 is reachable: data from b = 0
    q0 = flight(TRUE.replace(k_drag=0.0), EXCITING, 50)
    fit = identify.fit_trajectories(guess_sim(mass=0.4, k_drag=1.5e-7), np.zeros(12), EXCITING, q0, ["k_drag", "mass"])
    assert fit.values["k_drag"] == 0.0 and fit.at_bound["k_drag"]
    assert fit.values["mass"] == pytest.approx(TRUE.mass, rel=1e-9)


# -- the global stage ------------------------------------------------------------------------------


def test_search_is_seeded_and_restarts_are_reported():
    q = flight(TRUE, EXCITING, 40)
    kw = dict(bounds={"mass": (0.2, 2.0)}, search=32, restarts=3, seed=7)
    sim = guess_sim(mass=0.4, inertia=[4.856e-3, 4.856e-3, 8e-3])
    a = identify.fit_trajectories(sim, np.zeros(12), EXCITING, q, ["mass", "inertia.zz"], **kw)
    b = identify.fit_trajectories(sim, np.zeros(12), EXCITING, q, ["mass", "inertia.zz"], **kw)
    assert a.values == b.values and a.local_fits == b.local_fits
    assert a.searched == 32 and len(a.local_fits) == 3
    assert a.local_fits[0][0] == a.start  # the start is always refined first
    assert a.local_fits[1][1] <= a.local_fits[2][1]  # then the lowest-cost screened points, in order
    assert min(f[2] for f in a.local_fits) == a.cost
    assert a.evaluations >= 32
    assert a.values["mass"] == pytest.approx(TRUE.mass, rel=1e-7)


# -- error tables ----------------------------------------------------------------------------------


def hover_vehicle():
    k = TRUE.mass * TRUE.gravity / (4 * 476.0**2)
    return TRUE.replace(k_thrust=k, k_drag=TRUE.k_drag * k / TRUE.k_thrust)


def test_error_tables_match_the_experiments_vehicle_by_vehicle():
    from fastrotor.experiments.scenario import rmse_against_ne, run_models

    v1 = hover_vehicle()
    v2 = v1.replace(rotor_inertia=2e-5, inertia=[5e-3, 5e-3, 9e-3])
    both = identify.error_tables([v1, v2], (0.01, 0.005), duration=3.0)
    for i, v in enumerate((v1, v2)):
        one = identify.error_tables(v, (0.01, 0.005), duration=3.0)
        for dt in (0.01, 0.005):
            ref = rmse_against_ne(run_models(v, dt, duration=3.0))
            for m in ("el", "rel"):
                for b in fr.BLOCKS:
                    assert one[repr(dt)][m][b] == ref[m][b]
                    assert both[repr(dt)][m][b][i] == ref[m][b]


def test_fit_tables_recovers_the_vehicle_that_made_the_tables():
    true = hover_vehicle().replace(inertia=[4.6e-3, 4.6e-3, 8.801e-3], rotor_inertia=2.0e-5)
    targets = identify.error_tables(true, (0.01,), duration=4.0)
    start = hover_vehicle()
    params = [("inertia.xx", "inertia.yy"), "rotor_inertia"]
    fit = identify.fit_tables(start, targets, params, duration=4.0)
    # (r-E-L vs N-E differences carry round-off of ~1e-7 of their value: the fit's floor)
    assert fit.values["inertia.xx=inertia.yy"] == pytest.approx(4.6e-3, rel=1e-5)
    assert fit.values["rotor_inertia"] == pytest.approx(2.0e-5, rel=1e-3)
    for m in ("el", "rel"):
        for b in fr.BLOCKS:
            assert fit.ratios["0.01"][m][b] == pytest.approx(1.0, abs=1e-5)
            assert fit.tables["0.01"][m][b] == pytest.approx(targets["0.01"][m][b], rel=1e-5)
    assert fit.vehicle.inertia[1, 1] == fit.vehicle.inertia[0, 0]
    # one rollout per model per evaluation batch (ne, el, rel)
    assert fit.rollouts % 3 == 0
    # a subset of cells (only r-E-L's), weighted
    other = identify.error_tables(true.replace(rotor_inertia=2.5e-5), (0.01,), duration=4.0)
    sub = {"0.01": {"rel": other["0.01"]["rel"]}}
    weights = {"0.01": {"rel": {"p": 1, "eta": 1, "pdot": 1, "etadot": 0}}}
    fit2 = identify.fit_tables(true, sub, ["rotor_inertia"], duration=4.0, weights=weights)
    assert fit2.values["rotor_inertia"] == pytest.approx(2.5e-5, rel=1e-3)
    assert set(fit2.ratios["0.01"]) == {"rel"} and set(fit2.tables["0.01"]) == {"rel"}
    assert fit2.residuals[-1] == 0.0  # the weight-0 cell
    # as many cells as parameters: an exact fit, no residual variance to scale the covariance
    one = {"0.01": {"rel": {"eta": other["0.01"]["rel"]["eta"]}}}
    fit3 = identify.fit_tables(true, one, ["rotor_inertia"], duration=4.0)
    assert fit3.values["rotor_inertia"] == pytest.approx(2.5e-5, rel=1e-3)
    assert np.isnan(fit3.stderr["rotor_inertia"]) and fit3.identifiable["rotor_inertia"]


# -- bad input -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def data():
    return flight(TRUE, EXCITING, 20)


@pytest.mark.parametrize(
    "kwargs, error, fragment",
    [
        (dict(params=["masss"]), ValueError, "unknown parameter 'masss'"),
        (dict(params=[]), ValueError, "at least one parameter"),
        (dict(params=[3]), TypeError, "names or tuples of names"),
        (dict(params=["mass", "mass"]), ValueError, "given twice"),
        (dict(params=[("mass", "k_thrust")]), ValueError, "one kind of quantity"),
        (dict(params=["rotors[7].x"]), ValueError, "rotors 0..3"),
        (dict(params=["arm_length", "rotors[0].x"]), ValueError, "cannot be fitted together"),
        (dict(params=["inertia.xy"]), ValueError, "all six entries"),
        (dict(params=["mass"], bounds={"mass": (-1.0, 2.0)}), ValueError, "physical range"),
        (dict(params=["k_drag"], bounds={"k_drag": (-1e-7, 1e-6)}), ValueError, "physical range"),
        (dict(params=["mass"], bounds={"mass": (2.0, 1.0)}), ValueError, "lower < upper"),
        (dict(params=["mass"], bounds={"mass": 3}), TypeError, "pair"),
        (dict(params=["mass"], bounds={"gravity": (1, 2)}), ValueError, "not one of the fitted parameters"),
        (dict(params=["mass"], bounds={"mass": (0.1, 0.3)}), ValueError, "x0['mass'] = 0.468 violates"),
        (dict(params=["mass"], x0={"mass": 5.0}, bounds={"mass": (0.1, 1.0)}), ValueError, "violates"),
        (dict(params=["inertia.xx", "inertia.zz"], x0={"inertia.zz": 1.0}), ValueError, "not physical"),
        (dict(params=["inertia.xx", "inertia.zz"], bounds={"inertia.zz": (0, 1)}), ValueError, "bounds on inertia"),
        (dict(params=["mass"], x0={"mass": "heavy"}), TypeError, "x0['mass'] must be a real number"),
        (dict(params=["mass"], weights=np.ones(5)), ValueError, "weights must have shape"),
        (dict(params=["mass"], weights=-1.0), ValueError, "weights must be finite and >= 0"),
        (dict(params=["mass"], states=["q"]), ValueError, "unknown block 'q'"),
        (dict(params=["mass"], states=[12]), ValueError, "out of range"),
        (dict(params=["mass"], jacobian="backward"), ValueError, "jacobian must be"),
        (dict(params=["mass"], restarts=3), ValueError, "restarts > 1 needs search"),
        (dict(params=["mass"], search=-1), ValueError, "search must be an int >= 0"),
        (dict(params=["mass"], max_evaluations=0), ValueError, "max_evaluations"),
    ],
)
def test_bad_fit_arguments(data, kwargs, error, fragment):
    sim = fr.Simulator(TRUE, model="ne", dt=DT)
    with pytest.raises(error, match=fragment.replace("[", r"\[").replace("(", r"\(").replace(")", r"\)")):
        identify.fit_trajectories(sim, np.zeros(12), EXCITING, data, **kwargs)


def test_bad_shapes(data):
    sim = fr.Simulator(TRUE, model="ne", dt=DT)
    with pytest.raises(ValueError, match=r"q_measured must have shape \(21, 12\).*got shape \(20, 12\)"):
        identify.fit_trajectories(sim, np.zeros(12), EXCITING, data[:-1], ["mass"], steps=20)
    with pytest.raises(ValueError, match=r"q_measured must have shape \(11, 12\)"):
        identify.fit_trajectories(sim, np.zeros(12), np.full((10, 4), 620.0), data, ["mass"])
    with pytest.raises(ValueError, match=r"u must have shape \(N, 4\)"):
        identify.fit_trajectories(sim, np.zeros(12), np.full((20, 3), 620.0), data, ["mass"])
    with pytest.raises(ValueError, match=r"q0 must have shape \(12,\)"):
        identify.fit_trajectories(sim, np.zeros(11), EXCITING, data, ["mass"])
    with pytest.raises(ValueError, match=r"one initial state per flight \(2\)"):
        identify.fit_trajectories(sim, [np.zeros(12)] * 3, EXCITING, [data, data], ["mass"])
    with pytest.raises(TypeError, match="sim must be a fastrotor.Simulator"):
        identify.fit_trajectories(TRUE, np.zeros(12), EXCITING, data, ["mass"])
    with pytest.raises(ValueError, match="no measured sample"):
        identify.fit_trajectories(sim, np.zeros(12), EXCITING, np.full_like(data, np.nan), ["mass"])
    with pytest.raises(ValueError, match="starting parameters fails"):
        tumbling = fr.Sinusoid(offset=[900, 100, 100, 900])  # pitches over: r-E-L's singularity
        identify.fit_trajectories(
            fr.Simulator(TRUE, model="rel", dt=0.05),
            np.zeros(12),
            tumbling,
            flight(TRUE, EXCITING, 200)[::5][:41],
            ["mass"],
            steps=40,
        )


@pytest.mark.parametrize(
    "targets, kwargs, error, fragment",
    [
        ({"0.01": {"ne": {"p": 1.0}}}, {}, ValueError, "reference model"),
        ({"0.01": {"el": {"p": 0.0}}}, {}, ValueError, "finite and > 0"),
        ({"0.01": {"el": {"x": 1.0}}}, {}, ValueError, "unknown block 'x'"),
        ({"0.01": {"lagrange": {"p": 1.0}}}, {}, ValueError, "must be one of"),
        ({"fast": {"el": {"p": 1.0}}}, {}, ValueError, "steps dt"),
        ({}, {}, TypeError, "non-empty dict"),
        ({"0.01": {"el": {"p": 1.0}}}, {"u": np.ones((10, 4))}, TypeError, "u must be a fastrotor.Sinusoid"),
        ({"0.01": {"el": {"p": 1.0}}}, {"simulator_options": {"dt": 0.1}}, ValueError, "must not set 'dt'"),
        ({"0.01": {"el": {"p": 1.0}}}, {"weights": {"0.01": {"el": {}}}}, ValueError, "missing"),
        ({"0.01": {"el": {"p": 1.0}}}, {"duration": 0.0}, ValueError, "at least one step"),
    ],
)
def test_bad_table_arguments(targets, kwargs, error, fragment):
    with pytest.raises(error, match=fragment):
        identify.fit_tables(hover_vehicle(), targets, ["rotor_inertia"], **{"duration": 1.0, **kwargs})


# -- packaging ---------------------------------------------------------------------------------


def test_module_doctest():
    failures, tried = doctest.testmod(identify, raise_on_error=False, verbose=False)
    assert tried > 0 and failures == 0


def test_import_needs_no_scipy_until_a_fit_runs():
    code = "import sys, fastrotor.identify; print('scipy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_no_warning_for_an_identifiable_fit():
    q = flight(TRUE, EXCITING, 40, noise=SIGMA, seed=6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit = identify.fit_trajectories(
            guess_sim(**GUESS), np.zeros(12), EXCITING, q, ["mass", "inertia.zz"], weights=1 / SIGMA
        )
    assert fit.all_identifiable


@pytest.mark.parametrize(
    "params",
    [
        ["mass", "k_drag", "rotor_inertia", "arm_length"],
        ["inertia.xx", "inertia.yy", "inertia.zz"],
        [("inertia.xx", "inertia.yy"), "inertia.zz"],
        ["inertia.zz", ("inertia.xx", "inertia.yy")],
        ["inertia.yy", "inertia.zz"],
        ["inertia.zz"],
        ["inertia.xx", "inertia.yy", "inertia.zz", "inertia.xy", "inertia.xz", "inertia.yz"],
    ],
)
def test_parametrization_derivative_and_physical_region(params):
    """The covariance maps through dx/dz: it must be the derivative of the map; and every
    coordinate value inside the bounds is a physical vehicle."""
    from fastrotor.identify.parameters import Parametrization

    p = Parametrization(TRUE, params)
    rng = np.random.default_rng(len(params))
    lo, hi = p.search_box(4.0)
    for z in rng.uniform(lo, hi, (20, p.size)):
        theta = p.physical(z[None])[0]
        h = 1e-7
        numeric = np.stack([(p.physical((z + h * e)[None])[0] - theta) / h for e in np.eye(p.size)], axis=1)
        np.testing.assert_allclose(p.derivative(z), numeric, rtol=1e-4, atol=1e-6 * np.abs(numeric).max())
        fields, valid = p.fields(theta[None])
        if "inertia" in fields:
            j = fields["inertia"][0]
            moments = np.linalg.eigvalsh(np.trace(j) / 2 * np.eye(3) - j)
            assert moments.min() >= -1e-15  # second moments >= 0: the triangle inequalities
        jr = fields["rotor_inertia"][0] if "rotor_inertia" in fields else TRUE.rotor_inertia
        jzz = fields["inertia"][0][2, 2] if "inertia" in fields else TRUE.inertia[2, 2]
        assert valid[0] or np.linalg.eigvalsh(fields["inertia"][0]).min() <= 0 or TRUE.n_rotors * jr > jzz
        if valid[0]:
            assert TRUE.n_rotors * jr <= jzz  # the rotors' inertia fits inside J
    np.testing.assert_allclose(p.physical(p.z_start[None])[0], p.start)
