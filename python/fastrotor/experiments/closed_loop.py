"""The closed-loop experiment of the paper's section 4.3, computed (judged in :mod:`.claims`,
written by :mod:`.report` and :mod:`.figures`).

Helix tracking (:data:`~.scenario.CONTROL_SCENARIO`) on the ``paper`` vehicle from the reference
state with a 0.05 rad attitude offset, nominal triple-pole gains (outer 1 rad/s, inner 10 rad/s,
yaw 1.5 rad/s), 1 ms plant step, 500 Hz control, for each plant (``"ne"``: Newton-Euler in Rust;
``"mujoco"``: the multibody plant) and compensation (``el``, ``rel``, ``none``). Both plants fly
the same actuator (:data:`SCENARIO_MOTOR`: first-order motors, and the N-E plant's
rotor-acceleration torque on, which MuJoCo's rotor hinges always have), so that the plants differ
only in how they integrate the rigid-body dynamics (issues 10 and 11):

- ``tracking_rmse[plant][comp]``: position RMSE (m) at the nominal gains after the transient;
- ``margins[plant][comp]``: the largest stable scale of all attitude gains together;
  ``margins_ki[plant][comp]``: of the attitude Ki alone (:meth:`ClosedLoop.margin`; batched in
  Rust for N-E, 8 scales per batch; for MuJoCo every search of the experiment at once, side by
  side, :func:`run_experiments`);
- ``margin_ratio[plant][scaling]``: rel / el;
- ``fig3``: the paper's Fig. 3 structure and Ki levels (:data:`PAPER_FIG3`), the scenario
  where the models differ (:func:`fig3_scenario`) and per plant the three Ki levels placed on
  our margins there (:func:`fig3_levels`) and which compensation is stable at each;
- ``margin_vs_tilt[plant][comp]``: the margins over a family of helices demanding tilts from
  0.05 to 0.8 rad, yaw held and tangent (:mod:`.tilt_study`), with ``margin_vs_tilt_settings``;
- ``continuous_limit`` (N-E, ideal actuators: the exactness of the inversion is a property of
  the rigid-body loop): the attitude loop alone, level and tilted, Ki-alone margins of E-L and
  r-E-L as the control period goes to the step (:func:`.tilt_study.continuous_limit`);
- ``actuator_margins``: the all-gain margins of r-E-L on the nominal helix with ideal actuators,
  MuJoCo's servo, first-order motors of 20, 40, 70 ms and the controller's motor lead
  (:mod:`.actuator_margins`);
- ``margins_without_saturation_criterion`` (N-E, the attitude bound alone);
- ``wall_time_s_parts``: the wall time of each part, s.
"""

from __future__ import annotations

import importlib.util
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from ..control import (
    COMPENSATIONS,
    SCALINGS,
    ClosedLoop,
    ClosedLoopResult,
    Criterion,
    Gains,
    Helix,
    Job,
    Margin,
    reference_state,
    run_together,
)
from ..control.loop import _finite_or_none, _scale
from ..vehicle import Motor, Vehicle
from . import tilt_study
from .scenario import CONTROL_SCENARIO

#: The actuator of the section 4.3 experiment, on both plants: a first-order motor per rotor
#: (tau_m = 30 ms, within the 20-70 ms of real motors; RotorPy's Crazyflie has 72 ms), and on
#: the Rust plants the rotor-acceleration reaction ``-Jr sum s_i u_dot_i e3`` that MuJoCo's
#: hinges carry. ``None`` would be the ideal actuator: instant rotor speeds on the N-E plant,
#: MuJoCo's rotor servo (a double pole at -1/h, h = 1 ms, the MuJoCo step) on the other, two different
#: actuators (issue 10: all-gain margins of 33 against 1.2).
SCENARIO_MOTOR: Motor | None = Motor(time_constant=0.03)

#: The plants the experiment can fly.
EXPERIMENT_PLANTS = ("ne", "mujoco")
#: The compensations of the Fig. 3 columns.
FIG3_COMPENSATIONS = ("el", "rel")
#: Control samples between records of the figure runs (100 Hz at 500 Hz control).
RECORD_EVERY = 5

