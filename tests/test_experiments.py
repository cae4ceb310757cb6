"""The paper's experiments (``fastrotor.experiments``): the parts of the reproduction, the claims
judged on made-up numbers (each verdict can fail), the report built from the numbers, and the
``fastrotor reproduce --quick`` run (slow; the other slow runs are in test_experiment_runs.py, so
that pytest-xdist's file-by-file distribution puts them beside this file's long run)."""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

import fastrotor as fr
import fastrotor.cli
from fastrotor.control import COMPENSATIONS
from fastrotor.experiments import claims as cl
from fastrotor.experiments import closed_loop, open_loop, report, scenario
from fastrotor.experiments.labels import BLOCK_LABELS, fmt
from fastrotor.metrics import BLOCKS

# ------------------------------------------------------------------------------ the parts


def test_fit_slope_ignores_the_roundoff_floor():
    dts = [0.02, 0.01, 0.005, 0.002]
    errs = [8e-3, 1e-3, 1.25e-4, 1e-12]
    assert open_loop.fit_slope(dts, errs, floor=1e-10) == pytest.approx(3.0)
    assert open_loop.fit_slope(dts, [1e-13] * 4, floor=1e-10) is None


def test_fig3_levels_sit_as_the_papers_on_the_margins():
    # The paper's 8e3 / 15.5e3 / 16e3: the middle between the margins, the first at 8 / 15.5 of
    # it, the last 3.2 % above the larger margin.
    lv = closed_loop.fig3_levels(2.0, 4.0)
    assert lv == [pytest.approx(np.sqrt(8.0) * 8 / 15.5), pytest.approx(np.sqrt(8.0)), pytest.approx(4.0 * 16 / 15.5)]
    assert lv[0] < 2.0 < lv[1] < 4.0 < lv[2]
    # Margins within 2 %: the middle level is below both, the last above both.
    lv = closed_loop.fig3_levels(3.0, 3.03)
    assert lv[1] < 3.0 and lv[2] > 3.03
    # A compensation unstable at the nominal gains (margin 0) counts as 1.
    assert closed_loop.fig3_levels(0.0, 4.0)[1] == pytest.approx(2.0)


def test_fig3_scenario_is_where_the_models_differ_most():
    def rows(ms):
        return [{"tilt": t, "yaw": "held", "margin": 1.0, "margin_ki": m} for t, m in zip((0.1, 0.5, 0.8), ms)]

    family = {
        "ne": {"el": rows((5.0, 4.0, 4.5)), "rel": rows((5.0, 5.0, 5.0))},
        "mujoco": {"el": rows((1, 1, 1)), "rel": rows((1, 9, 1))},
    }
    assert closed_loop.fig3_scenario(family) == ("ne", 0.5, "held")
    # Only among the members every plant flew (MuJoCo flies fewer tilts in a full run).
    family["mujoco"] = {c: [r for r in rows if r["tilt"] != 0.5] for c, rows in family["mujoco"].items()}
    assert closed_loop.fig3_scenario(family) == ("ne", 0.8, "held")
    del family["ne"]
    assert closed_loop.fig3_scenario(family) == ("mujoco", 0.1, "held")


def test_run_searches_is_each_group_alone():
    """Several groups of searches in one parallel_margins (per-search steps and tolerances)
    find what each group finds alone."""
    from fastrotor.control import Job
    from fastrotor.control.loop import _scale
    from fastrotor.experiments import tilt_study

    vehicle, helix, gains, q0, _ = closed_loop.scenario_objects(True)
    loop = closed_loop.scenario_loop(vehicle, "ne", "rel")
    groups = [
        tilt_study.Searches(
            lambda i, s, sc=sc: Job(loop, q0, helix, _scale(gains, sc, s)), [(1.0, 64.0)], [steps], [tol]
        )
        for sc, steps, tol in (("attitude", 7000, 0.02), ("ki", 6000, 0.05))
    ]
    both = tilt_study.run_searches(groups)
    alone = [tilt_study.run_searches([g]) for g in groups]
    assert both == [a[0] for a in alone]
    assert both[0][0]["unstable"] / both[0][0]["margin"] - 1 <= 0.02
    assert both[1][0]["unstable"] / both[1][0]["margin"] - 1 <= 0.05
    with pytest.raises(ValueError, match="steps and rel_tol"):
        tilt_study.parallel_margins(groups[0].jobs_at, 1, [1, 2], (1.0, 2.0), 0.1)


