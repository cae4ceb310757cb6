"""``fastrotor reproduce``: every numerical claim of the paper's sections 4.1-4.2 from scratch.

What it computes (DESIGN.md section 5; all with this project's own numbers):

- **Model against model** (the paper's Tables 1-2): the paper scenario, ``ode3`` at 10 ms and
  1 ms, RMSE of E-L and r-E-L against N-E per block ``p, eta, pdot, etadot``.
- **Step-size study** (beyond the paper): dt in {20, 10, 5, 2, 1, 0.5} ms for every scheme
  ``ode1``..``ode5``, with the measured log-log slope of the r-E-L-vs-N-E error (the scheme's
  order: an integration error) and the flat E-L-vs-N-E error (a model error).
- **Against an independent multibody engine** (the paper's Tables 3-4): MuJoCo
  (:mod:`fastrotor.mujoco`) on the same scenario. MuJoCo holds ``ctrl`` over each of its steps, so
  it runs ``substeps`` RK4 steps per sample with the paper's inputs sampled at every MuJoCo
  step (a zero-order hold ``substeps`` times finer than the sample step); our models integrate
  the sinusoid itself (evaluated at every stage). A second variant holds the *same* array on both
  sides (zero-order hold at the sample step), so what remains there is integration error alone.
- **Rotor-acceleration reaction** ``-Jr sum s_i u_dot_i e3``: on the paper scenario it is
  identically zero (rotors 1 and 2 spin in opposite senses and carry the same ``0.1 sin t``), so a
  dedicated scenario with ``sum s_i u_dot_i != 0`` shows its effect against MuJoCo, with the switch
  off and on.

Outputs in ``--out DIR``: ``report.md`` (tables in the paper's layout with the paper's published
numbers beside ours, and each claim with PASS/FAIL), ``results.json`` (every number),
``*.csv`` tables and ``*.png`` figures.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import __version__
from .metrics import BLOCKS, block_rmse
from .paper import DURATION, PUBLISHED, dt_key, run_models, scenario_input
from .simulator import MODELS, ORDERS, SCHEMES, Sinusoid
from .vehicle import PRESETS, Vehicle

STEP_STUDY_DTS = (0.02, 0.01, 0.005, 0.002, 0.001, 0.0005)
QUICK_STEP_STUDY_DTS = (0.02, 0.01, 0.005, 0.002)
QUICK_DURATION = 10.0
#: A step-study point is round-off, not truncation error, when its error is below this multiple
#: of the smallest error any scheme reaches for that block (ode5 at the smallest step, itself at
#: round-off); such points are left out of the slope fit.
ROUNDOFF_FLOOR = 10.0
#: Number of (smallest) steps the slope is fitted over.
SLOPE_POINTS = 3
#: The rotor-acceleration scenario: rotors 1 and 3 (same spin) pump +-5 rad/s at 2 rad/s.
ROTOR_ACCELERATION_INPUT = dict(offset=[476.0, 476.0, 476.0, 476.05], amplitude=[5.0, 0.0, 5.0, 0.0], omega=2.0)
ROTOR_ACCELERATION_DURATION = 10.0

BLOCK_LABELS = {
    "p": "RMSE_p [m]",
    "eta": "RMSE_eta [rad]",
    "pdot": "RMSE_pdot [m/s]",
    "etadot": "RMSE_etadot [rad/s]",
}
MODEL_LABELS = {"ne": "N-E", "el": "E-L", "rel": "r-E-L"}


def fmt(x: float) -> str:
    """How every number appears in report.md (and how the tests read it back)."""
    return f"{x:.4e}"


@dataclass
class Claim:
    """One claim of the paper (or of this project) checked against our numbers."""

    text: str
    passed: bool
    detail: str

    def as_dict(self) -> dict[str, Any]:
        return {"claim": self.text, "pass": self.passed, "detail": self.detail}


@dataclass
class Settings:
    vehicle: Vehicle
    duration: float = DURATION
    scheme: str = "ode3"
    sequence: str = "zyx"
    step_dts: tuple[float, ...] = STEP_STUDY_DTS
    substeps: int = 10
    progress: Callable[[str], None] = field(default=lambda _msg: None)


# ----------------------------------------------------------------------------------------------
# model against model


def model_vs_model(s: Settings) -> tuple[dict[str, Any], dict[str, dict[str, np.ndarray]]]:
    """Tables 1-2: ``[dt][model][block]`` RMSE against N-E (N-E itself: 0), plus trajectories."""
    table: dict[str, Any] = {}
    trajectories = {}
    for dt in (0.01, 0.001):
        s.progress(f"model vs model, dt = {dt} s")
        traj = run_models(s.vehicle, dt, scheme=s.scheme, duration=s.duration, sequence=s.sequence)
        trajectories[dt_key(dt)] = traj
        table[dt_key(dt)] = {m: block_rmse(traj[m], traj["ne"]) for m in MODELS}
    return table, trajectories


def scenario_summary(q: np.ndarray, dt: float, sequence: str) -> dict[str, Any]:
    """Where the N-E trajectory ends and how close it comes to the Euler singularity."""
    from .kinematics import singularity_distance

    dist = singularity_distance(q[:, 3:6], sequence)
    i = int(np.argmin(dist))
    return {
        "final_q": q[-1].tolist(),
        "min_singularity_distance": float(dist[i]),
        "min_singularity_time": i * dt,
        "max_abs_eta": np.max(np.abs(q[:, 3:6]), axis=0).tolist(),
    }


def fit_slope(dts: list[float], errs: list[float], floor: float) -> float | None:
    """Least-squares slope of log(err) against log(dt) over the ``SLOPE_POINTS`` smallest steps
    whose error is above ``floor`` (the asymptotic regime, clear of round-off)."""
    pts = sorted((d, e) for d, e in zip(dts, errs) if e > floor)[:SLOPE_POINTS]
    if len(pts) < 2:
        return None
    x, y = np.log(np.array(pts)).T
    return float(np.polyfit(x, y, 1)[0])


def step_study(s: Settings) -> dict[str, Any]:
    """RMSE against N-E for every scheme and step, and the measured slopes."""
    out: dict[str, Any] = {"dts": list(s.step_dts), "rmse": {}, "slope": {}, "el_spread": {}, "floor": {}}
    for scheme in SCHEMES:
        s.progress(f"step study, {scheme}")
        per_dt = {}
        for dt in s.step_dts:
            traj = run_models(s.vehicle, dt, scheme=scheme, duration=s.duration, sequence=s.sequence)
            per_dt[dt_key(dt)] = {m: block_rmse(traj[m], traj["ne"]) for m in ("el", "rel")}
        out["rmse"][scheme] = per_dt
        out["el_spread"][scheme] = {
            b: _spread([per_dt[dt_key(d)]["el"][b] for d in s.step_dts]) for b in BLOCKS
        }
    for b in BLOCKS:
        smallest = min(out["rmse"][sc][dt_key(d)]["rel"][b] for sc in SCHEMES for d in s.step_dts)
        out["floor"][b] = ROUNDOFF_FLOOR * smallest
    for scheme in SCHEMES:
        errs = {b: [out["rmse"][scheme][dt_key(d)]["rel"][b] for d in s.step_dts] for b in BLOCKS}
        out["slope"][scheme] = {b: fit_slope(list(s.step_dts), errs[b], out["floor"][b]) for b in BLOCKS}
    return out


def _spread(values: list[float]) -> float:
    """(max - min) / min: how much a value moves across the steps."""
    return float((max(values) - min(values)) / min(values))


# ----------------------------------------------------------------------------------------------
# against MuJoCo


def _mujoco():
    try:
        from . import mujoco as mj
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise RuntimeError(
            "the multibody comparison needs MuJoCo: pip install 'fastrotor[mujoco]'"
        ) from exc
    return mj


def mujoco_reference(vehicle: Vehicle, dt: float, duration: float, u: Sinusoid, substeps: int, sequence: str):
    """MuJoCo on the fine grid ``h = dt / substeps`` with ``u`` sampled at every MuJoCo step,
    returned at the sample times ``k dt``."""
    mj = _mujoco()
    h = dt / substeps
    n_fine = int(round(duration / h))
    plant = mj.MujocoPlant(vehicle, dt=h, sequence=sequence)
    res = plant.rollout(np.zeros(12), u(np.arange(n_fine) * h))
    return res.q[::substeps], res.max_rotor_speed_deviation


def multibody(s: Settings) -> dict[str, Any]:
    """Tables 3-4 and the held-input variant."""
    mj = _mujoco()
    u = scenario_input()
    out: dict[str, Any] = {"tables": {}, "held": {}, "rotor_speed_deviation": {}, "held_rotor_speed_deviation": {}}
    for dt in (0.01, 0.001):
        s.progress(f"MuJoCo, dt = {dt} s (x{s.substeps} substeps)")
        ref, dev = mujoco_reference(s.vehicle, dt, s.duration, u, s.substeps, s.sequence)
        ours = run_models(s.vehicle, dt, scheme=s.scheme, duration=s.duration, sequence=s.sequence)
        out["tables"][dt_key(dt)] = {m: block_rmse(ours[m], ref) for m in MODELS}
        out["rotor_speed_deviation"][dt_key(dt)] = dev

        s.progress(f"MuJoCo, dt = {dt} s, same held inputs on both sides")
        steps = int(round(s.duration / dt))
        held = u(np.arange(steps) * dt)
        plant = mj.MujocoPlant(s.vehicle, dt=dt, sequence=s.sequence)
        res = plant.rollout(np.zeros(12), held)
        ours_held = run_models(s.vehicle, dt, scheme=s.scheme, duration=s.duration, sequence=s.sequence, u=held)
        out["held"][dt_key(dt)] = {m: block_rmse(ours_held[m], res.q) for m in MODELS}
        out["held_rotor_speed_deviation"][dt_key(dt)] = res.max_rotor_speed_deviation
    return out


def rotor_acceleration(s: Settings) -> dict[str, Any]:
    """N-E and r-E-L against MuJoCo with the rotor-acceleration reaction off and on."""
    u = Sinusoid(**ROTOR_ACCELERATION_INPUT)
    dt = 0.001
    duration = ROTOR_ACCELERATION_DURATION
    s.progress("rotor-acceleration reaction against MuJoCo")
    ref, dev = mujoco_reference(s.vehicle, dt, duration, u, s.substeps, s.sequence)
    out: dict[str, Any] = {
        "input": {k: (list(v) if isinstance(v, list) else v) for k, v in ROTOR_ACCELERATION_INPUT.items()},
        "dt": dt,
        "duration": duration,
        "rotor_speed_deviation": dev,
        "rmse": {},
    }
    for switch in (False, True):
        traj = run_models(
            s.vehicle, dt, scheme=s.scheme, duration=duration, sequence=s.sequence, rotor_acceleration=switch,
            u=u, models=("ne", "rel"),
        )
        out["rmse"]["on" if switch else "off"] = {m: block_rmse(traj[m], ref) for m in ("ne", "rel")}
    # On the paper scenario the reaction cancels exactly: sum s_i u_dot_i == 0.
    spins = np.array([r.spin for r in s.vehicle.rotors], dtype=float)
    t = np.linspace(0.0, s.duration, 1001)
    out["paper_scenario_max_abs_sum_s_udot"] = float(np.max(np.abs(scenario_input().rate(t) @ spins)))
    return out


# ----------------------------------------------------------------------------------------------
# claims


def claims(results: dict[str, Any]) -> list[Claim]:
    out = []
    mvm = results["model_vs_model"]
    a, b = mvm["0.01"], mvm["0.001"]
    orders10 = {k: math.log10(a["el"][k] / a["rel"][k]) for k in BLOCKS}
    orders1 = {k: math.log10(b["el"][k] / b["rel"][k]) for k in BLOCKS}
    out.append(Claim(
        "Table 1: at 10 ms the r-E-L error against N-E is 3 to 6 orders of magnitude smaller than the E-L error",
        min(orders10.values()) >= 3,
        "orders of magnitude: " + ", ".join(f"{k} {v:.1f}" for k, v in orders10.items()),
    ))
    out.append(Claim(
        "Table 2: at 1 ms the r-E-L error is 6 to 9 orders of magnitude smaller than the E-L error",
        min(orders1.values()) >= 6,
        "orders of magnitude: " + ", ".join(f"{k} {v:.1f}" for k, v in orders1.items()),
    ))
    ratios = {k: a["rel"][k] / b["rel"][k] for k in BLOCKS}
    out.append(Claim(
        "r-E-L vs N-E error shrinks at the scheme's order from 10 ms to 1 ms (ode3: about 1000x; pass: 500-2000x in every block)",
        all(500 <= r <= 2000 for r in ratios.values()),
        "ratio 10 ms / 1 ms: " + ", ".join(f"{k} {v:.0f}" for k, v in ratios.items()),
    ))
    changes = {k: abs(a["el"][k] - b["el"][k]) / b["el"][k] for k in BLOCKS}
    out.append(Claim(
        "E-L vs N-E error does not shrink with the step (a model error; pass: changes < 2%)",
        all(c < 0.02 for c in changes.values()),
        "relative change 10 ms -> 1 ms: " + ", ".join(f"{k} {100 * v:.3f}%" for k, v in changes.items()),
    ))
    ss = results.get("step_study")
    if ss:
        bad = []
        for scheme, slopes in ss["slope"].items():
            for blk, sl in slopes.items():
                # None: fewer than two steps above the round-off floor, i.e. r-E-L and N-E agree to
                # round-off at (nearly) every step: nothing left to fall.
                if sl is not None and sl < ORDERS[scheme] - 0.3:
                    bad.append(f"{scheme}/{blk}: {sl:.2f}")
        detail = "; ".join(
            f"{sc}: " + ", ".join(f"{bl} {v:.2f}" if v is not None else f"{bl} at round-off" for bl, v in sl.items())
            for sc, sl in ss["slope"].items()
        )
        out.append(Claim(
            "Step study: the r-E-L vs N-E error is an integration error, falling at (at least) each scheme's "
            f"order (slope of the {SLOPE_POINTS} smallest steps above the round-off floor >= order - 0.3)",
            not bad,
            detail + (f" (below: {', '.join(bad)})" if bad else ""),
        ))
        spread = max(v for sc, blocks in ss["el_spread"].items() if sc != "ode1" for v in blocks.values())
        out.append(Claim(
            "Step study: the E-L vs N-E error is flat in the step, a model error (ode2..ode5; pass: spread < 5%)",
            spread < 0.05,
            f"largest (max - min) / min over steps and blocks: {100 * spread:.2f}% "
            f"(ode1: {100 * max(ss['el_spread']['ode1'].values()):.1f}%, its own integration error at 20 ms)",
        ))
    mb = results.get("multibody")
    if mb:
        for dt, tab in mb.items():
            diff = {k: abs(tab["ne"][k] - tab["rel"][k]) / tab["ne"][k] for k in BLOCKS}
            # The paper's own Table 3 (10 ms) has N-E and r-E-L up to 1.5x apart; Table 4 (1 ms)
            # has them equal to 4 digits.
            tol, tol_text = (1.0, "within 2x of each other") if dt == "0.01" else (0.01, "differ < 1%")
            out.append(Claim(
                f"Table {3 if dt == '0.01' else 4}: N-E and r-E-L agree with the multibody engine equally well at {float(dt) * 1e3:g} ms (pass: {tol_text})",
                all(d < tol for d in diff.values()),
                "relative difference: " + ", ".join(f"{k} {100 * v:.4f}%" for k, v in diff.items()),
            ))
            worse = {k: tab["el"][k] / max(tab["ne"][k], tab["rel"][k]) for k in BLOCKS}
            out.append(Claim(
                f"Table {3 if dt == '0.01' else 4}: E-L has a much larger error against the multibody engine at {float(dt) * 1e3:g} ms (pass: >= 100x)",
                all(w >= 100 for w in worse.values()),
                "E-L / N-E error: " + ", ".join(f"{k} {v:.3g}x" for k, v in worse.items()),
            ))
        r10, r1 = mb["0.01"], mb["0.001"]
        shrink = {k: r10["ne"][k] / r1["ne"][k] for k in BLOCKS}
        out.append(Claim(
            "Tables 3-4: the N-E / r-E-L error against the multibody engine decreases with the step",
            all(v > 1 for v in shrink.values()),
            "N-E error ratio 10 ms / 1 ms: " + ", ".join(f"{k} {v:.3g}" for k, v in shrink.items()),
        ))
    dev = results.get("rotor_speed_deviation")
    if dev:
        worst = max(dev.values())
        out.append(Claim(
            "MuJoCo rotors track the commanded speed within 1e-4 relative over every run",
            worst <= 1e-4,
            f"worst relative deviation {worst:.2e}",
        ))
    ra = results.get("rotor_acceleration")
    if ra:
        off, on = ra["rmse"]["off"], ra["rmse"]["on"]
        better = {m: on[m]["eta"] < off[m]["eta"] and on[m]["etadot"] < off[m]["etadot"] for m in ("ne", "rel")}
        out.append(Claim(
            "With the rotor-acceleration reaction on, N-E and r-E-L agree with MuJoCo more closely (dedicated scenario)",
            all(better.values()),
            "; ".join(
                f"{MODEL_LABELS[m]} eta {fmt(off[m]['eta'])} -> {fmt(on[m]['eta'])}, etadot {fmt(off[m]['etadot'])} -> {fmt(on[m]['etadot'])}"
                for m in ("ne", "rel")
            ),
        ))
    ctl = results.get("control") or {}
    for key, what in (("margins", "all attitude gains scaled"), ("margins_ki", "attitude Ki alone, as the paper")):
        for plant, margins in ctl.get(key, {}).items():
            if "el" in margins and "rel" in margins:
                out.append(Claim(
                    f"Section 4.3: feedback linearization with r-E-L stays stable at higher gains than with E-L "
                    f"({plant} plant, {what})",
                    margins["rel"] > margins["el"],
                    f"largest stable gain scale: r-E-L {margins['rel']:.4g}, E-L {margins['el']:.4g}",
                ))
    return out


# ----------------------------------------------------------------------------------------------
# report


def _table(ours: dict[str, dict[str, float]], published: dict[str, dict[str, float]] | None, models: tuple[str, ...]) -> list[str]:
    head = "| |" + "".join(f" {MODEL_LABELS[m]} (ours) | {MODEL_LABELS[m]} (paper) |" for m in models)
    lines = [head, "|---|" + "---:|---:|" * len(models)]
    for blk in BLOCKS:
        row = f"| {BLOCK_LABELS[blk]} |"
        for m in models:
            pub = published[m][blk] if published and m in published else None
            row += f" {fmt(ours[m][blk])} | {fmt(pub) if pub is not None else 'n/a'} |"
        lines.append(row)
    return lines


def write_report(out: Path, results: dict[str, Any], figures: list[str]) -> None:
    r = results
    veh = r["vehicle"]
    L: list[str] = []
    L += [
        "# fastrotor reproduction of Martini et al., sections 4.1-4.2",
        "",
        f"fastrotor {r['version']}, preset `{r['preset']}`, scheme `{r['scheme']}`, sequence `{r['sequence']}`, "
        f"scenario duration {r['duration']:g} s{' (--quick)' if r['quick'] else ''}. Machine: {r['machine']}. "
        f"Run time {r['wall_time_s']:.1f} s.",
        "",
        "**The paper publishes no vehicle parameters.** The `paper` preset is a reconstruction (DESIGN.md "
        "section 5): m = {mass} kg, J = diag{jdiag} kg m^2, l = 0.225 m, k = {k} N s^2 (hover at 476 rad/s), "
        "b = {b} N m s^2, Jr = {jr} kg m^2. Absolute RMSE values therefore cannot be compared with the paper's; "
        "what is comparable is their structure: which model agrees with which, by how many orders of magnitude, "
        "and how each error scales with the step. With these parameters the paper's inputs (a constant "
        "roll and pitch torque imbalance of about 2.8e-4 N m) make the vehicle tumble over the 60 s "
        "(roll reaches about -17 rad), so E-L's error here is far larger in absolute terms than the paper's "
        "1.853 m; the paper's vehicle must have had much larger inertia or smaller arm. The N-E trajectory comes "
        "within {dmin:.3f} rad of the pitch singularity (at t = {tmin:.2f} s) without reaching it; near its "
        "closest approach the Euler-angle rates, and their errors, peak.".format(
            dmin=r["scenario"]["min_singularity_distance"], tmin=r["scenario"]["min_singularity_time"],
            mass=veh["mass"], jdiag=tuple(float(x) for x in np.diag(np.array(veh["inertia"]))), k=veh["k_thrust"], b=veh["k_drag"],
            jr=veh["rotor_inertia"],
        ),
        "",
        "## Claims",
        "",
        "| claim | result | our numbers |",
        "|---|---|---|",
    ]
    for c in r["claims"]:
        L.append(f"| {c['claim']} | **{'PASS' if c['pass'] else 'FAIL'}** | {c['detail']} |")
    for dt, num in (("0.01", 1), ("0.001", 2)):
        L += [
            "",
            f"## Table {num}: RMSE against N-E, {float(dt) * 1e3:g} ms ({r['scheme']})",
            "",
            *_table(r["model_vs_model"][dt], PUBLISHED["model_vs_model"][dt], ("el", "rel")),
        ]
    ss = r.get("step_study")
    if ss:
        L += [
            "",
            "## Step-size study: r-E-L and E-L against N-E, every scheme",
            "",
            f"Measured log-log slope of the r-E-L vs N-E RMSE over the {SLOPE_POINTS} smallest steps whose "
            f"error is above the round-off floor ({ROUNDOFF_FLOOR:g}x the smallest error any scheme reaches, "
            "i.e. ode5 at the smallest step); the nominal order is the scheme's. A slope above the order "
            "means the higher-order error terms still dominate at these steps (Dormand-Prince's fifth-order "
            "error constants are small by design).",
            "",
            "| scheme | order | " + " | ".join(f"slope {b}" for b in BLOCKS) + " | E-L spread over steps |",
            "|---|---:|" + "---:|" * len(BLOCKS) + "---:|",
        ]
        for scheme in SCHEMES:
            sl = ss["slope"][scheme]
            spread = max(ss["el_spread"][scheme].values())
            L.append(
                f"| {scheme} | {ORDERS[scheme]} | "
                + " | ".join("round-off" if sl[b] is None else f"{sl[b]:.2f}" for b in BLOCKS)
                + f" | {100 * spread:.2f}% |"
            )
        L += ["", "RMSE_eta [rad] of r-E-L / E-L against N-E:", "",
              "| scheme | " + " | ".join(f"{d * 1e3:g} ms" for d in ss["dts"]) + " |",
              "|---|" + "---:|" * len(ss["dts"])]
        for scheme in SCHEMES:
            cells = [f"{fmt(ss['rmse'][scheme][dt_key(d)]['rel']['eta'])} / {fmt(ss['rmse'][scheme][dt_key(d)]['el']['eta'])}" for d in ss["dts"]]
            L.append(f"| {scheme} | " + " | ".join(cells) + " |")
    mb = r.get("multibody")
    if mb:
        L += [
            "",
            "## Tables 3-4: RMSE against the multibody engine (MuJoCo)",
            "",
            f"MuJoCo model: a frame body on a free joint and one body per rotor on a hinge (rotor inertia Jr about "
            f"its axis); thrust and drag are applied to the rotor bodies, each rotor is driven to its commanded "
            f"speed by a motor with feed-forward and a servo, so the yaw reaction, the gyroscopic torque and the "
            f"rotor-acceleration reaction come out of MuJoCo's multibody dynamics. MuJoCo integrates with RK4 at "
            f"{r['substeps']} steps per sample, with the paper's inputs sampled at every MuJoCo step "
            f"(zero-order hold {r['substeps']}x finer than the sample step); our models integrate the sinusoid "
            f"itself with {r['scheme']} at the sample step. The error that remains is dominated by MuJoCo's "
            "input hold, common to N-E and r-E-L: both agree with MuJoCo equally well, and E-L does not.",
        ]
        for dt, num in (("0.01", 3), ("0.001", 4)):
            L += ["", f"### Table {num}: {float(dt) * 1e3:g} ms", "",
                  *_table(mb[dt], PUBLISHED["multibody"][dt], MODELS)]
        held = r["multibody_held"]
        L += [
            "",
            "### The same held inputs on both sides",
            "",
            "Both MuJoCo and our models hold the inputs sampled at the step starts, so the inputs match exactly "
            "and what remains is integration error alone (MuJoCo's RK4 against our "
            f"{r['scheme']} in each model's own coordinates): N-E and r-E-L then both converge to MuJoCo at the "
            "scheme's order, to different (tiny) constants, while E-L stays at its model error.",
        ]
        for dt in ("0.01", "0.001"):
            L += ["", f"{float(dt) * 1e3:g} ms:", "", *_table(held[dt], None, MODELS)]
        L += ["", "Worst relative rotor-speed deviation from the command: "
              + ", ".join(f"{_run_label(k)}: {v:.2e}" for k, v in r["rotor_speed_deviation"].items()) + "."]
    ra = r.get("rotor_acceleration")
    if ra:
        L += [
            "",
            "## Rotor-acceleration reaction torque",
            "",
            "On the paper scenario `sum s_i u_dot_i` is identically zero (max |.| over the run: "
            f"{ra['paper_scenario_max_abs_sum_s_udot']:.1e} rad/s^2): rotors 1 and 2 carry the same `0.1 sin t` "
            "with opposite spins, so the reaction torque cancels and the switch changes nothing there. A "
            f"dedicated scenario, u = {ra['input']['offset']} + {ra['input']['amplitude']} sin({ra['input']['omega']} t) rad/s "
            f"for {ra['duration']:g} s at {ra['dt'] * 1e3:g} ms, pumps rotors 1 and 3 (same spin):",
            "",
            "| model | switch | " + " | ".join(BLOCK_LABELS[b] for b in BLOCKS) + " |",
            "|---|---|" + "---:|" * len(BLOCKS),
        ]
        for m in ("ne", "rel"):
            for sw in ("off", "on"):
                L.append(f"| {MODEL_LABELS[m]} | {sw} | " + " | ".join(fmt(ra["rmse"][sw][m][b]) for b in BLOCKS) + " |")
    ctl = r.get("control")
    if ctl:
        L += ["", "## Section 4.3: feedback linearization", ""]
        for key, what in (("margins", "all attitude gains scaled together"), ("margins_ki", "attitude Ki alone")):
            if key not in ctl:
                continue
            comps = sorted({c for p in ctl[key].values() for c in p})
            L += ["", f"Largest stable gain scale, {what} (see `fastrotor control`):", "",
                  "| plant | " + " | ".join(comps) + " |", "|---|" + "---:|" * len(comps)]
            for plant, mg in ctl[key].items():
                L.append(f"| {plant} | " + " | ".join(f"{mg[c]:.4g}" if c in mg else "n/a" for c in comps) + " |")
        if "tracking_rmse" in ctl:
            comps = sorted({c for p in ctl["tracking_rmse"].values() for c in p})
            L += ["", "Helix position RMSE after the 5 s transient at the nominal gains [m]:", "",
                  "| plant | " + " | ".join(comps) + " |", "|---|" + "---:|" * len(comps)]
            for plant, mg in ctl["tracking_rmse"].items():
                L.append(f"| {plant} | " + " | ".join(fmt(mg[c]) if c in mg else "n/a" for c in comps) + " |")
        if ctl.get("note"):
            L += ["", ctl["note"]]
    if figures:
        L += ["", "## Figures", ""]
        L += [f"![{f}]({f})" for f in figures]
    (out / "report.md").write_text("\n".join(L) + "\n")


def _run_label(key: str) -> str:
    return key.replace("_", " ") if not key[0].isdigit() else f"{float(key) * 1e3:g} ms"


def write_csv(out: Path, results: dict[str, Any]) -> None:
    with open(out / "model_vs_model.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["dt_s", "model", "block", "rmse_vs_ne", "paper"])
        for dt, tab in results["model_vs_model"].items():
            for m, blocks in tab.items():
                for b, v in blocks.items():
                    pub = PUBLISHED["model_vs_model"][dt].get(m, {}).get(b, "")
                    w.writerow([dt, m, b, repr(v), pub])
    if "multibody" in results:
        with open(out / "multibody.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["dt_s", "inputs", "model", "block", "rmse_vs_mujoco", "paper"])
            for variant, key in (("substeps", "multibody"), ("held", "multibody_held")):
                for dt, tab in results[key].items():
                    for m, blocks in tab.items():
                        for b, v in blocks.items():
                            pub = PUBLISHED["multibody"][dt][m][b] if variant == "substeps" else ""
                            w.writerow([dt, variant, m, b, repr(v), pub])
    if "step_study" in results:
        ss = results["step_study"]
        with open(out / "step_study.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["scheme", "dt_s", "model", "block", "rmse_vs_ne"])
            for scheme, per_dt in ss["rmse"].items():
                for dt, tab in per_dt.items():
                    for m, blocks in tab.items():
                        for b, v in blocks.items():
                            w.writerow([scheme, dt, m, b, repr(v)])


# ----------------------------------------------------------------------------------------------
# figures


def make_figures(out: Path, results: dict[str, Any], trajectories: dict[str, dict[str, np.ndarray]], dt: float) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    traj = trajectories[dt_key(dt)]
    t = np.arange(traj["ne"].shape[0]) * dt

    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for m, style in (("ne", "-"), ("el", "--"), ("rel", ":")):
        q = traj[m]
        ax.plot(q[:, 0], q[:, 1], q[:, 2], style, label=MODEL_LABELS[m])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("3D trajectory (paper scenario)")
    ax.legend()
    ax2 = fig.add_subplot(1, 2, 2)
    for i, lab in enumerate(("eta1 (roll) ", "eta2 (pitch)", "eta3 (yaw)")):
        ax2.plot(t, traj["ne"][:, 3 + i], label=f"{lab} N-E")
        ax2.plot(t, traj["el"][:, 3 + i], "--", label=f"{lab} E-L")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("Euler angles [rad]")
    ax2.set_title(f"Attitude, {dt * 1e3:g} ms, r-E-L overlaps N-E")
    ax2.legend(fontsize=7)
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig1_trajectory_attitude.png", dpi=110)
    plt.close(fig)
    names.append("fig1_trajectory_attitude.png")

    ss = results.get("step_study")
    if ss:
        fig, axes = plt.subplots(2, 2, figsize=(11, 8))
        dts = np.array(ss["dts"])
        for ax, blk in zip(axes.ravel(), BLOCKS):
            for scheme in SCHEMES:
                rel = [ss["rmse"][scheme][dt_key(d)]["rel"][blk] for d in dts]
                el = [ss["rmse"][scheme][dt_key(d)]["el"][blk] for d in dts]
                line, = ax.loglog(dts * 1e3, rel, "o-", label=f"r-E-L {scheme}")
                ax.loglog(dts * 1e3, el, "x--", color=line.get_color(), alpha=0.6, label=f"E-L {scheme}")
            ax.set_xlabel("step [ms]")
            ax.set_ylabel(BLOCK_LABELS[blk])
            ax.set_title(f"{blk}: error against N-E")
            ax.grid(True, which="both", alpha=0.3)
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8)
        fig.suptitle("Step-size study: r-E-L (solid) falls at each scheme's order, E-L (dashed) is flat")
        fig.tight_layout(rect=(0, 0.07, 1, 1))
        fig.savefig(out / "error_vs_step.png", dpi=110)
        plt.close(fig)
        names.append("error_vs_step.png")

    fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
    for ax, (blk, sl) in zip(axes.ravel(), BLOCKS.items()):
        for m in ("el", "rel"):
            err = np.linalg.norm(traj[m][:, sl] - traj["ne"][:, sl], axis=1)
            ax.semilogy(t[1:], err[1:], label=f"{MODEL_LABELS[m]} - N-E")
        unit = BLOCK_LABELS[blk].split("[")[1].rstrip("]")
        ax.set_ylabel(f"|error| {blk} [{unit}]")
        ax.set_title(f"{blk}, {dt * 1e3:g} ms")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / "error_over_time.png", dpi=110)
    plt.close(fig)
    names.append("error_over_time.png")
    return names


# ----------------------------------------------------------------------------------------------
# the command


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:  # pragma: no cover
        pass
    import os

    return f"{cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def run(out: Path, preset: str = "paper", quick: bool = False, progress: bool = True, control: bool = True) -> dict[str, Any]:
    """Run everything and write the outputs into ``out``; returns the results dict."""
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    vehicle = Vehicle.preset(preset)
    s = Settings(
        vehicle=vehicle,
        duration=QUICK_DURATION if quick else DURATION,
        step_dts=QUICK_STEP_STUDY_DTS if quick else STEP_STUDY_DTS,
    )
    tasks = ["model_vs_model", "step_study", "multibody", "rotor_acceleration"] + (["control"] if control else [])
    bar = tqdm(total=len(tasks), desc="fastrotor reproduce", disable=not progress, unit="part")
    s.progress = lambda msg: bar.set_postfix_str(msg, refresh=True)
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
        "steps": {"model_vs_model": [0.01, 0.001], "multibody": [0.01, 0.001], "step_study": list(s.step_dts)},
        "machine": machine(),
        "published": PUBLISHED,
    }
    results["model_vs_model"], trajectories = model_vs_model(s)
    results["scenario"] = scenario_summary(trajectories["0.001"]["ne"], 0.001, s.sequence)
    bar.update()
    results["step_study"] = step_study(s)
    bar.update()
    mb = multibody(s)
    results["multibody"] = mb["tables"]
    results["multibody_held"] = mb["held"]
    results["rotor_speed_deviation"] = {**mb["rotor_speed_deviation"]}
    results["held_rotor_speed_deviation"] = mb["held_rotor_speed_deviation"]
    bar.update()
    results["rotor_acceleration"] = rotor_acceleration(s)
    results["rotor_speed_deviation"]["rotor_acceleration"] = results["rotor_acceleration"]["rotor_speed_deviation"]
    bar.update()
    if control:
        try:
            from . import control as ctl
        except ImportError:
            ctl = None
        if ctl is not None and hasattr(ctl, "run_experiments"):
            s.progress("closed-loop control experiments")
            results["control"] = ctl.run_experiments(out, quick=quick, progress=False)
        bar.update()
    bar.close()
    results["wall_time_s"] = time.perf_counter() - t0
    results["claims"] = [c.as_dict() for c in claims(results)]
    figures = make_figures(out, results, trajectories, 0.01)
    if "control" in results:
        figures += [f for f in results["control"].get("figures", [])]
    results["figures"] = figures
    (out / "results.json").write_text(json.dumps(results, indent=2, default=float))
    write_csv(out, results)
    write_report(out, results, figures)
    return results


def add_subparser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser("reproduce", help="regenerate the paper's tables and figures into a report")
    p.add_argument("--out", default="out", help="output directory (default ./out)")
    p.add_argument("--preset", default="paper", choices=PRESETS)
    p.add_argument("--quick", action="store_true", help=f"{QUICK_DURATION:g} s scenario and fewer steps (for CI)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    out = Path(args.out)
    results = run(out, preset=args.preset, quick=args.quick, progress=not args.no_progress)
    n_pass = sum(c["pass"] for c in results["claims"])
    print(f"wrote {out / 'report.md'} and {out / 'results.json'}: {n_pass}/{len(results['claims'])} claims PASS "
          f"({results['wall_time_s']:.1f} s)")
    for c in results["claims"]:
        print(f"  {'PASS' if c['pass'] else 'FAIL'}  {c['claim']}")
    return 0
