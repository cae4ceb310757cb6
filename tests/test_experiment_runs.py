"""The slow runs of the paper's experiments that do not need a whole reproduction: the models
against MuJoCo on the paper's scenario, the rotor-acceleration switch, and ``fastrotor control
--quick``. A file apart from test_experiments.py (whose module fixture runs ``fastrotor reproduce
--quick``), so that CI's file-by-file distribution over two workers runs them beside it."""

from __future__ import annotations

import json

import pytest

import fastrotor as fr
import fastrotor.cli
from fastrotor.control import COMPENSATIONS
from fastrotor.experiments import open_loop, report, scenario
from fastrotor.metrics import BLOCKS, block_rmse


@pytest.mark.slow
def test_ne_and_rel_agree_with_mujoco_equally_el_does_not():
    pytest.importorskip("mujoco")
    veh = fr.Vehicle.preset("paper")
    ref, dev = open_loop.mujoco_reference(veh, 0.001, scenario.DURATION, scenario.scenario_input(), 10, "zyx")
    ours = scenario.run_models(veh, 0.001, scheme="ode3")
    errs = {m: block_rmse(ours[m], ref) for m in fr.MODELS}
    assert dev <= 1e-4
    for blk in BLOCKS:
        ne, rel, el = errs["ne"][blk], errs["rel"][blk], errs["el"][blk]
        assert abs(ne - rel) < 0.01 * ne, (blk, ne, rel)
        assert el >= 100 * max(ne, rel), (blk, el, ne)


@pytest.mark.slow
def test_rotor_acceleration_switch_improves_agreement_with_mujoco():
    pytest.importorskip("mujoco")
    s = open_loop.Settings(vehicle=fr.Vehicle.preset("paper"), duration=10.0)
    ra = open_loop.rotor_acceleration(s)
    for m in ("ne", "rel"):
        assert ra["rmse"]["on"][m]["eta"] < 0.01 * ra["rmse"]["off"][m]["eta"]
    # On the paper scenario the reaction cancels exactly.
    assert ra["paper_scenario_max_abs_sum_s_udot"] == 0.0


@pytest.mark.slow
def test_cli_control_quick_writes_results(tmp_path, capsys):
    (tmp_path / "results.json").write_text(json.dumps({"other": {"kept": True}}))
    rc = fastrotor.cli.main(["control", "--quick", "--plants", "ne", "--out", str(tmp_path)])
    assert rc == 0
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["other"] == {"kept": True}
    c = data["control"]
    for comp in COMPENSATIONS:
        assert c["tracking_rmse"]["ne"][comp] < 0.05
        assert c["margins"]["ne"][comp] > 1.0 and c["margins_ki"]["ne"][comp] > 1.0
    assert set(c["margin_ratio"]["ne"]) == {"attitude", "ki"}
    assert set(c["figures"]) == {
        "margin_vs_tilt.png",
        "fig3_attitude_ne.png",
        "fig3_position_ne.png",
        "tracking_3d.png",
    }
    assert set(c["margin_vs_tilt"]) == {"ne"}
    names = {x["name"] for x in c["claims"]}
    assert "continuous_limit_rel_is_routh_hurwitz" in names and "tilt_el_falls_ne_margin_held" in names
    assert all({"claim", "pass", "numbers"} <= set(x) for x in c["claims"])
    for name in c["figures"]:
        assert (tmp_path / name).stat().st_size > 10_000
    printed = capsys.readouterr().out
    assert report.control_table(c) in printed
    assert f"wrote {tmp_path / 'results.json'} and 4 figures" in printed