@pytest.mark.parametrize("bracket", [(1.0, 64.0), (2.0, 3.0), (30.0, 40.0), (1.0, 1.5)])
def test_parallel_margins_find_the_margin_from_any_bracket(bracket):
    """The side-by-side bisection (on the Rust plant here: run_together flies its jobs one by
    one) moves a bracket that misses the margin (below, above) until it holds it, and agrees
    with ClosedLoop.margin."""
    from fastrotor.control import Job
    from fastrotor.control.loop import _scale
    from fastrotor.experiments import tilt_study

    vehicle, helix, gains, q0, _ = closed_loop.scenario_objects(True)
    loop = closed_loop.scenario_loop(vehicle, "ne", "rel")
    steps = loop.steps_for(7.0)
    ref = loop.margin(q0, helix, gains, steps=steps, rel_tol=0.01)
    (got,) = tilt_study.parallel_margins(
        lambda i, s: Job(loop, q0, helix, _scale(gains, "attitude", s)), 1, steps, [bracket], 0.01
    )
    assert got["margin"] <= ref.unstable and got["unstable"] >= ref.margin
    assert got["margin"] == pytest.approx(ref.margin, rel=0.02)
    assert tilt_study.seeded_bracket(None) == tilt_study.MUJOCO_BRACKET
    assert tilt_study.seeded_bracket(0.0) == tilt_study.MUJOCO_BRACKET
    assert tilt_study.seeded_bracket(20.0) == (20.0 / tilt_study.SEED_SPAN, 20.0 * tilt_study.SEED_SPAN)


def test_w_singular_min_separates_the_yaw_modes():
    """Along a tangent-yaw helix (a steady bank, zero pitch) W(eta_ref) is a rotation, all its
    singular values 1; along a held-yaw helix roll and pitch swing and W's smallest singular
    value falls with the demanded tilt, below cos(tilt) at the largest."""
    from fastrotor.experiments import tilt_study

    vehicle = closed_loop.scenario_objects(True)[0]
    members = {(m.tilt, m.yaw): m for m in tilt_study.family(vehicle, False)}
    for tilt in tilt_study.TILTS:
        assert members[(tilt, "tangent")].w_singular_min == pytest.approx(1.0, abs=1e-6)
    held = [members[(t, "held")].w_singular_min for t in tilt_study.TILTS]
    assert all(a > b for a, b in zip(held, held[1:]))
    assert held[-1] < math.cos(tilt_study.TILTS[-1])


def test_why_tilt_names_the_geometry():
    """The mechanism sentence of a tilt claim says whether E-L lost margin and what W is along
    the largest-tilt reference: a rotation (tangent yaw) or a loss of gain (held yaw)."""
    from fastrotor.experiments.claims import _why_tilt

    def rows(margins, sigma):
        return [
            {"tilt": t, "yaw": "held", "margin": m, "margin_ki": m, "w_singular_min": s}
            for t, m, s in zip((0.05, 0.8), margins, sigma)
        ]

    falls = {"el": rows((20.0, 2.0), (0.97, 0.53)), "rel": rows((21.0, 20.0), (0.97, 0.53))}
    falls["none"] = falls["rel"]
    text = _why_tilt("falls", True, falls, "margin", "held", "E-L -90%")
    assert "r-E-L's exact inversion keeps" in text and "falls to 0.530" in text
    keeps = {"el": rows((20.0, 23.0), (1.0, 1.0)), "rel": rows((21.0, 18.0), (1.0, 1.0))}
    keeps["none"] = keeps["rel"]
    text = _why_tilt("falls", False, keeps, "margin", "held", "E-L +15%")
    assert "E-L does not lose margin" in text and "is a rotation to 1.000" in text and "(+15%)" in text


def test_experiment_plants_are_checked():
    assert closed_loop.check_plants(["NE", "mujoco"]) == ["ne", "mujoco"]
    with pytest.raises(ValueError, match=r"plants\[1\].*'simscape'"):
        closed_loop.check_plants(["ne", "simscape"])
    with pytest.raises(TypeError, match="plants"):
        closed_loop.check_plants("ne")


