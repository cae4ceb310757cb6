"""The mechanism of the paper's section 4.3, measured: the stability margin of each compensation
as a function of the attitude the reference demands, on both plants.

E-L and r-E-L differ only through ``W(eta)``: r-E-L's torque is ``W^-T`` times E-L's, so at
``eta = 0`` (``W = I``) the two inversions are the same and at a tilt ``eta`` E-L's inversion is
off by ``W^T``: the closed attitude loop is then ``eta_ddot = J_R^-1 W^T J_R (eta_ddot_cmd + ...)``
instead of ``eta_ddot_cmd``, a gain and a cross-coupling that grow with the tilt. The family of
helices below sweeps that tilt.

**Family.** Helices of radius ``R`` = 2 m and climb 0.2 m/s (the scenario's), rate
``w = sqrt(g tan(tilt) / R)`` so that the centripetal acceleration ``R w^2`` demands the tilt
``atan(R w^2 / g)`` = ``tilt`` (rad), for each tilt of :data:`TILTS` (MuJoCo: the subset
:data:`MUJOCO_TILTS`; quick: :data:`TILTS_QUICK` on both) and each yaw mode (``held``: roll and pitch each swing by ``+-tilt``; ``tangent``: a steady bank
``tilt`` and a yaw rate ``w``). The controller's tilt limit is raised to :data:`FAMILY_MAX_TILT`
so that the largest tilt is demanded, not clipped.

**Margins.** For each helix, plant and compensation, from the reference state with the
scenario's attitude offset, over :data:`FAMILY_DURATION` s runs (shorter than the scenario's
20 s, to keep the MuJoCo family within minutes): the largest stable scale of all attitude gains (``margin``) and of
the attitude Ki alone (``margin_ki``), by the scenario's criterion and run length. N-E: the Rust
plant's batched search (:meth:`~fastrotor.control.ClosedLoop.margin`, 8 scales per batch in
parallel). MuJoCo: every search of the family at once (:func:`mujoco_searches`; in
``fastrotor reproduce`` together with the experiment's other MuJoCo searches,
:func:`run_searches`), a log-bisection whose rounds fly all the searches' trial scales side by
side (:func:`fastrotor.control.run_together`, one :class:`~fastrotor.mujoco.MujocoPlantBatch`),
each started around the N-E margin of the same helix, all gains to 2 % and Ki alone to 5 %
(:data:`MUJOCO_REL_TOL_KI`).

**Same actuator on both plants.** The actuator is a property of the vehicle: both plants fly
the one ``vehicle`` passed in. The experiment passes the scenario's vehicle with first-order
motors (:data:`.closed_loop.SCENARIO_MOTOR`, tau_m = 30 ms), and the Rust plant then carries the
rotor-acceleration reaction that MuJoCo's hinges have (:func:`.closed_loop.scenario_loop`); with
ideal actuators the two plants would differ in the actuator itself (the N-E plant's speeds
jump to each command, MuJoCo's servo steps them within a millisecond and kicks the frame in
yaw), which is what issue 10's table measures.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Callable, Literal, cast

import numpy as np

from ..control import (
    COMPENSATIONS,
    SCALINGS,
    ClosedLoop,
    Gains,
    Helix,
    Hover,
    Job,
    reference_state,
    run_together,
)
from ..control.loop import _scale
from ..kinematics import w_matrix
from ..vehicle import Vehicle
from .scenario import CONTROL_SCENARIO

#: Demanded tilts of the full run's family, rad.
TILTS = (0.05, 0.3, 0.55, 0.8)
#: Demanded tilts of ``--quick``, rad.
TILTS_QUICK = (0.05, 0.8)
#: The full run's tilts flown on MuJoCo too, rad (a subset of :data:`TILTS`: both ends, which
#: the claims compare, and one between; the N-E plant, 30x cheaper per trajectory, flies all).
MUJOCO_TILTS = (0.05, 0.55, 0.8)
#: Yaw modes of the family (quick: held only).
YAWS: tuple[Literal["held", "tangent"], ...] = ("held", "tangent")
YAWS_QUICK: tuple[Literal["held", "tangent"], ...] = ("held",)
#: Relative width of MuJoCo's final brackets (full run, quick): all attitude gains, and the
#: Ki-alone searches (coarser: the Ki-alone claims compare margins 2x or 5 % apart against a
#: 5 % tolerance, and the N-E plant measures the same curves to 0.1 %).
MUJOCO_REL_TOL = 2e-2
MUJOCO_REL_TOL_QUICK = 5e-2
MUJOCO_REL_TOL_KI = 5e-2
#: Run length of each trajectory of the family, s (full run, quick): the scenario's 5 s
#: transient and 5 s after it (the failures the margins find come before 1 s, or as rotor
#: saturation at the end of the transient).
FAMILY_DURATION = 10.0
FAMILY_DURATION_QUICK = 10.0
#: The controller's tilt limit in the family, rad (above the largest demanded tilt).
FAMILY_MAX_TILT = 1.1
#: MuJoCo's parallel bisection: the initial bracket of scales (checked: the lower edge, the
#: nominal gains, stable, the upper unstable; otherwise the margin is reported as 0 / at least
#: the upper edge). As the Rust search (which starts at 1 and grows), it looks above the
#: nominal gains only: on MuJoCo E-L and r-E-L are unstable again at an all-gain scale of 0.25.
MUJOCO_BRACKET = (1.0, 64.0)
#: A MuJoCo search seeded by the N-E plant's margin starts on ``[m / SEED_SPAN, m SEED_SPAN]``.
SEED_SPAN = 1.25


@dataclass(frozen=True)
class FamilyMember:
    """One helix of the family: the tilt it demands (rad), its rate (rad/s), its yaw mode, and
    ``w_singular_min``: the smallest singular value of ``W(eta_ref)`` along the reference
    (:func:`w_singular_min`; 1 where ``W`` is a rotation)."""

    tilt: float
    rate: float
    yaw: Literal["held", "tangent"]
    helix: Helix
    w_singular_min: float


#: Reference samples per helix period for :func:`w_singular_min`.
W_SAMPLES = 64


def w_singular_min(vehicle: Vehicle, helix: Helix) -> float:
    """The smallest singular value of ``W(eta_ref(t))`` over one period of ``helix`` (the
    attitude its acceleration and yaw demand, :func:`~fastrotor.control.reference_state`).

    E-L's inversion differs from the exact one by ``W^T`` (module docs). Where ``W`` is a rotation
    (all singular values 1: a steady bank with zero pitch, ``W = R_x(phi)`` for ``zyx``) that
    error couples the axes but keeps the loop gain; where roll and pitch swing together its
    singular values fall below 1 and E-L's attitude loop loses gain along that direction."""
    period = 2.0 * math.pi / helix.rate
    eta = np.array(
        [
            reference_state(helix, vehicle, t=t, max_tilt=FAMILY_MAX_TILT)[3:6]
            for t in np.linspace(0.0, period, W_SAMPLES, endpoint=False)
        ]
    )
    return float(np.linalg.svd(w_matrix(eta), compute_uv=False).min())


