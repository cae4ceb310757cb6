"""The experiments' outputs: ``report.md``, ``results.json``, the CSV tables and the text tables
the CLI prints.

Every sentence of prose here is built from the results it describes (a number, a comparison
of numbers, or a definition of what was run); nothing here computes an experiment.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

from ..control import COMPENSATIONS
from ..metrics import BLOCKS
from ..simulator import MODELS, ORDERS, SCHEMES
from .claims import SLOPE_SLACK
from .labels import BLOCK_LABELS, MODEL_LABELS, fmt, ms
from .open_loop import ROUNDOFF_FLOOR, SLOPE_POINTS
from .scenario import PUBLISHED, dt_key

# ------------------------------------------------------------------------------ small pieces


def machine() -> str:
    """The CPU, core count, OS and Python of this run, in one line."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:  # pragma: no cover - not Linux
        pass
    return (
        f"{cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}"
    )


def _ratio_text(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3f}"


def _vector_text(values: Any, spec: str = ".3g") -> str:
    return "(" + ", ".join(f"{float(v):{spec}}" for v in values) + ")"


def _run_label(key: str) -> str:
    return key.replace("_", " ") if not key[0].isdigit() else f"{ms(float(key))} ms"


def rmse_table(
    ours: dict[str, dict[str, float]], published: dict[str, dict[str, float]] | None, models: tuple[str, ...]
) -> list[str]:
    """A markdown table, one row per block: ours and the paper's value for each model."""
    head = "| |" + "".join(f" {MODEL_LABELS[m]} (ours) | {MODEL_LABELS[m]} (paper) |" for m in models)
    lines = [head, "|---|" + "---:|---:|" * len(models)]
    for blk in BLOCKS:
        row = f"| {BLOCK_LABELS[blk]} |"
        for m in models:
            pub = published[m][blk] if published and m in published else None
            row += f" {fmt(ours[m][blk])} | {fmt(pub) if pub is not None else 'n/a'} |"
        lines.append(row)
    return lines


# ---------------------------------------------------------------------------- text tables


def simulate_table(results: dict[str, dict[str, float]], title: str) -> str:
    """The table ``fastrotor simulate`` prints: E-L and r-E-L RMSE against N-E per block."""
    lines = [title, f"{'':22s}{'E-L':>14s}{'r-E-L':>14s}"]
    for b in BLOCKS:
        lines.append(f"{BLOCK_LABELS[b]:22s}{results['el'][b]:14.4e}{results['rel'][b]:14.4e}")
    return "\n".join(lines)


def control_table(r: dict[str, Any]) -> str:
    """The margins and tracking errors of the closed-loop experiment as text (``fastrotor
    control`` prints it)."""
    lines = ["Closed-loop helix tracking and stability margins (paper section 4.3)"]
    lines.append(f"{'plant':8s}{'comp':6s}{'RMSE_p [m]':>13s}{'margin (kp,ki,kd)':>19s}{'margin (ki)':>13s}")
    for plant in r["margins"]:
        for c in COMPENSATIONS:
            rm = r["tracking_rmse"][plant][c]
            lines.append(
                f"{plant:8s}{c:6s}{(rm if rm is not None else float('nan')):13.3e}"
                f"{r['margins'][plant][c]:19.4g}{r['margins_ki'][plant][c]:13.4g}"
            )
        ratio = r["margin_ratio"][plant]
        cells = ["n/a" if x is None else f"{x:.4f}" for x in (ratio["attitude"], ratio["ki"])]
        lines.append(f"{'':8s}{'rel/el':6s}{'':13s}{cells[0]:>19s}{cells[1]:>13s}")
    lines.append(f"wall time {r['wall_time_s']:.1f} s")
    return "\n".join(lines)


# -------------------------------------------------------------------------------- prose


def scenario_text(r: dict[str, Any]) -> str:
    """The reconstruction caveat and what the paper's inputs do to this vehicle, measured."""
    veh, sc = r["vehicle"], r["scenario"]
    jdiag = tuple(float(x) for x in np.diag(np.array(veh["inertia"])))
    thrust, *torque = sc["offset_wrench"]
    el_p = r["model_vs_model"]["0.001"]["el"]["p"]
    el_p_paper = PUBLISHED["model_vs_model"]["0.001"]["el"]["p"]
    max_eta = sc["max_abs_eta"]
    return (
        "**The paper publishes no vehicle parameters.** The `paper` preset is a reconstruction (docs/design.md): "
        f"m = {veh['mass']} kg, J = diag{jdiag} kg m^2, k = {veh['k_thrust']} N s^2, b = {veh['k_drag']} N m s^2, "
        f"Jr = {veh['rotor_inertia']} kg m^2, {len(veh['rotors'])} rotors at {_arm_lengths(veh)} m from the centre. Absolute RMSE values therefore "
        "cannot be compared with the paper's; what is comparable is their structure: which model agrees with which, "
        "by how many orders of magnitude, and how each error scales with the step. On this vehicle the constant part "
        f"of the paper's inputs gives a thrust of {thrust:.4g} N (weight {veh['mass'] * veh['gravity']:.4g} N) and a "
        f"body torque of {_vector_text(torque, '.2e')} N m; over the {r['duration']:g} s the N-E trajectory (1 ms) reaches "
        f"max |eta_i| = {_vector_text(max_eta)} rad and ends at eta = {_vector_text(sc['final_q'][3:6])} rad, and E-L's 1 ms position "
        f"error against it is {fmt(el_p)} m, {el_p / el_p_paper:.3g}x the paper's {el_p_paper:g} m. The N-E "
        f"trajectory comes within {sc['min_singularity_distance']:.3f} rad of the Euler singularity of `{r['sequence']}` "
        f"(at t = {sc['min_singularity_time']:.2f} s); its Euler-angle rates peak at t = {sc['max_etadot_time']:.2f} s "
        f"(|eta_dot| = {sc['max_etadot_norm']:.3g} rad/s)."
    )