CRITERION_DEFINITION = (
    "stable iff, at every control sample over the run, the state is finite and away from "
    "the Euler singularity, max_i |wrap(eta_ref - eta)_i| < 0.5 rad, and no rotor saturates at or after "
    "the 5 s transient (the run starts on the reference with a 0.05 rad attitude offset per axis)"
)


@dataclass
class Fig3Rows:
    """The runs of one Fig. 3: ``rows[i][comp]`` at gain scale ``scales[i]``."""

    scales: list[float]
    rows: list[dict[str, ClosedLoopResult]]


@dataclass
class ControlRuns:
    """The recorded trajectories behind the figures: ``tracking[plant][comp]`` at the nominal
    gains, ``fig3[plant]`` (Ki alone, at the scenario where the models differ)."""

    tracking: dict[str, dict[str, ClosedLoopResult]] = field(default_factory=dict)
    fig3: dict[str, Fig3Rows] = field(default_factory=dict)


def scenario_objects(quick: bool, motor: bool = True) -> tuple[Vehicle, Helix, Gains, np.ndarray, float]:
    """The vehicle (with :data:`SCENARIO_MOTOR` if ``motor``, else ideal actuators), helix,
    nominal gains, initial state and duration (s) of the scenario."""
    sc = CONTROL_SCENARIO
    vehicle = Vehicle.preset(sc["vehicle"])
    if motor and SCENARIO_MOTOR is not None:
        vehicle = vehicle.replace(motor=SCENARIO_MOTOR)
    h = sc["helix"]
    helix = Helix(radius=h["radius"], rate=h["rate"], climb=h["climb"], start=h["start"], yaw=h["yaw"])
    gp = sc["gains"]
    gains = Gains.triple_pole(gp["position_pole"], gp["attitude_pole"], gp["yaw_pole"])
    q0 = reference_state(helix, vehicle, attitude_offset=sc["attitude_offset"])
    duration = sc["duration_quick"] if quick else sc["duration"]
    return vehicle, helix, gains, q0, duration


def scenario_loop(vehicle: Vehicle, plant: str, compensation: str, **kw: Any) -> ClosedLoop:
    """A :class:`ClosedLoop` with the scenario's step, control period, scheme and transient,
    and (unless ``rotor_acceleration`` is given) the rotor-acceleration torque on the Rust plants
    for a vehicle with a first-order motor (the reaction MuJoCo's hinges always have)."""
    sc = CONTROL_SCENARIO
    kw.setdefault("rotor_acceleration", not vehicle.motor.is_ideal)
    return ClosedLoop(
        vehicle,
        plant=plant,
        compensation=compensation,
        dt=sc["dt"],
        control_every=sc["control_every"],
        scheme=sc["scheme"],
        transient=sc["transient"],
        **kw,
    )


#: The paper's Fig. 3 as far as its text fixes it (section 4.3).
PAPER_FIG3: dict[str, Any] = {
    "structure": (
        "a PID controller with feedback linearization on the attitude: the attitude model (E-L or r-E-L) is "
        "inverted so that the commanded angular acceleration is eta_ddot_cmd = Kp e + Ki int(e) + Kd e_dot; "
        "the paper gives neither Kp, Kd, the position loop, the vehicle nor the control rate"
    ),
    "ki_levels": [8e3, 15.5e3, 16e3],
    "ki_units": "1/s^3 (rad/s^2 of eta_ddot_cmd per rad s of int(e)), our PID.ki",
    "pattern": (
        "(a, b) at 8e3 the same; E-L unstable at a gain where r-E-L is still stable; "
        "16e3 is 3.2 % above 15.5e3, so r-E-L's limit lies near them"
    ),
}
#: The ratio of the paper's first two Ki levels (8e3 / 15.5e3) and of its last two (16 / 15.5).
PAPER_LEVEL_RATIOS = (8.0 / 15.5, 16.0 / 15.5)