def rate_for_tilt(tilt: float, radius: float, gravity: float) -> float:
    """The helix rate ``sqrt(g tan(tilt) / R)`` (rad/s) whose centripetal acceleration demands
    ``tilt`` (rad)."""
    return math.sqrt(gravity * math.tan(tilt) / radius)


def tilts(quick: bool, plant: str = "ne") -> tuple[float, ...]:
    """The demanded tilts (rad) flown on ``plant``: :data:`TILTS_QUICK` (quick), else
    :data:`MUJOCO_TILTS` on MuJoCo and :data:`TILTS` on the Rust plant."""
    if quick:
        return TILTS_QUICK
    return MUJOCO_TILTS if plant == "mujoco" else TILTS


def family(vehicle: Vehicle, quick: bool, plant: str = "ne") -> list[FamilyMember]:
    """The helices of the study (module docs) flown on ``plant`` (:func:`tilts`), tilt-major."""
    h = CONTROL_SCENARIO["helix"]
    base = Helix(radius=h["radius"], rate=h["rate"], climb=h["climb"], start=h["start"], yaw=h["yaw"])
    out = []
    for tilt in tilts(quick, plant):
        rate = rate_for_tilt(tilt, base.radius, vehicle.gravity)
        for yaw in YAWS_QUICK if quick else YAWS:
            helix = replace(base, rate=rate, yaw=yaw)
            out.append(FamilyMember(tilt, rate, yaw, helix, w_singular_min(vehicle, helix)))
    return out