def _arm_lengths(veh: dict[str, Any]) -> str:
    arms = sorted({f"{math.hypot(*rotor['position'][:2]):.4g}" for rotor in veh["rotors"]})
    return "/".join(arms)


def step_study_text(ss: dict[str, Any]) -> str:
    """How the slopes were measured, and which schemes' slopes exceed their order."""
    above = [
        sc for sc in SCHEMES if any(v is not None and v > ORDERS[sc] + SLOPE_SLACK for v in ss["slope"][sc].values())
    ]
    at_roundoff = [sc for sc in SCHEMES if all(v is None for v in ss["slope"][sc].values())]
    text = (
        f"Measured log-log slope of the r-E-L vs N-E RMSE over the {SLOPE_POINTS} smallest steps whose "
        f"error is above the round-off floor ({ROUNDOFF_FLOOR:g}x the smallest error any scheme reaches); the nominal "
        "order is the scheme's. "
    )
    if above:
        text += (
            f"Slopes more than {SLOPE_SLACK:g} above the order ({', '.join(above)}) mean the higher-order error terms "
            "still dominate at these steps. "
        )
    else:
        text += f"Every measured slope is within {SLOPE_SLACK:g} of the order or below it. "
    if at_roundoff:
        text += (
            f"{', '.join(at_roundoff)}: at round-off in every block (fewer than two steps above the floor), so no "
            "slope is measured."
        )
    return text.rstrip()


def multibody_text(r: dict[str, Any]) -> str:
    """What was run against MuJoCo, and how N-E, r-E-L and E-L compare with it, measured."""
    mb, held = r["multibody"], r["multibody_held"]
    diff = max(abs(t["ne"][b] - t["rel"][b]) / t["ne"][b] for t in mb.values() for b in BLOCKS)
    worse = min(t["el"][b] / max(t["ne"][b], t["rel"][b]) for t in mb.values() for b in BLOCKS)
    hold = {dt: mb[dt]["ne"]["p"] / held[dt]["ne"]["p"] for dt in mb}
    return (
        "MuJoCo model: a frame body on a free joint and one body per rotor on a hinge (rotor inertia Jr about "
        "its axis); thrust and drag are applied to the rotor bodies, each rotor is driven to its commanded "
        "speed by a motor with feed-forward and a servo, so the yaw reaction, the gyroscopic torque and the "
        "rotor-acceleration reaction come out of MuJoCo's multibody dynamics. MuJoCo integrates with RK4 at "
        f"{r['substeps']} steps per sample, with the paper's inputs sampled at every MuJoCo step "
        f"(zero-order hold {r['substeps']}x finer than the sample step); our models integrate the sinusoid "
        f"itself with {r['scheme']} at the sample step. Against MuJoCo, N-E and r-E-L differ from each other by "
        f"at most {100 * diff:.2g}% in any block at either step, and E-L's error is at least {worse:.3g}x the larger "
        "of theirs. Holding the same inputs on both sides (below) makes the N-E position error against MuJoCo "
        + " and ".join(f"{hold[dt]:.3g}x smaller at {ms(float(dt))} ms" for dt in hold)
        + ": the rest of the error above is the difference between the two input holds."
    )


def held_text(r: dict[str, Any]) -> str:
    """The held-input comparison: how each model's error falls from 10 ms to 1 ms, measured."""
    held = r["multibody_held"]
    fall = {m: held["0.01"][m]["p"] / held["0.001"][m]["p"] for m in MODELS}
    return (
        "Both MuJoCo and our models hold the inputs sampled at the step starts, so the inputs match exactly "
        f"and what remains is integration error (MuJoCo's RK4 against our {r['scheme']} in each model's own "
        "coordinates) and model error. From 10 ms to 1 ms the position error against MuJoCo falls by "
        + ", ".join(f"{fall[m]:.3g}x ({MODEL_LABELS[m]})" for m in MODELS)
        + f" (ideal {r['scheme']}: {10 ** ORDERS[r['scheme']]:g}x)."
    )


