"""The report section "The paper's absolute numbers" (``fastrotor.experiments.paper_hypothesis``):
its start vehicle, the documented result keys, the ratios, the claims and the report text."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import fastrotor as fr
from fastrotor.experiments import claims as claims_mod
from fastrotor.experiments import paper_hypothesis as ph
from fastrotor.experiments import report
from fastrotor.experiments.scenario import PUBLISHED
from fastrotor.metrics import BLOCKS

KEYS = {"vehicle", "model_vs_model", "multibody", "ratio_to_paper"}


def test_start_vehicle_is_luukkonen_hovering_at_476():
    lk = fr.Vehicle.preset("luukkonen")
    for g in ph.VARIANTS:
        v = ph.start_vehicle(g)
        assert v.gyroscopic_sum == g
        assert v.hover_speed == pytest.approx(476.0, rel=1e-12)
        assert v.k_drag / v.k_thrust == pytest.approx(lk.k_drag / lk.k_thrust, rel=1e-12)
        assert v.mass == lk.mass and np.array_equal(v.inertia, lk.inertia) and v.rotor_inertia == lk.rotor_inertia


@pytest.mark.parametrize("gyroscopic_sum", ph.VARIANTS)
def test_tables_cannot_see_a_common_scale_of_j_l_b_and_jr(gyroscopic_sum):
    """Why J_xx is held: scaling J, the arm, b and Jr by one factor scales every torque and
    inertia alike, so the motion, and every table, is unchanged (to round-off); the same
    change to J alone is not."""
    from fastrotor import identify

    v = ph.start_vehicle(gyroscopic_sum)
    lam = 3.0
    scaled = v.replace(
        inertia=lam * v.inertia,
        rotors=fr.layout("quad_plus", lam * 0.225, [1, -1, 1, -1]),
        k_drag=lam * v.k_drag,
        rotor_inertia=lam * v.rotor_inertia,
    )
    a, b = (identify.error_tables(x, (0.01,), duration=20.0)["0.01"] for x in (v, scaled))
    c = identify.error_tables(v.replace(inertia=lam * v.inertia), (0.01,), duration=20.0)["0.01"]
    for m in ("el", "rel"):
        for blk in BLOCKS:
            assert b[m][blk] == pytest.approx(a[m][blk], rel=1e-6), (m, blk)
    assert any(abs(c[m][blk] / a[m][blk] - 1) > 0.1 for m in ("el", "rel") for blk in BLOCKS)


def _synthetic(factor: dict[str, float]) -> tuple[dict, dict]:
    """Results whose every cell is ``factor[variant]`` times the paper's (no simulation)."""
    out, fits = {}, {}
    for v, f in factor.items():
        mvm = {
            dt: {"ne": dict.fromkeys(BLOCKS, 0.0), **{m: {b: f * x for b, x in t.items()} for m, t in tab.items()}}
            for dt, tab in PUBLISHED["model_vs_model"].items()
        }
        mb = {
            dt: {m: {b: f * x for b, x in t.items()} for m, t in tab.items()}
            for dt, tab in PUBLISHED["multibody"].items()
        }
        ratio = {
            "model_vs_model": {
                dt: {m: dict.fromkeys(BLOCKS, f) for m in tab} for dt, tab in PUBLISHED["model_vs_model"].items()
            },
            "multibody": {dt: {m: dict.fromkeys(BLOCKS, f) for m in tab} for dt, tab in PUBLISHED["multibody"].items()},
        }
        out[v] = {
            "vehicle": ph.start_vehicle(v).to_dict(),
            "model_vs_model": mvm,
            "multibody": mb,
            "ratio_to_paper": ratio,
        }
        labels = ["inertia.zz", "arm_length", "k_drag", "rotor_inertia", "k_thrust"]
        fits[v] = {
            "params": labels,
            "start": dict.fromkeys(labels, 1.0),
            "values": dict.fromkeys(labels, 2.0),
            "moved": dict.fromkeys(labels, 2.0),
            "k_range": [0.9, 1.1],
            "search": 64,
            "restarts": 2,
            "wall_time_s": 1.5,
            "evaluations": 100,
            "inertia_flatness": 1.0,
            "hover_speed": 476.0,
            "worst_table1_ratio": max(f, 1 / f),
        }
    return out, fits