def _loop(vehicle: Vehicle, plant: str, compensation: str, **kw: Any) -> Any:
    from .closed_loop import scenario_loop

    return scenario_loop(vehicle, plant, compensation, max_tilt=FAMILY_MAX_TILT, **kw)


def start_state(vehicle: Vehicle, helix: Helix) -> np.ndarray:
    """The reference state of ``helix`` with the scenario's attitude offset."""
    return reference_state(
        helix, vehicle, attitude_offset=CONTROL_SCENARIO["attitude_offset"], max_tilt=FAMILY_MAX_TILT
    )


def margins_ne(
    vehicle: Vehicle, members: Sequence[FamilyMember], gains: Gains, steps: int, rel_tol: float
) -> dict[str, list[dict[str, Any]]]:
    """``[comp]`` -> one row per member: the N-E plant's margins (Rust batched searches) and
    how the nominal-gain run ended (``nominal``)."""
    out: dict[str, list[dict[str, Any]]] = {c: [] for c in COMPENSATIONS}
    for c in COMPENSATIONS:
        loop = _loop(vehicle, "ne", c)
        for m in members:
            q0 = start_state(vehicle, m.helix)
            row: dict[str, Any] = {"tilt": m.tilt, "rate": m.rate, "yaw": m.yaw, "w_singular_min": m.w_singular_min}
            for sc, key in zip(SCALINGS, ("margin", "margin_ki")):
                row[key] = loop.margin(q0, m.helix, gains, scaling=sc, steps=steps, rel_tol=rel_tol).margin
            row["nominal"] = _status(loop.run(q0, m.helix, gains, steps=steps, record_every=None))
            out[c].append(row)
    return out


def seeded_bracket(seed: float | None, limits: tuple[float, float] = MUJOCO_BRACKET) -> tuple[float, float]:
    """The first bracket of a MuJoCo search given the N-E plant's margin ``seed`` of the same
    loop (same actuator; the plants agree within :data:`SEED_SPAN`, which the agreement claim
    checks): ``seed / SEED_SPAN .. seed * SEED_SPAN`` within ``limits``; ``limits`` without a
    seed (or for a seed of 0). Either way :func:`parallel_margins` verifies both edges and moves
    the bracket until it holds the margin, so a seed only saves trial runs."""
    lo, hi = limits
    if seed is None or not math.isfinite(seed) or seed <= lo:
        return limits
    return max(lo, seed / SEED_SPAN), min(hi, seed * SEED_SPAN)