def test_scenario_summary_reads_the_trajectory():
    veh = fr.Vehicle.preset("paper")
    q = scenario.run_models(veh, 0.01, duration=5.0, models=("ne",))["ne"]
    s = open_loop.scenario_summary(veh, q, 0.01, "zyx")
    assert s["final_q"] == q[-1].tolist()
    assert s["max_abs_eta"] == np.abs(q[:, 3:6]).max(axis=0).tolist()
    i = round(s["max_etadot_time"] / 0.01)
    assert s["max_etadot_norm"] == np.linalg.norm(q[:, 9:12], axis=1).max()
    assert s["max_etadot_norm"] == pytest.approx(np.linalg.norm(q[i, 9:12]), rel=1e-15)
    thrust, *torque = s["offset_wrench"]
    u0 = np.asarray(fr.Sinusoid.paper().offset)
    assert thrust == pytest.approx(veh.k_thrust * np.sum(u0**2), rel=1e-12)
    assert 1e-4 < abs(torque[0]) < 1e-3  # the paper's inputs are not a hover


# ------------------------------------------------------------------------- claims, report


def _blocks(x: float) -> dict[str, float]:
    return dict.fromkeys(BLOCKS, x)


def synthetic_results() -> dict:
    """Results with the structure of a reproduction and numbers chosen so that every claim
    passes (E-L 1, r-E-L 1e-5 at 10 ms and 1e-8 at 1 ms, ...)."""
    mvm = {
        "0.01": {"ne": _blocks(0.0), "el": _blocks(1.0), "rel": _blocks(1e-5)},
        "0.001": {"ne": _blocks(0.0), "el": _blocks(1.001), "rel": _blocks(1e-8)},
    }
    dts = [0.02, 0.01, 0.005]
    rmse = {
        sc: {scenario.dt_key(d): {"el": _blocks(1.0), "rel": _blocks(d**o)} for d in dts} for sc, o in fr.ORDERS.items()
    }
    slope = {sc: _blocks(float(o)) for sc, o in fr.ORDERS.items()}
    mb = {dt: {"ne": _blocks(1e-4), "rel": _blocks(1.0001e-4), "el": _blocks(1.0)} for dt in ("0.01", "0.001")}
    mb["0.001"] = {m: {b: v / 10 if m != "el" else v for b, v in blocks.items()} for m, blocks in mb["0.001"].items()}
    on, off = {"eta": 1e-6, "etadot": 1e-6}, {"eta": 1e-2, "etadot": 1e-2}
    return {
        "model_vs_model": mvm,
        "step_study": {"dts": dts, "rmse": rmse, "slope": slope, "el_spread": {sc: _blocks(0.01) for sc in fr.SCHEMES}},
        "multibody": mb,
        "rotor_speed_deviation": {"0.01": 1e-8, "0.001": 1e-9},
        "rotor_acceleration": {"rmse": {"on": {"ne": on, "rel": on}, "off": {"ne": off, "rel": off}}},
        "control": {
            "margins": {"ne": {"el": 30.0, "rel": 33.0}},
            "margins_ki": {"ne": {"el": 5.7, "rel": 5.8}},
            "margin_vs_tilt": {"ne": synthetic_family(), "mujoco": synthetic_family(1.1)},
            "continuous_limit": {
                "routh_ki_scale": 9.0,
                "rows": [
                    {"compensation": c, "tilt": t, "period": 2e-4, "margin_ki": m}
                    for c, t, m in (("rel", 0.0, 9.1), ("rel", 0.7, 8.9), ("el", 0.0, 9.1), ("el", 0.7, 7.0))
                ],
            },
        },
    }


def synthetic_family(factor=1.0):
    """A tilt family with the paper's mechanism: r-E-L flat, E-L falling to a third."""
    fam = {}
    for comp, fall in (("el", 1 / 3), ("rel", 1.0), ("none", 0.9)):
        fam[comp] = [
            {
                "tilt": t,
                "rate": 1.0,
                "yaw": yaw,
                "margin": factor * 30 * (1 - (1 - fall) * t / 0.8),
                "margin_ki": factor * 6 * (1 - (1 - fall) * t / 0.8),
            }
            for yaw in ("held", "tangent")
            for t in (0.05, 0.4, 0.8)
        ]
    return fam