def rotor_acceleration_text(ra: dict[str, Any], vehicle: dict[str, Any]) -> str:
    """The rotor-acceleration scenario, and whether the reaction cancels on the paper's."""
    m = ra["paper_scenario_max_abs_sum_s_udot"]
    if m == 0.0:
        paper = (
            "On the paper scenario `sum s_i u_dot_i` is zero at every sampled time (max |.| over the run: "
            f"{m:.1e} rad/s^2): the reaction torque cancels and the switch changes nothing there."
        )
    else:
        paper = f"On the paper scenario `sum s_i u_dot_i` reaches {m:.3g} rad/s^2 in magnitude."
    inp = ra["input"]
    pumped = [i for i, a in enumerate(inp["amplitude"]) if a != 0.0]
    spins = [vehicle["rotors"][i]["spin"] for i in pumped]
    return (
        f"{paper} A dedicated scenario, u = {inp['offset']} + {inp['amplitude']} sin({inp['omega']} t) rad/s "
        f"for {ra['duration']:g} s at {ms(ra['dt'])} ms, pumps rotors {', '.join(str(i + 1) for i in pumped)} "
        f"(spins {', '.join(f'{s:+d}' for s in spins)}):"
    )


def _ending(nom: dict[str, Any]) -> str:
    """How a nominal-gain run ended, in words."""
    if nom["status"] == "bounded":
        return "stable"
    words = f"{nom['status'].replace('_', ' ')} at {nom['violation_time']:.2f} s"
    if nom.get("saturated_samples"):
        words += f" after {nom['saturated_samples']} saturated samples"
    dev = nom.get("max_rotor_speed_deviation")
    if dev is not None and dev > 0.05:
        words += f", worst rotor-speed deviation {dev:.3g} x max(command, 1 rad/s)"
    return words


def mechanism_text(ctl: dict[str, Any]) -> str:
    """Why the section 4.3 claims pass or fail, from the measured numbers: the tilt family per
    plant, Fig. 3's scenario and the continuous-time limit."""
    mvt = ctl.get("margin_vs_tilt") or {}
    parts = [
        "E-L and r-E-L differ only by W(eta): r-E-L's torque is W^-T times E-L's, so at a level attitude the two "
        "inversions coincide and at a tilt E-L's is off by W^T, a gain and cross-coupling error of the attitude loop "
        "that grows with the tilt. The tilt family (`margin_vs_tilt`) measures exactly that."
    ]
    for plant, fam in mvt.items():
        if not ("el" in fam and "rel" in fam):
            continue
        name = {"ne": "N-E plant", "mujoco": "MuJoCo plant"}.get(plant, plant)
        rows_el, rows_rel = fam["el"], fam["rel"]
        lo = min(r["tilt"] for r in rows_el)
        hi = max(r["tilt"] for r in rows_el)
        for key, what in (("margin", "all gains"), ("margin_ki", "Ki alone")):
            segs = []
            for yaw in sorted({r["yaw"] for r in rows_el}):
                e0 = next(r[key] for r in rows_el if r["yaw"] == yaw and r["tilt"] == lo)
                e1 = next(r[key] for r in rows_el if r["yaw"] == yaw and r["tilt"] == hi)
                r0 = next(r[key] for r in rows_rel if r["yaw"] == yaw and r["tilt"] == lo)
                r1 = next(r[key] for r in rows_rel if r["yaw"] == yaw and r["tilt"] == hi)
                segs.append(f"yaw {yaw}: E-L {e0:.3g} -> {e1:.3g}, r-E-L {r0:.3g} -> {r1:.3g}")
            parts.append(f"{name}, {what}, tilt {lo:g} -> {hi:g} rad: " + "; ".join(segs) + ".")
        unstable = [
            (c, r)
            for c in ("el", "rel", "none")
            for r in fam.get(c, [])
            if r.get("nominal", {}).get("status", "bounded") != "bounded"
        ]
        if unstable:
            parts.append(
                f"On the {name} some helices are unstable already at the nominal gains (margin 0): "
                + "; ".join(f"{c} at tilt {r['tilt']:g} yaw {r['yaw']}: {_ending(r['nominal'])}" for c, r in unstable)
                + "."
            )
    motor = (ctl.get("scenario") or {}).get("motor")
    if motor:
        parts.append(
            f"Both plants fly the same actuator: first-order motors, tau_m = {1e3 * motor['time_constant']:g} ms, with "
            "the rotor-acceleration reaction on the N-E plant (MuJoCo's hinges always carry it); with ideal actuators "
            "the N-E plant's rotors take their command at once while MuJoCo's servo steps them within a millisecond "
            "and kicks the frame in yaw (the actuator table below)."
        )
    if "ne" in mvt and "mujoco" in mvt:
        ne_rel = max(r["margin"] for r in mvt["ne"]["rel"])
        mj_rel = max(r["margin"] for r in mvt["mujoco"]["rel"])
        parts.append(f"Largest r-E-L all-gain margin of the family: N-E {ne_rel:.3g}, MuJoCo {mj_rel:.3g}.")
    f3 = ctl.get("fig3")
    if f3:
        sc = f3["scenario"]
        parts.append(
            f"Fig. 3 is drawn where the models differ most (largest r-E-L / E-L Ki margin on the {sc['chosen_on']} plant): "
            f"the helix demanding {sc['tilt']:g} rad with yaw {sc['yaw']} ({sc['rate']:.3g} rad/s). The paper fixes only "
            "a PID with feedback linearization of the attitude and Ki = 8e3, 15.5e3, 16e3; with the inversion exact, "
            "their Ki is the gain of int(e) in eta_ddot_cmd, 1/s^3, our PID.ki (nominal roll/pitch ki = 1e3 1/s^3, so "
            "their levels read as Ki scales 8, 15.5, 16 on ours, but their Kp, Kd and vehicle are unknown, so their "
            "levels cannot be placed absolutely). Ours are placed as theirs sit: "
            + "; ".join(
                f"{p}: Ki x "
                + ", ".join(f"{x:.3g}" for x in d["scales"])
                + " -> "
                + ", ".join("/".join("stable" if st[c] else "unstable" for c in ("el", "rel")) for st in d["stable"])
                + " (E-L/r-E-L)"
                for p, d in f3["plants"].items()
            )
            + "."
        )
    cl = ctl.get("continuous_limit")
    if cl:
        small = min(r["period"] for r in cl["rows"])
        rows = [r for r in cl["rows"] if r["period"] == small]
        parts.append(
            f"Continuous-time limit (attitude loop alone, period = step = {small * 1e3:g} ms): Routh-Hurwitz puts the "
            f"Ki limit at kp kd, a Ki scale of {cl['routh_ki_scale']:g}; measured "
            + ", ".join(f"{r['compensation']} {r['margin_ki']:.4g} at tilt {r['tilt']:.2f} rad" for r in rows)
            + ". r-E-L's inversion is exact at every attitude; E-L's is not once the attitude is tilted."
        )
        scen = [
            r for r in cl["rows"] if r["period"] == max(x["period"] for x in cl["rows"]) and r["compensation"] == "rel"
        ]
        ne_rel = (mvt.get("ne") or {}).get("rel")
        if ne_rel and scen:
            lo_row = min(ne_rel, key=lambda r: r["tilt"])
            parts.append(
                f"With Ki alone in the full cascade the limit is not the attitude loop's: r-E-L's Ki margin on the N-E "
                f"plant at tilt {lo_row['tilt']:g} rad is {lo_row['margin_ki']:.3g}, against {scen[0]['margin_ki']:.3g} "
                f"for the attitude loop alone at the same {scen[0]['period'] * 1e3:g} ms period and "
                f"{cl['routh_ki_scale']:g} in continuous time; that cascade limit (the position loop through the "
                "attitude) is what moves r-E-L's Ki-alone margin with the tilt."
            )
    return " ".join(parts)