def parallel_margins(
    jobs_at: Callable[[int, float], Job],
    count: int,
    steps: int | Sequence[int],
    bracket: tuple[float, float] | Sequence[tuple[float, float]],
    rel_tol: float | Sequence[float],
    log: Callable[[str], None] | None = None,
    limits: tuple[float, float] = MUJOCO_BRACKET,
) -> list[dict[str, Any]]:
    """``count`` margin searches at once: search ``i`` at scale ``s`` flies ``jobs_at(i, s)``
    for ``steps`` plant steps (one count, or one per search) to the tolerance ``rel_tol`` (one,
    or one per search).

    Round 0 flies both edges of each search's ``bracket`` (one for all, or one per search).
    An unstable lower edge moves the bracket down (the edge becomes the upper one, the lower
    one a factor 4 lower, never below ``limits[0]``: unstable there gives margin 0), a stable
    upper edge moves it up (never above ``limits[1]``: stable there gives ``unstable = inf``).
    Once the bracket holds the margin each round flies its geometric midpoint, every unresolved
    search side by side (:func:`fastrotor.control.run_together`), until ``hi / lo - 1 <=
    rel_tol``. Returns per search ``margin`` (the last stable scale; 0 if ``limits[0]`` is
    unstable), ``unstable`` (the first unstable one above it; ``inf`` if ``limits[1]`` is stable),
    ``evaluations`` and ``at_lower_edge`` (how the run at the lowest scale flown ended)."""
    floor, ceil = limits
    say = log or (lambda _s: None)
    if isinstance(bracket[0], (int, float)):
        one = cast("tuple[float, float]", bracket)
        edges = [(float(one[0]), float(one[1]))] * count
    else:
        edges = [(float(a), float(b)) for a, b in cast("Sequence[tuple[float, float]]", bracket)]
    if len(edges) != count:
        raise ValueError(f"bracket must be one (lo, hi) or {count} of them, got {len(edges)}")
    n_steps = [int(steps)] * count if isinstance(steps, (int, np.integer)) else [int(n) for n in steps]
    tols = [float(rel_tol)] * count if isinstance(rel_tol, (int, float)) else [float(t) for t in rel_tol]
    if len(n_steps) != count or len(tols) != count:
        raise ValueError(f"steps and rel_tol must be one value or {count} of them, got {len(n_steps)} and {len(tols)}")
    lo: list[float | None] = [None] * count  # largest scale known stable
    hi: list[float | None] = [None] * count  # smallest scale known unstable
    evals = [0] * count
    lowest: dict[int, tuple[float, Any]] = {}
    trials: dict[int, list[float]] = {i: [float(a), float(b)] for i, (a, b) in enumerate(edges)}
    rounds = 0
    while trials:
        tic = time.perf_counter()
        order = [(i, s) for i, ss in trials.items() for s in ss]
        res = run_together([jobs_at(i, s) for i, s in order], steps=[n_steps[i] for i, _ in order], record_every=None)
        for (i, s), r in zip(order, res):
            evals[i] += 1
            if i not in lowest or s < lowest[i][0]:
                lowest[i] = (s, r)
            if r.stable:
                known = lo[i]
                lo[i] = s if known is None else max(known, s)
            else:
                known = hi[i]
                hi[i] = s if known is None else min(known, s)
        if rounds:
            say(f"[mujoco] bisection round {rounds}: {len(order)} runs in {time.perf_counter() - tic:.1f} s")
        rounds += 1
        trials = {}
        for i in range(count):
            li, hi_i = lo[i], hi[i]
            if li is not None and hi_i is not None and hi_i < li:
                li = lo[i] = None  # not monotone: search below the unstable scale
            if li is None:  # no stable scale yet: below the lowest unstable one
                assert hi_i is not None
                if hi_i > floor:
                    trials[i] = [max(floor, hi_i / 4.0)]
            elif hi_i is None:  # no unstable scale yet: above the highest stable one
                if li < ceil:
                    trials[i] = [min(ceil, li * 4.0)]
            elif hi_i / li - 1 > tols[i]:
                trials[i] = [math.sqrt(li * hi_i)]
    return [
        {
            "margin": 0.0 if lo[i] is None else lo[i],
            "unstable": math.inf if hi[i] is None else hi[i],
            "evaluations": evals[i],
            "at_lower_edge": {"scale": lowest[i][0], **_status(lowest[i][1])},
        }
        for i in range(count)
    ]


def _status(r: Any) -> dict[str, Any]:
    """How one trajectory ended (for the report's explanations)."""
    d = {"status": r.status, "violation_time": r.violation_time, "saturated_samples": r.saturated_samples}
    if "max_rotor_speed_deviation" in r.extra:
        d["max_rotor_speed_deviation"] = r.extra["max_rotor_speed_deviation"]
    return d