EVERY_CLAIM = {
    "table1_orders",
    "table2_orders",
    "rel_error_falls_at_the_order",
    "el_error_is_flat",
    "step_study_rel_order",
    "step_study_el_flat",
    "table3_ne_and_rel_agree",
    "table3_el_is_worse",
    "table4_ne_and_rel_agree",
    "table4_el_is_worse",
    "multibody_error_falls_with_the_step",
    "mujoco_rotor_tracking",
    "rotor_acceleration_reaction",
    "control_margin_nominal_ne",
    "tilt_plants_agree",
    "continuous_limit_rel_is_routh_hurwitz",
    "continuous_limit_el_moves_with_tilt",
} | {
    f"tilt_{what}_{plant}_{key}_{yaw}"
    for what in ("rel_flat", "el_falls", "rel_over_el")
    for plant in ("ne", "mujoco")
    for key in ("margin", "margin_ki")
    for yaw in ("held", "tangent")
}


def verdicts(results: dict) -> dict[str, bool]:
    return {c.name: c.passed for c in cl.claims(results)}


def test_claims_pass_on_numbers_that_satisfy_them():
    got = verdicts(synthetic_results())
    assert set(got) == EVERY_CLAIM
    assert all(got.values()), [k for k, v in got.items() if not v]


@pytest.mark.parametrize(
    "spoil, fails",
    [
        (
            lambda r: r["model_vs_model"]["0.01"]["rel"].update(p=1e-2),
            {"table1_orders", "rel_error_falls_at_the_order"},
        ),
        (
            lambda r: r["model_vs_model"]["0.001"]["rel"].update(eta=1e-5),
            {"table2_orders", "rel_error_falls_at_the_order"},
        ),
        (lambda r: r["model_vs_model"]["0.001"]["el"].update(etadot=0.5), {"el_error_is_flat"}),
        (lambda r: r["step_study"]["slope"]["ode4"].update(p=3.5), {"step_study_rel_order"}),
        (lambda r: r["step_study"]["el_spread"]["ode2"].update(p=0.2), {"step_study_el_flat"}),
        (lambda r: r["multibody"]["0.001"]["rel"].update(eta=2e-5), {"table4_ne_and_rel_agree"}),
        (lambda r: r["multibody"]["0.01"]["el"].update(pdot=1e-3), {"table3_el_is_worse"}),
        (
            lambda r: r["multibody"]["0.001"]["ne"].update(p=1e-3),
            {"multibody_error_falls_with_the_step", "table4_ne_and_rel_agree"},
        ),
        (lambda r: r["rotor_speed_deviation"].update(x=1e-3), {"mujoco_rotor_tracking"}),
        (
            lambda r: r["rotor_acceleration"]["rmse"]["on"].update(rel={"eta": 1.0, "etadot": 1e-6}),
            {"rotor_acceleration_reaction"},
        ),
        (lambda r: r["control"]["margins_ki"]["ne"].update(rel=5.6), {"control_margin_nominal_ne"}),
        (
            lambda r: r["control"]["margin_vs_tilt"]["ne"]["rel"][2].update(margin=27.0),
            {"tilt_rel_flat_ne_margin_held"},
        ),
        (
            lambda r: r["control"]["margin_vs_tilt"]["mujoco"]["el"][5].update(margin_ki=6.5),
            {
                "tilt_el_falls_mujoco_margin_ki_tangent",
                "tilt_rel_over_el_mujoco_margin_ki_tangent",
                "tilt_plants_agree",
            },
        ),
        (lambda r: r["control"]["margin_vs_tilt"]["mujoco"]["rel"][1].update(margin=50.0), {"tilt_plants_agree"}),
        (
            lambda r: r["control"]["continuous_limit"]["rows"][1].update(margin_ki=8.0),
            {"continuous_limit_rel_is_routh_hurwitz"},
        ),
        (
            lambda r: r["control"]["continuous_limit"]["rows"][3].update(margin_ki=9.2),
            {"continuous_limit_el_moves_with_tilt"},
        ),
    ],
)
def test_each_claim_fails_when_its_numbers_do(spoil, fails):
    r = synthetic_results()
    spoil(r)
    got = verdicts(r)
    assert {k for k, v in got.items() if not v} == fails