def control_text(ctl: dict[str, Any]) -> str:
    """What the closed-loop margins say, stated from the numbers (replaces a fixed conclusion)."""
    parts = [
        "Margins: largest stable scale of all attitude gains (kp, ki, kd together; `margins`) and of "
        "the attitude Ki alone (`margins_ki`) about the nominal gains, by the criterion in `criterion`."
    ]
    for plant, ratio in ctl["margin_ratio"].items():
        words = []
        for sc, what in (("attitude", "all gains"), ("ki", "Ki alone")):
            x = ratio[sc]
            if x is None:
                words.append(f"n/a ({what})")
            else:
                winner = "r-E-L" if x > 1 else "E-L" if x < 1 else "neither"
                words.append(f"{_ratio_text(x)} ({what}: {winner} has the larger margin)")
        parts.append(f"{plant}: rel/el = " + ", ".join(words) + ".")
    no_sat = ctl.get("margins_without_saturation_criterion", {}).get("ne")
    if no_sat:
        parts.append(
            "Without the saturation part of the criterion the N-E all-gain margins are "
            + ", ".join(f"{c} {no_sat['attitude'][c]:.4g}" for c in COMPENSATIONS)
            + " (with it: "
            + ", ".join(f"{c} {ctl['margins']['ne'][c]:.4g}" for c in COMPENSATIONS)
            + ")."
        )
    return " ".join(parts)


# ------------------------------------------------------------------------------- report.md


def _claims_section(r: dict[str, Any]) -> list[str]:
    lines = ["## Claims", "", "| claim | result | our numbers |", "|---|---|---|"]
    for c in r["claims"]:
        lines.append(f"| {c['claim']} | **{'PASS' if c['pass'] else 'FAIL'}** | {c['detail']} |")
    return lines


def _step_study_section(ss: dict[str, Any]) -> list[str]:
    lines = [
        "",
        "## Step-size study: r-E-L and E-L against N-E, every scheme",
        "",
        step_study_text(ss),
        "",
        "| scheme | order | " + " | ".join(f"slope {b}" for b in BLOCKS) + " | E-L spread over steps |",
        "|---|---:|" + "---:|" * len(BLOCKS) + "---:|",
    ]
    for scheme in SCHEMES:
        sl = ss["slope"][scheme]
        spread = max(ss["el_spread"][scheme].values())
        lines.append(
            f"| {scheme} | {ORDERS[scheme]} | "
            + " | ".join("round-off" if sl[b] is None else f"{sl[b]:.2f}" for b in BLOCKS)
            + f" | {100 * spread:.2f}% |"
        )
    lines += [
        "",
        "RMSE_eta [rad] of r-E-L / E-L against N-E:",
        "",
        "| scheme | " + " | ".join(f"{ms(d)} ms" for d in ss["dts"]) + " |",
        "|---|" + "---:|" * len(ss["dts"]),
    ]
    for scheme in SCHEMES:
        per_dt = ss["rmse"][scheme]
        cells = [f"{fmt(per_dt[dt_key(d)]['rel']['eta'])} / {fmt(per_dt[dt_key(d)]['el']['eta'])}" for d in ss["dts"]]
        lines.append(f"| {scheme} | " + " | ".join(cells) + " |")
    return lines