@dataclass(frozen=True)
class Searches:
    """Margin searches to fly on MuJoCo side by side with others (:func:`run_searches`): search
    ``i`` at scale ``s`` flies ``jobs_at(i, s)`` for ``steps[i]`` plant steps, starting on
    ``brackets[i]``, to the tolerance ``rel_tol[i]`` (:func:`parallel_margins`)."""

    jobs_at: Callable[[int, float], Job]
    brackets: list[tuple[float, float]]
    steps: list[int]
    rel_tol: list[float]


def run_searches(groups: Sequence[Searches], log: Callable[[str], None] | None = None) -> list[list[dict[str, Any]]]:
    """Every search of every group in one :func:`parallel_margins` (each round flies the trial
    scales of all the unresolved searches in one MuJoCo batch: a batch's per-period Python
    work is shared by its copies, so one large batch costs far less than several small ones);
    the results per group, in order."""
    index = [(g, i) for g, grp in enumerate(groups) for i in range(len(grp.brackets))]
    found = parallel_margins(
        lambda k, s: groups[index[k][0]].jobs_at(index[k][1], s),
        len(index),
        [n for grp in groups for n in grp.steps],
        [b for grp in groups for b in grp.brackets],
        [t for grp in groups for t in grp.rel_tol],
        log,
    )
    out: list[list[dict[str, Any]]] = [[] for _ in groups]
    for (g, _), f in zip(index, found):
        out[g].append(f)
    return out


def _keys(members: Sequence[FamilyMember]) -> list[tuple[str, int, str]]:
    return [(c, k, sc) for c in COMPENSATIONS for k in range(len(members)) for sc in SCALINGS]


def mujoco_searches(
    vehicle: Vehicle,
    members: Sequence[FamilyMember],
    gains: Gains,
    steps: int,
    rel_tol: float,
    rel_tol_ki: float,
    seeds: dict[str, list[dict[str, Any]]] | None = None,
) -> Searches:
    """The MuJoCo plant's family searches (all gains to ``rel_tol``, Ki alone to ``rel_tol_ki``),
    started on brackets around the N-E plant's rows ``seeds`` of the same helix when given
    (:func:`seeded_bracket`); :func:`mujoco_rows` reads their results."""
    loops = {c: _loop(vehicle, "mujoco", c) for c in COMPENSATIONS}
    starts = [start_state(vehicle, m.helix) for m in members]
    keys = _keys(members)
    names = dict(zip(SCALINGS, ("margin", "margin_ki")))

    def seed(c: str, k: int, sc: str) -> float | None:
        if not seeds:
            return None
        row = next((r for r in seeds[c] if (r["tilt"], r["yaw"]) == (members[k].tilt, members[k].yaw)), None)
        return None if row is None else row[names[sc]]

    def jobs_at(i: int, s: float) -> Job:
        c, k, sc = keys[i]
        return Job(loops[c], starts[k], members[k].helix, _scale(gains, sc, s))

    return Searches(
        jobs_at,
        [seeded_bracket(seed(*key)) for key in keys],
        [steps] * len(keys),
        [rel_tol if sc == "attitude" else rel_tol_ki for *_, sc in keys],
    )