def test_claims_carry_their_numbers():
    for c in cl.claims(synthetic_results()):
        assert c.numbers and c.detail and c.text, c.name
        d = c.as_dict()
        assert d["name"] == c.name and d["pass"] is c.passed and json.loads(json.dumps(d["numbers"])) == d["numbers"]


def test_parts_not_run_have_no_claims():
    r = synthetic_results()
    for key in ("step_study", "multibody", "rotor_speed_deviation", "rotor_acceleration", "control"):
        del r[key]
    assert set(verdicts(r)) == {"table1_orders", "table2_orders", "rel_error_falls_at_the_order", "el_error_is_flat"}


def test_control_text_states_the_numbers():
    ctl = {
        "margin_ratio": {"ne": {"attitude": 1.25, "ki": 0.5}, "mujoco": {"attitude": None, "ki": 1.0}},
        "margins": {"ne": dict(zip(COMPENSATIONS, (30.0, 37.5, 31.0)))},
        "margins_without_saturation_criterion": {"ne": {"attitude": dict(zip(COMPENSATIONS, (60.0, 55.0, 50.0)))}},
    }
    text = report.control_text(ctl)
    assert (
        "ne: rel/el = 1.250 (all gains: r-E-L has the larger margin), 0.500 (Ki alone: E-L has the larger margin)"
        in text
    )
    assert "mujoco: rel/el = n/a (all gains), 1.000 (Ki alone: neither has the larger margin)" in text
    assert "el 60, rel 55, none 50 (with it: el 30, rel 37.5, none 31)" in text
    flipped = copy.deepcopy(ctl)
    flipped["margin_ratio"]["ne"]["attitude"] = 0.8
    assert "0.800 (all gains: E-L has the larger margin)" in report.control_text(flipped)


def test_mechanism_text_states_the_numbers():
    ctl = synthetic_results()["control"]
    ctl["margin_vs_tilt"]["mujoco"]["rel"][2]["nominal"] = {
        "status": "attitude_limit",
        "violation_time": 1.086,
        "saturated_samples": 250,
        "max_rotor_speed_deviation": 76.05,
    }
    text = report.mechanism_text(ctl)
    assert "N-E plant, all gains, tilt 0.05 -> 0.8 rad: yaw held: E-L 28.8 -> 10, r-E-L 30 -> 30" in text
    assert "rel at tilt 0.8 yaw held: attitude limit at 1.09 s after 250 saturated samples" in text
    assert "worst rotor-speed deviation 76 x max(command, 1 rad/s)" in text
    assert "Ki scale of 9; measured rel 9.1 at tilt 0.00 rad, rel 8.9 at tilt 0.70 rad, el 9.1" in text


