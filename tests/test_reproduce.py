"""The reproduction of the paper's sections 4.1-4.2 (issue 3): table structure, the multibody
comparison and the `fastrotor reproduce` outputs."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

import fastrotor as fr
from fastrotor import paper, reproduce
from fastrotor.metrics import BLOCKS, block_rmse


@pytest.fixture(scope="module")
def tables():
    veh = fr.Vehicle.preset("paper")
    return {dt: paper.model_vs_model(veh, dt, scheme="ode3") for dt in (0.01, 0.001)}


def test_rel_error_shrinks_at_third_order(tables):
    for blk in BLOCKS:
        ratio = tables[0.01]["rel"][blk] / tables[0.001]["rel"][blk]
        assert 500 <= ratio <= 2000, (blk, ratio)


def test_el_error_is_a_model_error(tables):
    for blk in BLOCKS:
        el10, el1 = tables[0.01]["el"][blk], tables[0.001]["el"][blk]
        assert abs(el10 - el1) / el1 < 0.02, blk
        assert el10 >= 1e3 * tables[0.01]["rel"][blk], blk


@pytest.fixture(scope="module")
def multibody_1ms():
    pytest.importorskip("mujoco")
    veh = fr.Vehicle.preset("paper")
    ref, dev = reproduce.mujoco_reference(veh, 0.001, paper.DURATION, paper.scenario_input(), 10, "zyx")
    ours = paper.run_models(veh, 0.001, scheme="ode3")
    return {m: block_rmse(ours[m], ref) for m in fr.MODELS}, dev


def test_ne_and_rel_agree_with_mujoco_equally_el_does_not(multibody_1ms):
    errs, dev = multibody_1ms
    assert dev <= 1e-4
    for blk in BLOCKS:
        ne, rel, el = errs["ne"][blk], errs["rel"][blk], errs["el"][blk]
        assert abs(ne - rel) < 0.01 * ne, (blk, ne, rel)
        assert el >= 100 * max(ne, rel), (blk, el, ne)


def test_rotor_acceleration_switch_improves_agreement_with_mujoco():
    pytest.importorskip("mujoco")
    s = reproduce.Settings(vehicle=fr.Vehicle.preset("paper"), duration=10.0)
    ra = reproduce.rotor_acceleration(s)
    for m in ("ne", "rel"):
        assert ra["rmse"]["on"][m]["eta"] < 0.01 * ra["rmse"]["off"][m]["eta"]
    # On the paper scenario the reaction cancels exactly.
    assert ra["paper_scenario_max_abs_sum_s_udot"] == 0.0


def test_fit_slope_ignores_the_roundoff_floor():
    dts = [0.02, 0.01, 0.005, 0.002]
    errs = [8e-3, 1e-3, 1.25e-4, 1e-12]
    assert reproduce.fit_slope(dts, errs, floor=1e-10) == pytest.approx(3.0)
    assert reproduce.fit_slope(dts, [1e-13] * 4, floor=1e-10) is None


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    pytest.importorskip("mujoco")
    out = tmp_path_factory.mktemp("reproduce")
    proc = subprocess.run(
        [sys.executable, "-m", "fastrotor.cli", "reproduce", "--quick", "--no-progress", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def test_quick_reproduce_writes_every_output(quick_run):
    out, stdout = quick_run
    for name in (
        "report.md",
        "results.json",
        "model_vs_model.csv",
        "multibody.csv",
        "step_study.csv",
        "fig1_trajectory_attitude.png",
        "error_vs_step.png",
        "error_over_time.png",
    ):
        path = out / name
        assert path.exists() and path.stat().st_size > 0, name
    assert "claims PASS" in stdout
    png = (out / "error_vs_step.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_results_json_has_the_documented_keys(quick_run):
    out, _ = quick_run
    res = json.loads((out / "results.json").read_text())
    assert res["version"] == fr.__version__
    assert res["vehicle"]["mass"] == fr.Vehicle.preset("paper").mass
    for table in ("model_vs_model", "multibody"):
        for dt in ("0.01", "0.001"):
            for model in ("ne", "el", "rel"):
                for blk in ("p", "eta", "pdot", "etadot"):
                    v = res[table][dt][model][blk]
                    assert isinstance(v, float) and np.isfinite(v)
    assert all(res["model_vs_model"][dt]["ne"][b] == 0.0 for dt in ("0.01", "0.001") for b in BLOCKS)
    assert set(res["step_study"]["rmse"]) == set(fr.SCHEMES)


def _report_table(report: str, heading: str) -> dict[str, list[str]]:
    """Rows of the markdown table under `heading`: label -> cells."""
    section = report.split(heading, 1)[1]
    rows = {}
    for line in section.splitlines()[1:]:
        if line.startswith("## ") or line.startswith("### "):
            break
        if line.startswith("| RMSE_"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0]] = cells[1:]
    return rows


def test_report_numbers_match_results_json(quick_run):
    out, _ = quick_run
    res = json.loads((out / "results.json").read_text())
    report = (out / "report.md").read_text()
    labels = reproduce.BLOCK_LABELS
    for dt, num in (("0.01", 1), ("0.001", 2)):
        rows = _report_table(report, f"## Table {num}:")
        for blk in BLOCKS:
            el_ours, el_paper, rel_ours, rel_paper = rows[labels[blk]]
            assert el_ours == reproduce.fmt(res["model_vs_model"][dt]["el"][blk])
            assert rel_ours == reproduce.fmt(res["model_vs_model"][dt]["rel"][blk])
            assert el_paper == reproduce.fmt(paper.PUBLISHED["model_vs_model"][dt]["el"][blk])
    for dt, num in (("0.01", 3), ("0.001", 4)):
        rows = _report_table(report, f"### Table {num}:")
        for blk in BLOCKS:
            cells = rows[labels[blk]]
            for i, model in enumerate(fr.MODELS):
                assert cells[2 * i] == reproduce.fmt(res["multibody"][dt][model][blk])
    # Each claim appears with its verdict.
    for c in res["claims"]:
        verdict = "PASS" if c["pass"] else "FAIL"
        assert re.search(re.escape(c["claim"]) + r" \| \*\*" + verdict, report), c["claim"]
    assert "publishes no vehicle parameters" in report