def fig3_levels(m_el: float, m_rel: float) -> list[float]:
    """The three Ki scales of the Fig. 3 rows, placed on our margins as the paper's three
    levels sit on theirs: the middle level between the two margins (their geometric mean: E-L
    and r-E-L on opposite sides) when they differ by more than 2 %, else 2 % below both; the
    first at the paper's ratio 8 / 15.5 of it (both stable); the last 3.2 % above the larger
    margin (the paper's 16 / 15.5: both unstable). A margin of 0 (unstable at the nominal gains)
    counts as the nominal scale 1."""
    lo, hi = max(min(m_el, m_rel), 1.0), max(m_el, m_rel, 1.0)
    mid = math.sqrt(lo * hi) if hi / lo > 1.02 else 0.98 * lo
    return [PAPER_LEVEL_RATIOS[0] * mid, mid, PAPER_LEVEL_RATIOS[1] * hi]


def fig3_scenario(family: dict[str, Any]) -> tuple[str, float, str]:
    """The family member where the models differ most: the largest ratio r-E-L / E-L of the
    Ki-alone margin on the N-E plant (on MuJoCo if N-E was not run), among the members every
    plant flew; its plant, tilt and yaw mode."""
    plant = "ne" if "ne" in family else next(iter(family))
    flown = set.intersection(*({(r["tilt"], r["yaw"]) for r in fam["rel"]} for fam in family.values()))
    rows = [(r, e) for r, e in zip(family[plant]["rel"], family[plant]["el"]) if (r["tilt"], r["yaw"]) in flown]

    def ratio(pair: tuple[dict[str, Any], dict[str, Any]]) -> float:
        rel, el = pair
        return rel["margin_ki"] / el["margin_ki"] if el["margin_ki"] > 0 else math.inf

    best = max(rows, key=ratio)[0]
    return plant, best["tilt"], best["yaw"]


def _row(fam: dict[str, list[dict[str, Any]]], comp: str, tilt: float, yaw: str) -> dict[str, Any]:
    return next(r for r in fam[comp] if (r["tilt"], r["yaw"]) == (tilt, yaw))


def fig3_runs(
    vehicle: Vehicle, gains: Gains, family: dict[str, Any], quick: bool, say: Callable[[str], None]
) -> tuple[dict[str, Any], dict[str, Fig3Rows]]:
    """Fig. 3 on each plant at the scenario of :func:`fig3_scenario`, Ki alone at the levels of
    :func:`fig3_levels` from that plant's margins there, E-L and r-E-L, divergence shown (no
    stop at the violation). Returns ``results["control"]["fig3"]`` and the recorded rows."""
    chosen, tilt, yaw = fig3_scenario(family)
    member = next(m for m in tilt_study.family(vehicle, quick) if (m.tilt, m.yaw) == (tilt, yaw))
    q0 = tilt_study.start_state(vehicle, member.helix)
    steps = int(round(CONTROL_SCENARIO["duration"] / CONTROL_SCENARIO["dt"]))
    if quick:
        steps = int(round(CONTROL_SCENARIO["duration_quick"] / CONTROL_SCENARIO["dt"]))
    show = Criterion(stop_on_violation=False)
    out: dict[str, Any] = {
        "paper": PAPER_FIG3,
        "scenario": {"tilt": member.tilt, "rate": member.rate, "yaw": member.yaw, "chosen_on": chosen},
        "duration": steps * CONTROL_SCENARIO["dt"],
        "actuator": (
            "ideal actuators"
            if vehicle.motor.is_ideal
            else f"motors tau_m = {1e3 * vehicle.motor.time_constant:g} ms on both plants"
        ),
        "plants": {},
    }
    rows_out: dict[str, Fig3Rows] = {}
    ki_nominal = gains.attitude.ki.tolist()
    for plant in family:
        m_el, m_rel = (_row(family[plant], c, tilt, yaw)["margin_ki"] for c in ("el", "rel"))
        scales = fig3_levels(m_el, m_rel)
        loops = {c: tilt_study._loop(vehicle, plant, c) for c in FIG3_COMPENSATIONS}
        jobs = [Job(loops[c], q0, member.helix, gains.scaled(ki=s)) for s in scales for c in FIG3_COMPENSATIONS]
        res = run_together(jobs, steps=steps, record_every=RECORD_EVERY, criterion=show)
        rows = [dict(zip(FIG3_COMPENSATIONS, res[2 * i : 2 * i + 2])) for i in range(len(scales))]
        rows_out[plant] = Fig3Rows(scales, rows)
        out["plants"][plant] = {
            "margins_ki": {"el": m_el, "rel": m_rel},
            "scales": scales,
            "ki_roll_pitch": [s * ki_nominal[0] for s in scales],
            "stable": [{c: row[c].stable for c in FIG3_COMPENSATIONS} for row in rows],
        }
        say(
            f"[{plant}] Fig. 3 at tilt {member.tilt:g} rad, yaw {member.yaw}: Ki scales "
            + ", ".join(f"{x:.3g}" for x in scales)
        )
    return out, rows_out