# ----------------------------------------------------------------------------- the runs


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    pytest.importorskip("mujoco")
    out = tmp_path_factory.mktemp("reproduce")
    proc = subprocess.run(
        [sys.executable, "-m", "fastrotor.cli", "reproduce", "--quick", "--no-progress", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


#: The claims a quick run passes: every claim outside section 4.3, and of section 4.3 those the
#: measured mechanism makes robust: with the same 30 ms motors on both plants, E-L's inversion off
#: by W^T makes E-L unstable at the nominal gains on the 0.8 rad held-yaw helix on both plants
#: (margin 0, all gains and Ki alone) while r-E-L stays stable, and the continuous-time limit.
#: The others (r-E-L's all-gain margin, which moves with the tilt like `none`'s, -8.5 % on N-E in
#: the full run; the tangent-yaw claims; the plants' agreement; the nominal helix, where the three
#: compensations are within 3 %) are reported, not asserted. A quick run flies held yaw only.
SECTION43 = {c for c in EVERY_CLAIM if c.startswith(("tilt_", "control_margin_", "continuous_limit_"))}
#: The paper-hypothesis claims (section "The paper's absolute numbers"), present in a real run
#: only (the synthetic results have no fitted vehicles); a quick run computes and passes them.
PAPER_HYPOTHESIS = {"paper_hypothesis_unsigned", "paper_hypothesis_multibody_el", "paper_hypothesis_signed"}
QUICK_SECTION43 = {c for c in SECTION43 if not c.endswith("_tangent")}
QUICK_PASSES = (
    (EVERY_CLAIM - SECTION43)
    | PAPER_HYPOTHESIS
    | {
        f"tilt_{kind}_{plant}_{key}_held"
        for kind in ("el_falls", "rel_over_el")
        for plant in ("ne", "mujoco")
        for key in ("margin", "margin_ki")
    }
    | {
        "continuous_limit_rel_is_routh_hurwitz",
        "continuous_limit_el_moves_with_tilt",
    }
)


@pytest.mark.slow
def test_quick_reproduce_writes_every_output(quick_run):
    out, stdout = quick_run
    res = json.loads((out / "results.json").read_text())
    names = ["report.md", "results.json", "model_vs_model.csv", "multibody.csv", "step_study.csv", *res["figures"]]
    for name in ("fig1_trajectory_attitude.png", "error_vs_step.png", "error_over_time.png", "tracking_3d.png"):
        assert name in res["figures"]
    assert len([f for f in res["figures"] if f.startswith("fig3_")]) == 4
    assert "margin_vs_tilt.png" in res["figures"]
    for name in names:
        path = out / name
        assert path.exists() and path.stat().st_size > 0, name
        if name.endswith(".png"):
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    n_pass = sum(c["pass"] for c in res["claims"])
    assert f"{n_pass}/{len(res['claims'])} claims PASS" in stdout
    for c in res["claims"]:
        assert f"  {'PASS' if c['pass'] else 'FAIL'}  {c['claim']}" in stdout


@pytest.mark.slow
def test_quick_reproduce_passes_the_claims_known_to_pass(quick_run):
    out, _ = quick_run
    res = json.loads((out / "results.json").read_text())
    got = {c["name"]: c for c in res["claims"]}
    expected = (EVERY_CLAIM - SECTION43) | QUICK_SECTION43 | {"control_margin_nominal_mujoco"} | PAPER_HYPOTHESIS
    assert set(got) == expected
    assert {c["name"] for c in res["control"]["claims"]} == expected & (SECTION43 | {"control_margin_nominal_mujoco"})
    failed = sorted(name for name in QUICK_PASSES if not got[name]["pass"])
    assert not failed, [got[n]["detail"] for n in failed]
    for c in got.values():
        assert c["numbers"] and c["detail"], c["name"]


@pytest.mark.slow
def test_results_json_has_the_documented_keys(quick_run):
    out, _ = quick_run
    res = json.loads((out / "results.json").read_text())
    assert res["version"] == fr.__version__
    assert res["vehicle"]["mass"] == fr.Vehicle.preset("paper").mass
    for table in ("model_vs_model", "multibody"):
        for dt in ("0.01", "0.001"):
            for model in ("ne", "el", "rel"):
                for blk in BLOCKS:
                    v = res[table][dt][model][blk]
                    assert isinstance(v, float) and np.isfinite(v)
    assert all(res["model_vs_model"][dt]["ne"][b] == 0.0 for dt in ("0.01", "0.001") for b in BLOCKS)
    assert set(res["step_study"]["rmse"]) == set(fr.SCHEMES)
    for key in ("tracking_rmse", "margins", "margins_ki", "margin_ratio"):
        assert set(res["control"][key]) == {"ne", "mujoco"}, key
    fig3 = res["control"]["fig3"]
    assert fig3["paper"]["ki_levels"] == [8e3, 15.5e3, 16e3]
    assert set(fig3["plants"]) == {"ne", "mujoco"}
    for plant, f in fig3["plants"].items():
        assert len(f["scales"]) == 3 and len(f["stable"]) == 3, plant
    mvt = res["control"]["margin_vs_tilt"]
    assert set(mvt) == {"ne", "mujoco"}
    for plant in mvt:
        assert set(mvt[plant]) == {"el", "rel", "none"}
        for comp, rows in mvt[plant].items():
            assert rows and all({"tilt", "rate", "yaw", "margin", "margin_ki"} <= set(r) for r in rows), (plant, comp)
            assert all(r["yaw"] in ("held", "tangent") and 0.05 <= r["tilt"] <= 0.8 for r in rows)
    # Both plants fly the same first-order motors (issue 11) and the claims carry their reasons.
    assert res["control"]["scenario"]["motor"]["time_constant"] == closed_loop.SCENARIO_MOTOR.time_constant
    claims = res["control"]["claims"]
    assert all({"claim", "pass", "numbers"} <= set(c) for c in claims)
    assert all(c["why"].startswith(("Holds", "Fails")) for c in claims if c["name"].startswith("tilt_"))
    # The actuator table of issue 10: every case on both plants, with how its first unstable scale fails.
    from fastrotor.experiments.actuator_margins import CASES

    am = res["control"]["actuator_margins"]
    assert list(am["rows"]) == [c[0] for c in CASES]
    for label, row in am["rows"].items():
        assert set(row) == {"ne", "mujoco"} and all(v is not None and v >= 0 for v in row.values()), label
        assert set(am["details"][label]) == {"ne", "mujoco"}


def _report_table(report_md: str, heading: str) -> dict[str, list[str]]:
    """Rows of the markdown table under `heading`: label -> cells."""
    section = report_md.split(heading, 1)[1]
    rows = {}
    for line in section.splitlines()[1:]:
        if line.startswith("## ") or line.startswith("### "):
            break
        if line.startswith("| RMSE_"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0]] = cells[1:]
    return rows


@pytest.mark.slow
def test_report_numbers_match_results_json(quick_run):
    out, _ = quick_run
    res = json.loads((out / "results.json").read_text())
    md = (out / "report.md").read_text()
    for dt, num in (("0.01", 1), ("0.001", 2)):
        rows = _report_table(md, f"## Table {num}:")
        for blk in BLOCKS:
            el_ours, el_paper, rel_ours, _rel_paper = rows[BLOCK_LABELS[blk]]
            assert el_ours == fmt(res["model_vs_model"][dt]["el"][blk])
            assert rel_ours == fmt(res["model_vs_model"][dt]["rel"][blk])
            assert el_paper == fmt(scenario.PUBLISHED["model_vs_model"][dt]["el"][blk])
    for dt, num in (("0.01", 3), ("0.001", 4)):
        rows = _report_table(md, f"### Table {num}:")
        for blk in BLOCKS:
            cells = rows[BLOCK_LABELS[blk]]
            for i, model in enumerate(fr.MODELS):
                assert cells[2 * i] == fmt(res["multibody"][dt][model][blk])
    # Each claim appears with its verdict.
    for c in res["claims"]:
        verdict = "PASS" if c["pass"] else "FAIL"
        assert re.search(re.escape(c["claim"]) + r" \| \*\*" + verdict, md), c["claim"]
    # The prose states this run's numbers: the duration run (not the full run's 60 s), where
    # the trajectory went, and the margin ratios.
    assert "publishes no vehicle parameters" in md
    assert f"over the {res['duration']:g} s the N-E trajectory" in md and "over the 60 s" not in md
    max_eta = ", ".join(f"{v:.3g}" for v in res["scenario"]["max_abs_eta"])
    assert f"max |eta_i| = ({max_eta}) rad" in md
    ratio = res["control"]["margin_ratio"]["ne"]["attitude"]
    assert f"ne: rel/el = {ratio:.3f}" in md
    # The tilt family's table and the mechanism text state this run's margins.
    for plant, fam in res["control"]["margin_vs_tilt"].items():
        for k, row in enumerate(fam["rel"]):
            cells = " | ".join(
                f"{fam[c][k]['margin']:.4g} / {fam[c][k]['margin_ki']:.4g}" for c in ("el", "rel", "none")
            )
            assert f"| {plant} | {row['tilt']:g} | {row['rate']:.3g} | {row['yaw']} | {cells} |" in md
    assert "**Why the section 4.3 claims pass or fail.**" in md
    for c in res["control"]["claims"]:
        if c.get("why"):
            assert f"- `{c['name']}` **{'PASS' if c['pass'] else 'FAIL'}**: {c['why']}" in md
    for label, row in res["control"]["actuator_margins"]["rows"].items():
        assert f"| {label} | {row['ne']:.3g} | {row['mujoco']:.3g} |" in md
