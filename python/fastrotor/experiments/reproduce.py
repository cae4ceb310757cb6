"""``fastrotor reproduce`` and ``fastrotor control`` as functions: compute (:mod:`.open_loop`,
:mod:`.closed_loop`), judge (:mod:`.claims`), write (:mod:`.report`, :mod:`.figures`).

Outputs of :func:`reproduce` in ``out``: ``report.md`` (tables in the paper's layout with the
paper's published numbers beside ours, each claim with PASS/FAIL, prose built from the
numbers), ``results.json`` (every number), ``*.csv`` tables and ``*.png`` figures.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Callable

from .. import __version__
from ..simulator import SCHEMES
from ..vehicle import Vehicle
from . import closed_loop, figures, open_loop, paper_hypothesis, report, require
from .claims import claims, control_claims
from .scenario import DURATION, PUBLISHED, STEPS_S

#: The parts of a reproduction, in the order they run.
PARTS = ("model_vs_model", "step_study", "multibody", "rotor_acceleration", "paper_hypothesis", "control")


class _Progress:
    """A tqdm bar over the parts (``enabled``), or nothing."""

    def __init__(self, enabled: bool, total: int) -> None:
        self._bar = None
        if enabled:
            tqdm = require("tqdm", "the progress bar of fastrotor reproduce").tqdm
            self._bar = tqdm(total=total, desc="fastrotor reproduce", unit="part")

    def say(self, msg: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(msg, refresh=True)

    def update(self) -> None:
        if self._bar is not None:
            self._bar.update()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def reproduce(
    out: str | os.PathLike[str],
    *,
    preset: str = "paper",
    quick: bool = False,
    progress: bool = True,
    control: bool = True,
) -> dict[str, Any]:
    """Runs every experiment, judges the claims and writes the outputs into ``out``; returns
    the results (what ``results.json`` holds). ``quick``: the 10 s scenario, fewer steps and
    coarser margin searches (CI-sized); ``control``: also the closed-loop experiment."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    require("mujoco", "fastrotor reproduce (the multibody comparison)")
    vehicle = Vehicle.preset(preset)
    parts = PARTS if control else PARTS[:-1]
    bar = _Progress(progress, len(parts))
    s = open_loop.Settings(
        vehicle=vehicle,
        duration=open_loop.QUICK_DURATION if quick else DURATION,
        step_dts=open_loop.QUICK_STEP_STUDY_DTS if quick else open_loop.STEP_STUDY_DTS,
        progress=bar.say,
    )
    t0 = time.perf_counter()
    results: dict[str, Any] = {
        "version": __version__,
        "preset": preset,
        "vehicle": vehicle.to_dict(),
        "quick": quick,
        "duration": s.duration,
        "scheme": s.scheme,
        "sequence": s.sequence,
        "substeps": s.substeps,
        "schemes": list(SCHEMES),
        "steps": {"model_vs_model": list(STEPS_S), "multibody": list(STEPS_S), "step_study": list(s.step_dts)},
        "machine": report.machine(),
        "published": PUBLISHED,
    }
    timings: dict[str, float] = {}
    lap = time.perf_counter()

    def done(part: str) -> None:
        nonlocal lap
        now = time.perf_counter()
        timings[part] = now - lap
        lap = now
        bar.update()

    results["model_vs_model"], trajectories = open_loop.model_vs_model(s)
    results["scenario"] = open_loop.scenario_summary(vehicle, trajectories["0.001"]["ne"], 0.001, s.sequence)
    done("model_vs_model")
    results["step_study"] = open_loop.step_study(s)
    done("step_study")
    mb = open_loop.multibody(s)
    results["multibody"] = mb["tables"]
    results["multibody_held"] = mb["held"]
    results["rotor_speed_deviation"] = {**mb["rotor_speed_deviation"]}
    results["held_rotor_speed_deviation"] = mb["held_rotor_speed_deviation"]
    done("multibody")
    results["rotor_acceleration"] = open_loop.rotor_acceleration(s)
    results["rotor_speed_deviation"]["rotor_acceleration"] = results["rotor_acceleration"]["rotor_speed_deviation"]
    done("rotor_acceleration")
    # The paper's absolute numbers (issue 16): fitted vehicles of its own, whatever the preset.
    results["paper_hypothesis"], results["paper_hypothesis_fit"] = paper_hypothesis.run(
        quick=quick, substeps=s.substeps, progress=bar.say
    )
    done("paper_hypothesis")
    control_runs = None
    if control:
        bar.say("closed-loop control experiments")
        results["control"], control_runs = closed_loop.run_experiments(quick=quick)
        done("control")
    bar.close()
    results["wall_time_s"] = time.perf_counter() - t0
    # Wall time of each part, s (the control part's own parts: results["control"]["wall_time_s_parts"]).
    results["wall_time_s_parts"] = timings
    results["claims"] = [c.as_dict() for c in claims(results)]
    if results.get("control"):
        results["control"]["claims"] = [c.as_dict() for c in control_claims(results["control"])]
    names = figures.open_loop_figures(out, results, trajectories, 0.01)
    if control_runs is not None:
        results["control"]["figures"] = figures.control_figures(out, control_runs, results["control"])
        names += results["control"]["figures"]
    results["figures"] = names
    report.write_results_json(out / "results.json", results)
    report.write_csv(out, results)
    (out / "report.md").write_text(report.report_markdown(results))
    return results


def control(
    out: str | os.PathLike[str] | None = None,
    *,
    quick: bool = False,
    plants: Sequence[str] = closed_loop.EXPERIMENT_PLANTS,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The closed-loop experiment (:func:`.closed_loop.run_experiments`); with ``out``, writes
    its figures there and its results under ``"control"`` into ``out/results.json`` (merged
    into an existing one). Returns the results."""
    res, runs = closed_loop.run_experiments(quick=quick, plants=plants, log=log)
    res["claims"] = [c.as_dict() for c in control_claims(res)]
    if out is not None:
        path = Path(out)
        path.mkdir(parents=True, exist_ok=True)
        res["figures"] = figures.control_figures(path, runs, res)
        report.write_results_json(path / "results.json", res, key="control")
    return res
