"""The actuator margin table (python/fastrotor/experiments/actuator_margins.py), N-E plant."""

from __future__ import annotations

import pytest

pytest.importorskip("tqdm")  # the experiments extra

from fastrotor.experiments.actuator_margins import CASES, actuator_margin_table, format_table  # noqa: E402


def test_slower_motors_shrink_the_ne_margin():
    res = actuator_margin_table(quick=True, plants=("ne",), rel_tol=0.05)
    m = {label: row["ne"] for label, row in res["rows"].items()}
    assert list(m) == [c[0] for c in CASES]
    # Ideal speeds held over a period never accelerate within a step: the reaction torque is 0.
    assert m["servo + Jr u_dot"] == pytest.approx(m["ideal"], rel=0.06)
    assert m["ideal"] > 20.0
    assert m["tau_m = 20 ms"] < m["ideal"] and m["tau_m = 70 ms"] < 0.7 * m["tau_m = 20 ms"]
    # The motor lead changes what the loop sees (its rows differ from the plain motor's), and
    # every finite margin comes with how its first unstable scale fails.
    for tau in ("20", "40"):
        assert m[f"tau_m = {tau} ms + lead"] != pytest.approx(m[f"tau_m = {tau} ms"], rel=0.06)
    for label, d in res["details"].items():
        assert d["ne"]["status"] in ("attitude_limit", "saturated", "non_finite", "singularity"), label
    table = format_table(res)
    assert table.count("\n") == 2 + len(CASES) and "| tau_m = 40 ms |" in table


def test_actuator_text_names_each_time_constant():
    """The report's sentence on the actuator table names each motor by its time constant (the
    row key "tau_m = 20 ms" read back as "20 ms"), and the lead rows beside their base rows."""
    from fastrotor.experiments.report import actuator_text

    rows = {
        "ideal": {"ne": 33.1, "mujoco": 1.17},
        "tau_m = 20 ms": {"ne": 24.5, "mujoco": 27.4},
        "tau_m = 70 ms": {"ne": 11.0, "mujoco": 11.1},
        "tau_m = 20 ms + lead": {"ne": 13.6, "mujoco": 19.4},
    }
    text = actuator_text({"rows": rows, "plants": ["ne", "mujoco"], "lead": 0.5})
    assert "20 ms: N-E 24.5 / MuJoCo 27.4, 70 ms: N-E 11 / MuJoCo 11.1 (at most 12% apart)" in text
    assert "20 ms: ne 24.5 -> 13.6, mujoco 27.4 -> 19.4" in text