@pytest.mark.parametrize(
    ("unsigned", "signed", "verdicts"), [(1.1, 3.0, (True, True, True)), (1.3, 1.5, (False, False, False))]
)
def test_claims_are_computed_from_the_ratios(unsigned, signed, verdicts):
    res, fits = _synthetic({"unsigned": unsigned, "signed": signed})
    got = {c.name: c for c in claims_mod._paper_hypothesis_claims(res, fits)}
    assert [
        got[n].passed for n in ("paper_hypothesis_unsigned", "paper_hypothesis_multibody_el", "paper_hypothesis_signed")
    ] == list(verdicts)
    assert got["paper_hypothesis_unsigned"].numbers["worst_factor"] == pytest.approx(unsigned)
    # One bad cell is enough to fail.
    res2 = copy.deepcopy(res)
    res2["unsigned"]["ratio_to_paper"]["model_vs_model"]["0.001"]["rel"]["eta"] = 0.5
    c = {c.name: c for c in claims_mod._paper_hypothesis_claims(res2, fits)}["paper_hypothesis_unsigned"]
    assert not c.passed and "r-E-L eta at 1 ms" in c.detail


def test_report_section_shows_both_variants_and_every_cell():
    res, fits = _synthetic({"unsigned": 1.1, "signed": 3.0})
    text = "\n".join(report._paper_hypothesis_section(res, fits))
    assert "## The paper's absolute numbers" in text
    for title in ("Table 1 (10 ms, fitted)", "Table 2 (1 ms, predicted)", "Table 3", "Table 4"):
        assert title in text
    assert text.count("| 1.1 |") == 16 + 24 and text.count("| 3 |") == 16 + 24
    assert "unsigned fit | moved | signed fit | moved" in text


@pytest.mark.slow
def test_quick_run_computes_both_variants():
    out, fits = ph.run(quick=True)
    assert set(out) == {"signed", "unsigned"}
    for v, r in out.items():
        assert set(r) == KEYS
        assert set(r["model_vs_model"]) == {"0.01", "0.001"}
        # --quick: MuJoCo at 10 ms only; a fit MuJoCo cannot build (the signed one: its rotors hold more
        # inertia than the vehicle) has no multibody cells and says why.
        buildable = fits[v]["multibody_error"] is None
        assert set(r["multibody"]) == ({"0.01"} if buildable else set())
        assert set(fits[v]["multibody_rotor_acceleration"]) == set(r["multibody"])
        assert r["vehicle"]["gyroscopic_sum"] == v
        for dt, tab in PUBLISHED["model_vs_model"].items():
            for m, blocks in tab.items():
                for b, x in blocks.items():
                    assert r["ratio_to_paper"]["model_vs_model"][dt][m][b] == pytest.approx(
                        r["model_vs_model"][dt][m][b] / x
                    )
        veh = fr.Vehicle(**{k: x for k, x in r["vehicle"].items() if k != "rotors"}, rotors=fr.layout("quad_plus", 0.2))
        j = np.diag(veh.inertia)
        assert j[2] <= (j[0] + j[1]) * (1 + 1e-12)  # physical
        f = fits[v]
        assert f["search"] == ph.SEARCH["quick"][0] and f["wall_time_s"] > 0
        assert set(f["moved"]) == set(f["values"]) == set(f["start"])
    assert fits["unsigned"]["multibody_error"] is None
    # The hypothesis' direction: the unsigned sum fits Table 1 better than the signed one.
    assert fits["unsigned"]["worst_table1_ratio"] < fits["signed"]["worst_table1_ratio"]