def _multibody_section(r: dict[str, Any]) -> list[str]:
    mb, held = r["multibody"], r["multibody_held"]
    lines = ["", "## Tables 3-4: RMSE against the multibody engine (MuJoCo)", "", multibody_text(r)]
    for dt, num in (("0.01", 3), ("0.001", 4)):
        lines += [
            "",
            f"### Table {num}: {ms(float(dt))} ms",
            "",
            *rmse_table(mb[dt], PUBLISHED["multibody"][dt], MODELS),
        ]
    lines += ["", "### The same held inputs on both sides", "", held_text(r)]
    for dt in ("0.01", "0.001"):
        lines += ["", f"{ms(float(dt))} ms:", "", *rmse_table(held[dt], None, MODELS)]
    lines += [
        "",
        "Worst relative rotor-speed deviation from the command: "
        + ", ".join(f"{_run_label(k)}: {v:.2e}" for k, v in r["rotor_speed_deviation"].items())
        + ".",
    ]
    return lines


def _rotor_acceleration_section(ra: dict[str, Any], vehicle: dict[str, Any]) -> list[str]:
    lines = [
        "",
        "## Rotor-acceleration reaction torque",
        "",
        rotor_acceleration_text(ra, vehicle),
        "",
        "| model | switch | " + " | ".join(BLOCK_LABELS[b] for b in BLOCKS) + " |",
        "|---|---|" + "---:|" * len(BLOCKS),
    ]
    for m in ("ne", "rel"):
        for sw in ("off", "on"):
            lines.append(
                f"| {MODEL_LABELS[m]} | {sw} | " + " | ".join(fmt(ra["rmse"][sw][m][b]) for b in BLOCKS) + " |"
            )
    return lines


def actuator_text(am: dict[str, Any]) -> str:
    """What the actuator margin table (issue 10) shows, stated from its numbers."""
    rows, det = am["rows"], am.get("details", {})
    ne_mj = "ne" in am["plants"] and "mujoco" in am["plants"]
    parts = []
    ideal, servo = rows.get("ideal", {}), rows.get("servo + Jr u_dot", {})
    if ideal.get("ne") and servo.get("ne"):
        parts.append(
            f"On the N-E plant the rotor-acceleration torque changes nothing with ideal speeds ({ideal['ne']:.3g} -> "
            f"{servo['ne']:.3g}): speeds held over a control period have u_dot = 0 within every step."
        )
    if ne_mj and ideal.get("mujoco") is not None and ideal.get("ne"):
        d = det.get("ideal", {}).get("mujoco") or {}
        how = ""
        if d.get("status"):
            how = f" (at the first unstable scale, {d['unstable_scale']:.3g}: {d['status'].replace('_', ' ')}"
            if d.get("violation_time") is not None:
                how += f" at {d['violation_time']:.2f} s"
            if d.get("max_rotor_speed_deviation") is not None:
                how += f", rotor speeds off their command by up to {d['max_rotor_speed_deviation']:.2g} (relative)"
            how += ")"
        parts.append(
            f"MuJoCo's servo (a double pole at -1/h) turns every new command into a rotor-speed step within a few "
            f"MuJoCo steps, and its reaction Jr du kicks the frame about body z: margin {ideal['mujoco']:.3g} against "
            f"{ideal['ne']:.3g} on the N-E plant{how}."
        )
    motors = [k for k in rows if k.startswith("tau_m") and "lead" not in k]
    if ne_mj and motors:
        diffs = {k: abs(rows[k]["mujoco"] / rows[k]["ne"] - 1) for k in motors if rows[k]["ne"] and rows[k]["mujoco"]}
        parts.append(
            "With the same first-order motor on both plants the margins are "
            + ", ".join(
                f"{k.removeprefix('tau_m = ')}: N-E {rows[k]['ne']:.3g} / MuJoCo {rows[k]['mujoco']:.3g}"
                for k in motors
            )
            + (f" (at most {100 * max(diffs.values()):.0f}% apart)" if diffs else "")
            + ": the servo step was the gap, and a slower motor lowers the margin on both plants (its lag adds phase "
            "to the sampled attitude loop)."
        )
    leads = [k for k in rows if "lead" in k]
    if leads:
        cells = []
        for k in leads:
            base = rows.get(k.replace(" + lead", ""), {})
            cells.append(
                f"{k.removeprefix('tau_m = ').replace(' + lead', '')}: "
                + ", ".join(
                    f"{p} {base.get(p, float('nan')):.3g} -> {rows[k][p]:.3g}"
                    for p in am["plants"]
                    if rows[k][p] is not None
                )
            )
        parts.append(
            f"The controller's motor lead (motor_lead = {am.get('lead', float('nan')):g} tau_m: the motor model run on "
            "the commands and inverted so that the motor follows the allocated speeds with that time constant) moves "
            "the margins " + "; ".join(cells) + "."
        )
    return " ".join(parts)