def mujoco_available() -> bool:
    """Whether the MuJoCo plant can run (the ``mujoco`` and ``scipy`` packages import)."""
    return all(importlib.util.find_spec(m) is not None for m in ("mujoco", "scipy"))


def _ratio(rel: float, el: float) -> float | None:
    return rel / el if el > 0 else None


def check_plants(plants: Sequence[str]) -> list[str]:
    """``plants`` as a list of names among :data:`EXPERIMENT_PLANTS` (case-insensitive)."""
    if isinstance(plants, str):
        raise TypeError(f"plants must be a sequence of plant names, got the string {plants!r}")
    out = []
    for i, p in enumerate(plants):
        if not isinstance(p, str):
            raise TypeError(f"plants[{i}] must be a string, got {type(p).__name__}")
        if p.lower() not in EXPERIMENT_PLANTS:
            raise ValueError(f"plants[{i}] must be one of {', '.join(map(repr, EXPERIMENT_PLANTS))}, got {p!r}")
        out.append(p.lower())
    return out


def _store_margins(res: dict[str, Any], plant: str, margins: dict[str, dict[str, Margin]]) -> None:
    res["margins"][plant] = {c: margins["attitude"][c].margin for c in COMPENSATIONS}
    res["margins_ki"][plant] = {c: margins["ki"][c].margin for c in COMPENSATIONS}
    res["margin_ratio"][plant] = {sc: _ratio(margins[sc]["rel"].margin, margins[sc]["el"].margin) for sc in SCALINGS}
    res["margin_details"][plant] = {sc: {c: margins[sc][c].to_dict() for c in COMPENSATIONS} for sc in SCALINGS}