def mujoco_rows(members: Sequence[FamilyMember], found: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """``[comp]`` -> one row per member from the results of :func:`mujoco_searches`, with how
    the nominal-gain run ended (``nominal``) when the search flew it."""
    out: dict[str, list[dict[str, Any]]] = {c: [] for c in COMPENSATIONS}
    by_key = dict(zip(_keys(members), found))
    for c in COMPENSATIONS:
        for k, m in enumerate(members):
            out[c].append(
                {
                    "tilt": m.tilt,
                    "rate": m.rate,
                    "yaw": m.yaw,
                    "w_singular_min": m.w_singular_min,
                    "margin": by_key[(c, k, "attitude")]["margin"],
                    "margin_ki": by_key[(c, k, "ki")]["margin"],
                    "lowest_run": by_key[(c, k, "attitude")]["at_lower_edge"],
                }
            )
            if out[c][-1]["lowest_run"]["scale"] == 1.0:
                out[c][-1]["nominal"] = out[c][-1]["lowest_run"]
    return out


def margins_mujoco(
    vehicle: Vehicle,
    members: Sequence[FamilyMember],
    gains: Gains,
    steps: int,
    rel_tol: float,
    log: Callable[[str], None] | None = None,
    seeds: dict[str, list[dict[str, Any]]] | None = None,
    rel_tol_ki: float | None = None,
) -> dict[str, list[dict[str, Any]]]:
    """``[comp]`` -> one row per member: the MuJoCo plant's margins, every search at once
    (:func:`mujoco_searches`, :func:`run_searches`, :func:`mujoco_rows`; Ki alone to
    ``rel_tol_ki``, default ``rel_tol``)."""
    searches = mujoco_searches(
        vehicle, members, gains, steps, rel_tol, rel_tol if rel_tol_ki is None else rel_tol_ki, seeds
    )
    (found,) = run_searches([searches], log)
    return mujoco_rows(members, found)


def mujoco_tolerances(quick: bool) -> tuple[float, float]:
    """MuJoCo's final bracket widths (all gains, Ki alone)."""
    return (MUJOCO_REL_TOL_QUICK, MUJOCO_REL_TOL_QUICK) if quick else (MUJOCO_REL_TOL, MUJOCO_REL_TOL_KI)


def family_steps(quick: bool) -> int:
    """Plant steps of each run of the family."""
    return int(round((FAMILY_DURATION_QUICK if quick else FAMILY_DURATION) / CONTROL_SCENARIO["dt"]))


def ne_tolerance(quick: bool) -> float:
    """The N-E plant's final bracket width in the family."""
    return 2e-3 if quick else 1e-3


def settings(quick: bool) -> dict[str, Any]:
    """The family's settings as results.json records them."""
    all_gains, ki = mujoco_tolerances(quick)
    return {
        "tilts": list(tilts(quick)),
        "tilts_mujoco": list(tilts(quick, "mujoco")),
        "yaws": list(YAWS_QUICK if quick else YAWS),
        "max_tilt": FAMILY_MAX_TILT,
        "duration": FAMILY_DURATION_QUICK if quick else FAMILY_DURATION,
        "mujoco_bracket": list(MUJOCO_BRACKET),
        "mujoco_seed_span": SEED_SPAN,
        "rel_tol": {"ne": ne_tolerance(quick), "mujoco": all_gains, "mujoco_ki": ki},
    }


def margin_vs_tilt(
    vehicle: Vehicle,
    gains: Gains,
    plants: Sequence[str],
    *,
    quick: bool,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """``results["control"]["margin_vs_tilt"]``: ``[plant][comp]`` -> rows ``{tilt, rate, yaw,
    margin, margin_ki}`` (issue 11's keys) and ``nominal`` (how the nominal-gain run ended:
    status, violation time, saturated samples, on MuJoCo the worst rotor-speed deviation), plus
    ``wall_time_s[plant]``. (:func:`.closed_loop.run_experiments` flies the same searches, the
    MuJoCo ones in one batch with its other MuJoCo searches.)"""
    say = log or (lambda _s: None)
    steps = family_steps(quick)
    out: dict[str, Any] = {}
    wall: dict[str, float] = {}
    for plant in plants:
        tic = time.perf_counter()
        members = family(vehicle, quick, plant)
        if plant == "ne":
            out[plant] = margins_ne(vehicle, members, gains, steps, rel_tol=ne_tolerance(quick))
        else:
            all_gains, ki = mujoco_tolerances(quick)
            out[plant] = margins_mujoco(
                vehicle, members, gains, steps, rel_tol=all_gains, rel_tol_ki=ki, log=log, seeds=out.get("ne")
            )
        wall[plant] = time.perf_counter() - tic
        say(f"[{plant}] margin vs tilt ({len(members)} helices) in {wall[plant]:.1f} s")
    out["wall_time_s"] = wall
    return out


# ------------------------------------------------------------------ continuous-time limit

#: Held attitudes (phi, theta, psi) of the attitude-loop-alone study, rad: level and two tilts.
HOLDS = ((0.0, 0.0, 0.0), (0.3, -0.3, 0.5), (0.55, -0.55, 0.5))
HOLDS_QUICK = ((0.0, 0.0, 0.0), (0.55, -0.55, 0.5))
#: (plant step s, steps per control period): the scenario's, then period = step = 0.2 ms.
PERIODS = ((1e-3, 2), (2e-4, 1))
PERIODS_QUICK = ((2e-4, 1),)
#: Run length of the study, s (full, quick): the slowest growth near the limit needs it.
HOLD_DURATION = 20.0
HOLD_DURATION_QUICK = 10.0
#: The searches' final bracket width (full, quick): the claims test 5 % from kp kd.
HOLD_REL_TOL = {False: 2e-3, True: 1e-2}


def continuous_limit(
    vehicle: Vehicle, gains: Gains, *, quick: bool, log: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """The attitude loop alone (``attitude_hold``: position loop off, the attitude reference
    held, level or tilted) on the N-E plant, from the held attitude plus the scenario's offset:
    the Ki-alone margin of E-L and r-E-L as the control period goes to the integration step and
    the step is small.

    With r-E-L the inversion is exact, so in the continuous-time limit each axis is
    ``eta_ddot = kp e + ki int(e) + kd e_dot``, characteristic polynomial
    ``s^3 + kd s^2 + kp s + ki``, stable iff ``ki < kp kd`` (Routh-Hurwitz): the Ki scale limit
    is ``kp kd / ki`` (9 for triple-pole gains) at every attitude. E-L's inversion is off by
    ``W^T`` (module docs), so its limit moves with the tilt.

    Returns ``{"routh_ki_scale", "routh_ki_scale_per_axis", "duration", "rows": [{compensation,
    hold, tilt, dt, control_every, period, margin_ki}]}``."""
    say = log or (lambda _s: None)
    a = gains.attitude
    per_axis = (a.kp * a.kd / a.ki).tolist()
    duration = HOLD_DURATION_QUICK if quick else HOLD_DURATION
    rows = []
    tic = time.perf_counter()
    for dt, every in PERIODS_QUICK if quick else PERIODS:
        for hold in HOLDS_QUICK if quick else HOLDS:
            q0 = np.zeros(12)
            q0[3:6] = np.add(hold, CONTROL_SCENARIO["attitude_offset"])
            tilt = math.acos(math.cos(hold[0]) * math.cos(hold[1]))
            for c in ("el", "rel"):
                loop = ClosedLoop(
                    vehicle,
                    compensation=c,
                    dt=dt,
                    control_every=every,
                    scheme=CONTROL_SCENARIO["scheme"],
                    attitude_hold=hold,
                    max_tilt=FAMILY_MAX_TILT,
                    transient=CONTROL_SCENARIO["transient"],
                )
                m = loop.margin(q0, Hover(), gains, scaling="ki", duration=duration, rel_tol=HOLD_REL_TOL[quick])
                rows.append(
                    {
                        "compensation": c,
                        "hold": list(hold),
                        "tilt": tilt,
                        "dt": dt,
                        "control_every": every,
                        "period": dt * every,
                        "margin_ki": m.margin,
                    }
                )
    say(f"[ne] attitude loop alone, continuous-time limit: {len(rows)} searches in {time.perf_counter() - tic:.1f} s")
    return {
        "routh_ki_scale": min(per_axis),
        "routh_ki_scale_per_axis": per_axis,
        "duration": duration,
        "rows": rows,
    }