def _actuator_section(am: dict[str, Any]) -> list[str]:
    plants = am["plants"]
    lines = [
        "",
        "### Actuators: all-gain margin of r-E-L on the nominal helix (`actuator_margins`, issue 10)",
        "",
        f"Runs of {am['duration']:g} s, margins to {100 * am['rel_tol']:g}%; first-order motors on both plants with "
        "the rotor-acceleration torque on the N-E plant (MuJoCo's hinges always have it).",
        "",
        "| actuators | " + " | ".join(f"margin ({p})" for p in plants) + " | how the first unstable scale fails |",
        "|---|" + "---:|" * len(plants) + "---|",
    ]
    for label, row in am["rows"].items():
        cells = ["-" if row[p] is None else f"{row[p]:.3g}" for p in plants]
        how = []
        for p in plants:
            d = am.get("details", {}).get(label, {}).get(p) or {}
            if d.get("status"):
                t = d.get("violation_time")
                how.append(f"{p}: {d['status'].replace('_', ' ')}" + (f" at {t:.2f} s" if t is not None else ""))
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {'; '.join(how)} |")
    lines += ["", actuator_text(am)]
    return lines


def _control_section(ctl: dict[str, Any]) -> list[str]:
    lines = ["", "## Section 4.3: feedback linearization", ""]
    for key, what in (("margins", "all attitude gains scaled together"), ("margins_ki", "attitude Ki alone")):
        if key not in ctl:
            continue
        comps = sorted({c for p in ctl[key].values() for c in p})
        lines += [
            "",
            f"Largest stable gain scale, {what} (see `fastrotor control`):",
            "",
            "| plant | " + " | ".join(comps) + " |",
            "|---|" + "---:|" * len(comps),
        ]
        for plant, mg in ctl[key].items():
            lines.append(f"| {plant} | " + " | ".join(f"{mg[c]:.4g}" if c in mg else "n/a" for c in comps) + " |")
    if "tracking_rmse" in ctl:
        comps = sorted({c for p in ctl["tracking_rmse"].values() for c in p})
        lines += [
            "",
            "Helix position RMSE after the 5 s transient at the nominal gains [m]:",
            "",
            "| plant | " + " | ".join(comps) + " |",
            "|---|" + "---:|" * len(comps),
        ]
        for plant, mg in ctl["tracking_rmse"].items():
            lines.append(f"| {plant} | " + " | ".join(fmt(mg[c]) if c in mg else "n/a" for c in comps) + " |")
    if ctl.get("margin_ratio"):
        lines += ["", control_text(ctl)]
    mvt = ctl.get("margin_vs_tilt") or {}
    if mvt:
        lines += [
            "",
            "### Margin against the demanded tilt (`margin_vs_tilt`; all gains / Ki alone)",
            "",
            "| plant | tilt [rad] | rate [rad/s] | yaw | E-L | r-E-L | none |",
            "|---|---:|---:|---|---:|---:|---:|",
        ]
        for plant, fam in mvt.items():
            for k, row in enumerate(fam["rel"]):
                cells = [f"{fam[c][k]['margin']:.4g} / {fam[c][k]['margin_ki']:.4g}" for c in ("el", "rel", "none")]
                lines.append(
                    f"| {plant} | {row['tilt']:g} | {row['rate']:.3g} | {row['yaw']} | " + " | ".join(cells) + " |"
                )
        st = ctl.get("margin_vs_tilt_settings") or {}
        if "mujoco" in mvt and "ne" in mvt and st.get("rel_tol"):
            tol = st["rel_tol"]
            lines += [
                "",
                f"Each MuJoCo search starts on [m / {st['mujoco_seed_span']:g}, {st['mujoco_seed_span']:g} m] around the "
                "N-E plant's margin m of the same loop, whose geometric midpoint is m itself, and stops once its "
                f"bracket is {100 * tol['mujoco']:g}% wide (all gains) or {100 * tol.get('mujoco_ki', tol['mujoco']):g}% "
                "(Ki alone): a MuJoCo margin with the N-E plant's digits means stable at m and unstable within that "
                "width above it, not a copied number.",
            ]
    cl = ctl.get("continuous_limit")
    if cl:
        lines += [
            "",
            "### Attitude loop alone: Ki-alone margin as the control period goes to the step (`continuous_limit`)",
            "",
            f"Routh-Hurwitz limit kp kd / ki = {cl['routh_ki_scale']:g} (per axis: "
            + ", ".join(f"{x:g}" for x in cl["routh_ki_scale_per_axis"])
            + f"); runs of {cl['duration']:g} s on the N-E plant.",
            "",
            "| step [ms] | period [ms] | hold (phi, theta, psi) [rad] | tilt [rad] | E-L | r-E-L |",
            "|---:|---:|---|---:|---:|---:|",
        ]
        keyed = {(r["period"], tuple(r["hold"]), r["compensation"]): r for r in cl["rows"]}
        for per, hold, comp in keyed:
            if comp != "el":
                continue
            el, rel = keyed[(per, hold, "el")], keyed.get((per, hold, "rel"))
            lines.append(
                f"| {el['dt'] * 1e3:g} | {per * 1e3:g} | {hold} | {el['tilt']:.3f} | {el['margin_ki']:.4g} | "
                f"{rel['margin_ki'] if rel else float('nan'):.4g} |"
            )
    if mvt or cl:
        lines += ["", "**Why the section 4.3 claims pass or fail.** " + mechanism_text(ctl)]
    reasons = [c for c in ctl.get("claims") or [] if c.get("why")]
    if reasons:
        lines += ["", "Each section 4.3 claim, by the mechanism measured:", ""]
        lines += [f"- `{c['name']}` **{'PASS' if c['pass'] else 'FAIL'}**: {c['why']}" for c in reasons]
    if ctl.get("actuator_margins"):
        lines += _actuator_section(ctl["actuator_margins"])
    return lines