def run_experiments(
    *,
    quick: bool = False,
    plants: Sequence[str] = EXPERIMENT_PLANTS,
    log: Callable[[str], None] | None = None,
) -> tuple[dict[str, Any], ControlRuns]:
    """The experiment (module docs): the results (what ``results.json`` holds under
    ``"control"``) and the recorded runs for the figures. ``log`` receives a line per stage.
    ``quick``: 10 s runs and coarser searches. Without MuJoCo installed, the MuJoCo plant is
    skipped (and ``log`` says so).

    Order: the tracking runs; everything on the Rust plant (nominal margins, the tilt family,
    the continuous-time limit, the actuator table's N-E column); then every MuJoCo margin search
    of the experiment (nominal helix, tilt family, actuator table) in one
    :func:`.tilt_study.run_searches`, each started around the N-E margin of the same loop; then
    Fig. 3. ``wall_time_s_parts`` records each part's wall time."""
    tic = time.perf_counter()
    say = log or (lambda _s: None)
    plants = check_plants(plants)
    if "mujoco" in plants and not mujoco_available():
        say("mujoco is not installed: skipping the MuJoCo plant (pip install 'fastrotor[paper]')")
        plants = [p for p in plants if p != "mujoco"]
    vehicle, helix, gains, q0, duration = scenario_objects(quick)
    steps = int(round(duration / CONTROL_SCENARIO["dt"]))
    # The nominal helix's final bracket widths (quick: MuJoCo's at the family's 5 %).
    rel_tol = {"ne": 2e-3 if quick else 5e-4, "mujoco": 5e-2 if quick else 1e-2}
    from .actuator_margins import ActuatorTable

    res: dict[str, Any] = {
        "scenario": {
            **CONTROL_SCENARIO,
            "duration_used": duration,
            "quick": quick,
            "gains_nominal": gains.to_dict(),
            "motor": None if vehicle.motor.is_ideal else asdict(vehicle.motor),
            "rotor_acceleration": not vehicle.motor.is_ideal,
        },
        "criterion": {**asdict(Criterion()), "definition": CRITERION_DEFINITION},
        "tracking_rmse": {},
        "tracking": {},
        "margins": {},
        "margins_ki": {},
        "margin_ratio": {},
        "margin_details": {},
        "figures": [],
    }
    parts: dict[str, float] = {}
    runs = ControlRuns()
    loops = {plant: {c: scenario_loop(vehicle, plant, c) for c in COMPENSATIONS} for plant in plants}
    for plant in plants:
        t0 = time.perf_counter()
        # MuJoCo: the three side by side (one batch), as every MuJoCo run below.
        tracked = run_together(
            [Job(loops[plant][c], q0, helix, gains) for c in COMPENSATIONS], steps=steps, record_every=RECORD_EVERY
        )
        runs.tracking[plant] = dict(zip(COMPENSATIONS, tracked))
        res["tracking_rmse"][plant] = {c: _finite_or_none(r.position_rmse) for c, r in runs.tracking[plant].items()}
        res["tracking"][plant] = {c: r.summary() for c, r in runs.tracking[plant].items()}
        say(
            f"[{plant}] tracking RMSE (m): "
            + ", ".join(f"{c} {res['tracking_rmse'][plant][c]:.3e}" for c in COMPENSATIONS)
        )
        parts[f"{plant}_tracking"] = time.perf_counter() - t0

    fsteps = tilt_study.family_steps(quick)
    members = {plant: tilt_study.family(vehicle, quick, plant) for plant in plants}
    family: dict[str, Any] = {}
    found: dict[str, dict[str, dict[str, Margin]]] = {}
    table = ActuatorTable(quick=True, plants=tuple(plants))
    if "ne" in plants:
        t0 = time.perf_counter()
        found["ne"] = nominal_margins(vehicle, "ne", loops["ne"], q0, helix, gains, steps, quick, rel_tol["ne"], say)
        _store_margins(res, "ne", found["ne"])
        # The same margins with the attitude bound alone (saturation allowed after the
        # transient): what the bang-bang limit cycle of a too-fast loop would count as.
        bounded_only = Criterion(saturation_after_transient=False)
        res["margins_without_saturation_criterion"] = {
            "ne": {
                sc: {
                    c: scenario_loop(vehicle, "ne", c, criterion=bounded_only)
                    .margin(q0, helix, gains, scaling=sc, steps=steps, rel_tol=rel_tol["ne"])
                    .margin
                    for c in COMPENSATIONS
                }
                for sc in SCALINGS
            }
        }
        parts["ne_nominal_margins"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        family["ne"] = tilt_study.margins_ne(vehicle, members["ne"], gains, fsteps, tilt_study.ne_tolerance(quick))
        parts["ne_margin_vs_tilt"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        ideal = scenario_objects(quick, motor=False)[0]
        res["continuous_limit"] = tilt_study.continuous_limit(ideal, gains, quick=quick, log=say)
        parts["ne_continuous_limit"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        # The table's own setting (10 s runs, 2 %) in full runs too: it compares actuators on
        # the nominal helix, where every failure it finds comes before 8 s.
        table.ne(say)
        parts["ne_actuator_margins"] = time.perf_counter() - t0
    actuator_found = None
    if "mujoco" in plants:
        t0 = time.perf_counter()
        groups = [
            nominal_searches(loops["mujoco"], q0, helix, gains, steps, rel_tol["mujoco"], found.get("ne")),
            tilt_study.mujoco_searches(
                vehicle, members["mujoco"], gains, fsteps, *tilt_study.mujoco_tolerances(quick), family.get("ne")
            ),
        ]
        act = table.mujoco_searches()
        if act is not None:
            groups.append(act)
        got = tilt_study.run_searches(groups, say)
        wall = time.perf_counter() - t0
        found["mujoco"] = nominal_from(got[0], wall)
        _store_margins(res, "mujoco", found["mujoco"])
        family["mujoco"] = tilt_study.mujoco_rows(members["mujoco"], got[1])
        actuator_found = got[2] if act is not None else None
        parts["mujoco_margins"] = wall
    for plant in plants:
        for sc in SCALINGS:
            say(
                f"[{plant}] margin ({sc}): "
                + ", ".join(f"{c} {res['margin_details'][plant][sc][c]['margin']:.4g}" for c in COMPENSATIONS)
            )
    t0 = time.perf_counter()
    res["actuator_margins"] = table.result(actuator_found, say)
    parts["mujoco_actuator_failures"] = time.perf_counter() - t0
    res["margin_vs_tilt"] = family
    res["margin_vs_tilt_settings"] = tilt_study.settings(quick)
    t0 = time.perf_counter()
    res["fig3"], runs.fig3 = fig3_runs(vehicle, gains, family, quick, say)
    parts["fig3_runs"] = time.perf_counter() - t0
    res["wall_time_s_parts"] = parts
    res["wall_time_s"] = time.perf_counter() - tic
    say("control parts (s): " + ", ".join(f"{k} {v:.1f}" for k, v in parts.items()))
    return res, runs


def nominal_margins(
    vehicle: Vehicle,
    plant: str,
    loops: dict[str, ClosedLoop],
    q0: np.ndarray,
    helix: Helix,
    gains: Gains,
    steps: int,
    quick: bool,
    rel_tol: float,
    log: Callable[[str], None],
    seeds: dict[str, dict[str, Margin]] | None = None,
) -> dict[str, dict[str, Margin]]:
    """``[scaling][comp]`` margins on the scenario's helix: the Rust plant's batched searches
    (N-E), or every search at once side by side (MuJoCo, :func:`nominal_searches`, started
    around the N-E margins ``seeds`` when given)."""
    out: dict[str, dict[str, Margin]] = {sc: {} for sc in SCALINGS}
    if plant != "mujoco":
        for sc in SCALINGS:
            for c, loop in loops.items():
                kw: dict[str, Any] = {"rel_tol": rel_tol}
                if quick:
                    kw.update(points=4)
                out[sc][c] = loop.margin(q0, helix, gains, scaling=sc, steps=steps, **kw)
        return out
    tic = time.perf_counter()
    (got,) = tilt_study.run_searches([nominal_searches(loops, q0, helix, gains, steps, rel_tol, seeds)], log)
    return nominal_from(got, time.perf_counter() - tic)


def nominal_searches(
    loops: dict[str, ClosedLoop],
    q0: np.ndarray,
    helix: Helix,
    gains: Gains,
    steps: int,
    rel_tol: float,
    seeds: dict[str, dict[str, Margin]] | None = None,
) -> tilt_study.Searches:
    """The MuJoCo plant's nominal-helix searches (:data:`SCALINGS` x the ``loops``' compensations),
    started around the N-E margins ``seeds`` when given; :func:`nominal_from` reads them."""
    keys = [(sc, c) for sc in SCALINGS for c in COMPENSATIONS]
    return tilt_study.Searches(
        lambda i, s: Job(loops[keys[i][1]], q0, helix, _scale(gains, keys[i][0], s)),
        [tilt_study.seeded_bracket(seeds[sc][c].margin if seeds else None) for sc, c in keys],
        [steps] * len(keys),
        [rel_tol] * len(keys),
    )


def nominal_from(found: list[dict[str, Any]], wall: float) -> dict[str, dict[str, Margin]]:
    """``[scaling][comp]`` margins from the results of :func:`nominal_searches` (``wall``: the
    search's wall time, s)."""
    out: dict[str, dict[str, Margin]] = {sc: {} for sc in SCALINGS}
    keys = [(sc, c) for sc in SCALINGS for c in COMPENSATIONS]
    for (sc, c), f in zip(keys, found):
        out[sc][c] = Margin(
            margin=f["margin"],
            unstable=f["unstable"],
            evaluations=f["evaluations"],
            batches=f["evaluations"] - 1,
            monotone=True,
            scaling=sc,
            wall_time=wall,
        )
    return out