# ------------------------------------------------------------ the paper's absolute numbers

_PARAM_LABELS = {
    "inertia.xx=inertia.yy": "J_xx = J_yy [kg m^2]",
    "inertia.zz": "J_zz [kg m^2]",
    "arm_length": "arm l [m]",
    "k_drag": "b [N m s^2]",
    "rotor_inertia": "Jr [kg m^2]",
    "k_thrust": "k [N s^2]",
}
_TABLE_TITLES = {
    ("model_vs_model", "0.01"): "Table 1 (10 ms, fitted)",
    ("model_vs_model", "0.001"): "Table 2 (1 ms, predicted)",
    ("multibody", "0.01"): "Table 3 (against MuJoCo, 10 ms, predicted)",
    ("multibody", "0.001"): "Table 4 (against MuJoCo, 1 ms, predicted)",
}


def paper_hypothesis_text(ph: dict[str, Any], fits: dict[str, Any]) -> str:
    """What was fitted and what came out, from the numbers."""
    u, sg = fits["unsigned"], fits["signed"]
    worst = {
        v: max(
            max(r, 1 / r)
            for t in ph[v]["ratio_to_paper"]["model_vs_model"].values()
            for m in t.values()
            for r in m.values()
        )
        for v in ph
    }
    return (
        "**The paper's absolute numbers, as a hypothesis.** The paper publishes no vehicle, and the reconstructed preset "
        "misses its absolute errors. Here a vehicle is fitted to the eight numbers of Table 1 alone, once with the "
        "gyroscopic torque's rotor-speed sum signed (`M_g = -Jr (omega x e3) sum s_i u_i`, the physics: counter-rotating "
        "rotors cancel) and once unsigned (`sum u_i`: the rotor momenta adding, the yaw drag torque keeping its signs; "
        "docs/design.md section 7). Start: Luukkonen's airframe (m 0.468 kg, J diag(4.856e-3, 4.856e-3, 8.801e-3) kg m^2, "
        "l 0.225 m, Jr 3.357e-5 kg m^2) with k for hover at 476 rad/s and b scaled with it; fitted: "
        + ", ".join(_PARAM_LABELS.get(p, p).split(" [")[0] for p in u["params"])
        + " (J_xx = J_yy and m stay Luukkonen's: scaling J, l, b and Jr together leaves every table unchanged, "
        "so the tables fix only l / J, b / J, Jr / J, J_zz / J_xx and k / m, and J_xx sets the scale)"
        + f"; constraints: the physical ones only (J positive with J_zz <= J_xx + J_yy, b and Jr >= 0, k within "
        f"{u['k_range'][0]:g}-{u['k_range'][1]:g}x its hover value); {u['search']} candidates screened, then "
        f"{u['restarts']} local least-squares fits on log ratios, every candidate and Jacobian column one vehicle of a "
        f"batched rollout. The fits took {u['wall_time_s']:.1f} s (unsigned, {u['evaluations']} vehicles simulated) "
        f"and {sg['wall_time_s']:.1f} s (signed, {sg['evaluations']}). Unsigned: the worst of the 16 Table 1-2 numbers "
        f"is off by {worst['unsigned']:.3g}x (J_zz / (J_xx + J_yy) = {u['inertia_flatness']:.3f}, hover at "
        f"{u['hover_speed']:.1f} rad/s). Signed: by {worst['signed']:.3g}x (worst Table 1 cell {sg['worst_table1_ratio']:.3g}x). "
        "Tables 2-4 are predictions of the Table 1 fit, not fitted. Against MuJoCo, N-E and r-E-L measure the multibody "
        "engine's own integration error (MuJoCo here, Simscape in the paper), so their cells compare two engines rather "
        "than the hypothesis; E-L's cells are dominated by its model error."
    )


def _paper_hypothesis_section(ph: dict[str, Any], fits: dict[str, Any]) -> list[str]:
    variants = [v for v in ("unsigned", "signed") if v in ph]
    lines = ["", "## The paper's absolute numbers", "", paper_hypothesis_text(ph, fits), ""]
    lines += [
        "| parameter | start | " + " | ".join(f"{v} fit | moved" for v in variants) + " |",
        "|---|---:|" + "---:|---:|" * len(variants),
    ]
    for p in fits[variants[0]]["params"]:
        row = f"| {_PARAM_LABELS.get(p, p)} | {fits[variants[0]]['start'][p]:.4g} |"
        for v in variants:
            moved = fits[v]["moved"][p]
            row += f" {fits[v]['values'][p]:.4g} | {'n/a' if moved is None else f'{moved:.3g}x'} |"
        lines.append(row)
    for table in ("model_vs_model", "multibody"):
        for dt in ("0.01", "0.001"):
            here = [v for v in variants if dt in ph[v][table]]
            if not here:
                continue
            pub = PUBLISHED[table][dt]
            lines += [
                "",
                f"{_TABLE_TITLES[(table, dt)]}:",
                "",
                "| model | block | paper | " + " | ".join(f"{v} | ratio" for v in here) + " |",
                "|---|---|---:|" + "---:|---:|" * len(here),
            ]
            for m in pub:
                for b in BLOCKS:
                    row = f"| {MODEL_LABELS[m]} | {BLOCK_LABELS[b]} | {fmt(pub[m][b])} |"
                    for v in here:
                        row += f" {fmt(ph[v][table][dt][m][b])} | {ph[v]['ratio_to_paper'][table][dt][m][b]:.3g} |"
                    lines.append(row)
    ra = fits.get("unsigned", {}).get("multibody_rotor_acceleration") or {}
    if ra:
        mb = ph["unsigned"]["multibody"]
        lines += [
            "",
            "Under the unsigned sum the paper's inputs no longer cancel the rotor-acceleration reaction "
            "(`sum u_dot_i = 0.2 cos t`, while `sum s_i u_dot_i = 0`); MuJoCo always has it, the models above (as the "
            "paper's) leave it out. With it switched on in the models (`rotor_acceleration=True`), N-E and r-E-L "
            "against MuJoCo, unsigned fit: "
            + "; ".join(
                f"{ms(dt)} ms {MODEL_LABELS[m]}: "
                + ", ".join(
                    f"{b} {fmt(ra[dt][m][b])} (off {fmt(mb[dt][m][b])}, paper {fmt(PUBLISHED['multibody'][dt][m][b])})"
                    for b in BLOCKS
                )
                for dt in ra
                for m in ra[dt]
            )
            + ".",
        ]
    for v in variants:
        if fits[v].get("multibody_error"):
            lines += [
                "",
                f"MuJoCo cannot build the {v} fit, so it has no multibody cells: {fits[v]['multibody_error']}.",
            ]
    return lines


def report_markdown(r: dict[str, Any]) -> str:
    """report.md for the results of :func:`.reproduce.reproduce` (with ``claims`` and
    ``figures`` filled in)."""
    lines = [
        "# fastrotor reproduction of Martini et al., sections 4.1-4.3",
        "",
        f"fastrotor {r['version']}, preset `{r['preset']}`, scheme `{r['scheme']}`, sequence `{r['sequence']}`, "
        f"scenario duration {r['duration']:g} s{' (--quick)' if r['quick'] else ''}. Machine: {r['machine']}. "
        f"Run time {r['wall_time_s']:.1f} s.",
        "",
        scenario_text(r),
        "",
        *_claims_section(r),
    ]
    for dt, num in (("0.01", 1), ("0.001", 2)):
        lines += [
            "",
            f"## Table {num}: RMSE against N-E, {ms(float(dt))} ms ({r['scheme']})",
            "",
            *rmse_table(r["model_vs_model"][dt], PUBLISHED["model_vs_model"][dt], ("el", "rel")),
        ]
    if r.get("step_study"):
        lines += _step_study_section(r["step_study"])
    if r.get("multibody"):
        lines += _multibody_section(r)
    if r.get("rotor_acceleration"):
        lines += _rotor_acceleration_section(r["rotor_acceleration"], r["vehicle"])
    if r.get("paper_hypothesis"):
        lines += _paper_hypothesis_section(r["paper_hypothesis"], r["paper_hypothesis_fit"])
    if r.get("control"):
        lines += _control_section(r["control"])
    if r.get("figures"):
        lines += ["", "## Figures", "", *(f"![{f}]({f})" for f in r["figures"])]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ files


def _json_default(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serializable: {type(x).__name__}")


def write_results_json(path: Path, results: dict[str, Any], *, key: str | None = None) -> None:
    """Writes ``results`` to ``path``; with ``key``, merged under ``key`` into what ``path``
    already holds (kept if it is readable JSON, else replaced)."""
    data: Any = results
    if key is not None:
        merged: dict[str, Any] = {}
        if path.exists():
            try:
                merged = json.loads(path.read_text())
            except (OSError, ValueError):
                merged = {}
        if not isinstance(merged, dict):
            merged = {}
        merged[key] = results
        data = merged
    path.write_text(json.dumps(data, indent=2, default=_json_default))


def write_csv(out: Path, results: dict[str, Any]) -> list[str]:
    """The tables as CSV (full precision, ``repr``); returns the file names written."""
    names = ["model_vs_model.csv"]
    with open(out / "model_vs_model.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["dt_s", "model", "block", "rmse_vs_ne", "paper"])
        for dt, tab in results["model_vs_model"].items():
            for m, blocks in tab.items():
                for b, v in blocks.items():
                    pub = PUBLISHED["model_vs_model"][dt].get(m, {}).get(b, "")
                    w.writerow([dt, m, b, repr(v), pub])
    if "multibody" in results:
        names.append("multibody.csv")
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
        names.append("step_study.csv")
        with open(out / "step_study.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["scheme", "dt_s", "model", "block", "rmse_vs_ne"])
            for scheme, per_dt in results["step_study"]["rmse"].items():
                for dt, tab in per_dt.items():
                    for m, blocks in tab.items():
                        for b, v in blocks.items():
                            w.writerow([scheme, dt, m, b, repr(v)])
    return names
