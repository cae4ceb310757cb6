"""Each numerical claim of the paper (and a few of this project) judged against our numbers.

A :class:`Claim` has a stable ``name`` (what tests and readers refer to), the claim in words, the
verdict, the numbers the verdict was made from (``numbers``) and those numbers in words
(``detail``). :func:`claims` judges the results of :mod:`.open_loop` and :mod:`.closed_loop` as
:mod:`.reproduce` collects them; it computes nothing new.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ..metrics import BLOCKS
from ..simulator import ORDERS
from .labels import MODEL_LABELS, fmt, ms
from .open_loop import SLOPE_POINTS
from .paper_hypothesis import SIGNED_BEYOND, UNSIGNED_WITHIN

#: The pass thresholds, in one place (the claims' words quote them).
TABLE1_MIN_ORDERS = 3
TABLE2_MIN_ORDERS = 6
ODE3_RATIO_RANGE = (500.0, 2000.0)
EL_MAX_CHANGE = 0.02
SLOPE_SLACK = 0.3
EL_MAX_SPREAD = 0.05
#: N-E and r-E-L against MuJoCo: relative difference allowed at 10 ms (the paper's own Table 3
#: has them up to 1.5x apart) and at 1 ms (the paper's Table 4 has them equal to 4 digits).
MULTIBODY_AGREEMENT = {"0.01": (1.0, "within 2x of each other"), "0.001": (0.01, "differ < 1%")}
EL_MULTIBODY_FACTOR = 100.0
ROTOR_SPEED_TOLERANCE = 1e-4


@dataclass
class Claim:
    """One claim checked against our numbers."""

    name: str
    text: str
    passed: bool
    detail: str
    numbers: dict[str, Any] = field(default_factory=dict)
    #: Why it passed or failed, from the measured mechanism (section 4.3 claims; else empty).
    why: str = ""

    def as_dict(self) -> dict[str, Any]:
        d = {
            "name": self.name,
            "claim": self.text,
            "pass": self.passed,
            "detail": self.detail,
            "numbers": self.numbers,
        }
        if self.why:
            d["why"] = self.why
        return d


def _sci(x: float) -> str:
    """``1e-4`` as ``"1e-4"`` (not ``"0.0001"``)."""
    mantissa, exponent = f"{x:.0e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def _listing(values: dict[str, float], spec: str, unit: str = "") -> str:
    return ", ".join(f"{k} {v:{spec}}{unit}" for k, v in values.items())


def _model_vs_model_claims(mvm: dict[str, Any]) -> list[Claim]:
    a, b = mvm["0.01"], mvm["0.001"]
    orders10 = {k: math.log10(a["el"][k] / a["rel"][k]) for k in BLOCKS}
    orders1 = {k: math.log10(b["el"][k] / b["rel"][k]) for k in BLOCKS}
    ratios = {k: a["rel"][k] / b["rel"][k] for k in BLOCKS}
    changes = {k: abs(a["el"][k] - b["el"][k]) / b["el"][k] for k in BLOCKS}
    lo, hi = ODE3_RATIO_RANGE
    return [
        Claim(
            "table1_orders",
            f"Table 1: at 10 ms the r-E-L error against N-E is {TABLE1_MIN_ORDERS} to 6 orders of magnitude smaller "
            "than the E-L error",
            min(orders10.values()) >= TABLE1_MIN_ORDERS,
            "orders of magnitude: " + _listing(orders10, ".1f"),
            {"orders_of_magnitude": orders10},
        ),
        Claim(
            "table2_orders",
            f"Table 2: at 1 ms the r-E-L error is {TABLE2_MIN_ORDERS} to 9 orders of magnitude smaller than the E-L error",
            min(orders1.values()) >= TABLE2_MIN_ORDERS,
            "orders of magnitude: " + _listing(orders1, ".1f"),
            {"orders_of_magnitude": orders1},
        ),
        Claim(
            "rel_error_falls_at_the_order",
            "r-E-L vs N-E error shrinks at the scheme's order from 10 ms to 1 ms (ode3: about 1000x; pass: "
            f"{lo:g}-{hi:g}x in every block)",
            all(lo <= r <= hi for r in ratios.values()),
            "ratio 10 ms / 1 ms: " + _listing(ratios, ".0f"),
            {"ratio_10ms_over_1ms": ratios},
        ),
        Claim(
            "el_error_is_flat",
            f"E-L vs N-E error does not shrink with the step (a model error; pass: changes < {100 * EL_MAX_CHANGE:g}%)",
            all(c < EL_MAX_CHANGE for c in changes.values()),
            "relative change 10 ms -> 1 ms: " + ", ".join(f"{k} {100 * v:.3f}%" for k, v in changes.items()),
            {"relative_change": changes},
        ),
    ]


def _step_study_claims(ss: dict[str, Any]) -> list[Claim]:
    bad = []
    for scheme, slopes in ss["slope"].items():
        for blk, sl in slopes.items():
            # None: fewer than two steps above the round-off floor, i.e. r-E-L and N-E agree to
            # round-off at (nearly) every step: nothing left to fall.
            if sl is not None and sl < ORDERS[scheme] - SLOPE_SLACK:
                bad.append(f"{scheme}/{blk}: {sl:.2f}")
    detail = "; ".join(
        f"{sc}: " + ", ".join(f"{bl} {v:.2f}" if v is not None else f"{bl} at round-off" for bl, v in sl.items())
        for sc, sl in ss["slope"].items()
    )
    spread = max(v for sc, blocks in ss["el_spread"].items() if sc != "ode1" for v in blocks.values())
    ode1 = max(ss["el_spread"]["ode1"].values())
    return [
        Claim(
            "step_study_rel_order",
            "Step study: the r-E-L vs N-E error is an integration error, falling at (at least) each scheme's "
            f"order (slope of the {SLOPE_POINTS} smallest steps above the round-off floor >= order - {SLOPE_SLACK:g})",
            not bad,
            detail + (f" (below: {', '.join(bad)})" if bad else ""),
            {"slope": ss["slope"], "below_order": bad},
        ),
        Claim(
            "step_study_el_flat",
            "Step study: the E-L vs N-E error is flat in the step, a model error (ode2..ode5; pass: spread < "
            f"{100 * EL_MAX_SPREAD:g}%)",
            spread < EL_MAX_SPREAD,
            f"largest (max - min) / min over steps and blocks: {100 * spread:.2f}% "
            f"(ode1: {100 * ode1:.1f}%, its own integration error at {ms(max(ss['dts']))} ms)",
            {"largest_spread_ode2_to_ode5": spread, "largest_spread_ode1": ode1},
        ),
    ]


def _multibody_claims(mb: dict[str, Any]) -> list[Claim]:
    out = []
    for dt, tab in mb.items():
        num = 3 if dt == "0.01" else 4
        diff = {k: abs(tab["ne"][k] - tab["rel"][k]) / tab["ne"][k] for k in BLOCKS}
        tol, tol_text = MULTIBODY_AGREEMENT[dt]
        out.append(
            Claim(
                f"table{num}_ne_and_rel_agree",
                f"Table {num}: N-E and r-E-L agree with the multibody engine equally well at {ms(dt)} ms "
                f"(pass: {tol_text})",
                all(d < tol for d in diff.values()),
                "relative difference: " + ", ".join(f"{k} {100 * v:.4f}%" for k, v in diff.items()),
                {"relative_difference": diff},
            )
        )
        worse = {k: tab["el"][k] / max(tab["ne"][k], tab["rel"][k]) for k in BLOCKS}
        out.append(
            Claim(
                f"table{num}_el_is_worse",
                f"Table {num}: E-L has a much larger error against the multibody engine at {ms(dt)} ms "
                f"(pass: >= {EL_MULTIBODY_FACTOR:g}x)",
                all(w >= EL_MULTIBODY_FACTOR for w in worse.values()),
                "E-L / N-E error: " + _listing(worse, ".3g", "x"),
                {"el_over_best": worse},
            )
        )
    shrink = {k: mb["0.01"]["ne"][k] / mb["0.001"]["ne"][k] for k in BLOCKS}
    out.append(
        Claim(
            "multibody_error_falls_with_the_step",
            "Tables 3-4: the N-E / r-E-L error against the multibody engine decreases with the step",
            all(v > 1 for v in shrink.values()),
            "N-E error ratio 10 ms / 1 ms: " + _listing(shrink, ".3g"),
            {"ne_ratio_10ms_over_1ms": shrink},
        )
    )
    return out


def _rotor_acceleration_claims(ra: dict[str, Any]) -> Claim:
    off, on = ra["rmse"]["off"], ra["rmse"]["on"]
    better = {m: on[m]["eta"] < off[m]["eta"] and on[m]["etadot"] < off[m]["etadot"] for m in ("ne", "rel")}
    return Claim(
        "rotor_acceleration_reaction",
        "With the rotor-acceleration reaction on, N-E and r-E-L agree with MuJoCo more closely (dedicated scenario)",
        all(better.values()),
        "; ".join(
            f"{MODEL_LABELS[m]} eta {fmt(off[m]['eta'])} -> {fmt(on[m]['eta'])}, "
            f"etadot {fmt(off[m]['etadot'])} -> {fmt(on[m]['etadot'])}"
            for m in ("ne", "rel")
        ),
        {m: {sw: {b: ra["rmse"][sw][m][b] for b in ("eta", "etadot")} for sw in ("off", "on")} for m in ("ne", "rel")},
    )


#: Section 4.3 thresholds: r-E-L's margin "does not fall" with the tilt if it stays within
#: this fraction of its value at the smallest tilt; E-L's "falls" if at the largest tilt it is
#: below (1 - this) of it; the factor r-E-L / E-L at the largest tilt; the agreement of the
#: plants on each margin.
TILT_FLAT = 0.05
#: ``W(eta_ref)`` counts as a rotation (E-L's ``W^T`` error keeps the loop gain) when its smallest
#: singular value along the reference is at least this.
W_ROTATION = 0.98
TILT_RATIO = 2.0
PLANT_AGREEMENT = 0.25
#: The continuous-time limit: r-E-L's Ki limit within this fraction of kp kd / ki, E-L's at
#: least this far from it at some tilt.
ROUTH_TOLERANCE = 0.05
SCALING_WORDS = {"margin": "all attitude gains", "margin_ki": "attitude Ki alone"}
PLANT_WORDS = {"ne": "N-E plant", "mujoco": "MuJoCo plant"}


def _by_yaw(rows: list[dict[str, Any]], key: str) -> dict[str, list[list[float]]]:
    """``yaw`` -> ``[[tilt, margin]]`` sorted by tilt."""
    out: dict[str, list[tuple[float, float]]] = {}
    for r in rows:
        out.setdefault(r["yaw"], []).append((r["tilt"], r[key]))
    return {y: [list(p) for p in sorted(v)] for y, v in out.items()}


def _curve_text(curve: list[list[float]]) -> str:
    return " -> ".join(f"{m:.3g}" for _, m in curve) + f" (tilt {curve[0][0]:g} -> {curve[-1][0]:g} rad)"


def _change(curve: list[list[float]]) -> float:
    """Relative change of a margin curve from the smallest to the largest tilt."""
    return curve[-1][1] / curve[0][1] - 1 if curve[0][1] > 0 else math.nan


def _nominal_ending(fam: dict[str, list[dict[str, Any]]], comp: str, yaw: str, tilt: float) -> str:
    """How the nominal-gain run of ``comp`` at ``(yaw, tilt)`` ended, in words ('' if stable)."""
    for r in fam.get(comp, []):
        if r["yaw"] == yaw and r["tilt"] == tilt:
            nom = r.get("nominal") or {}
            if nom.get("status", "bounded") != "bounded":
                t = nom.get("violation_time")
                return f"{nom['status'].replace('_', ' ')}" + (f" at {t:.2f} s" if t is not None else "")
    return ""


def _why_tilt(kind: str, passed: bool, fam: dict[str, list[dict[str, Any]]], key: str, yaw: str, words: str) -> str:
    """The mechanism behind a tilt claim (``kind`` "flat", "falls" or "ratio"), from the three
    compensations' curves: E-L and r-E-L differ only by W(eta) (W = I level), ``none`` drops
    the Coriolis and gyroscopic terms too. A change that all three share is not the inversion's;
    one that E-L (and none) show and r-E-L does not is."""
    curves = {c: _by_yaw(fam[c], key)[yaw] for c in ("el", "rel", "none") if c in fam}
    ch = {c: _change(v) for c, v in curves.items()}
    lo, hi = curves["rel"][0][0], curves["rel"][-1][0]
    first = {c: v[0][1] for c, v in curves.items()}
    same_level = max(first.values()) / max(min(first.values()), 1e-300) - 1 <= TILT_FLAT
    level = (
        f"At tilt {lo:g} rad the three compensations have {'the same margin' if same_level else 'different margins'} ("
        + ", ".join(f"{c} {v:.3g}" for c, v in first.items())
        + ")"
        + (": the limit there is the sampled loop with its motors, not the model inverted." if same_level else ".")
    )
    moves = ", ".join(f"{c} {100 * v:+.0f}%" for c, v in ch.items() if math.isfinite(v))
    shared = all(math.isfinite(v) for v in ch.values()) and max(ch.values()) - min(ch.values()) <= TILT_FLAT
    if shared:
        cause = (
            f"From {lo:g} to {hi:g} rad all three move alike ({moves}): a limit the compensations share (the "
            "thrust and rotor-speed headroom of the tilted helix, the cascade through the position loop), not "
            "E-L's W^T error."
        )
    elif ch.get("el", 0.0) < -TILT_FLAT:
        cause = (
            f"From {lo:g} to {hi:g} rad they part ({moves}): r-E-L's exact inversion keeps what E-L's W^T error "
            "(and none's missing Coriolis terms) lose as the attitude tilts."
        )
    else:
        cause = (
            f"From {lo:g} to {hi:g} rad they part ({moves}), but E-L does not lose margin: its W^T error does not "
            "cost this loop gain here."
        )
    top = next((r for r in fam["rel"] if r["yaw"] == yaw and r["tilt"] == hi), {})
    sigma = top.get("w_singular_min")
    if sigma is not None:
        if sigma >= W_ROTATION:
            cause += (
                f" Along the {hi:g} rad reference W(eta_ref) is a rotation to {sigma:.3f} (its smallest singular "
                "value; 1 for a steady bank with zero pitch, W = R_x(phi)): E-L's W^T error there couples pitch and "
                f"yaw without shrinking the loop's gain, so E-L's change ({100 * ch.get('el', math.nan):+.0f}%) is that "
                "coupling's alone."
            )
        else:
            cause += (
                f" Along the {hi:g} rad reference W(eta_ref)'s smallest singular value falls to {sigma:.3f} (roll and "
                "pitch swing together): E-L's W^T error takes that much gain out of its attitude loop in one "
                "direction."
            )
    if kind == "flat" and "none" in ch and math.isfinite(ch["rel"] - ch["none"]):
        if abs(ch["rel"] - ch["none"]) <= TILT_FLAT:
            cause += (
                f" r-E-L's own change ({100 * ch['rel']:+.0f}%) is none's ({100 * ch['none']:+.0f}%): a limit it shares "
                "with the compensation that ignores the Coriolis terms (rotor headroom of the tilted helix), not its "
                "inversion."
            )
    ends = [f"{c} {e}" for c in ("el", "rel", "none") if (e := _nominal_ending(fam, c, yaw, hi)) and c in curves]
    if ends:
        cause += f" At {hi:g} rad the nominal-gain run itself fails for " + ", ".join(ends) + " (margin 0)."
    verdict = "Holds" if passed else "Fails"
    return f"{verdict} ({words}). {level} {cause}"


def _tilt_claims(plant: str, fam: dict[str, list[dict[str, Any]]]) -> list[Claim]:
    """Per scaling and yaw mode: r-E-L flat, E-L falling, r-E-L >= TILT_RATIO x E-L at the
    largest tilt; each with the mechanism (:func:`_why_tilt`)."""
    out = []
    where = PLANT_WORDS.get(plant, plant)
    for key, what in SCALING_WORDS.items():
        rel, el = _by_yaw(fam["rel"], key), _by_yaw(fam["el"], key)
        for yaw in rel:
            r_c, e_c = rel[yaw], el[yaw]
            # r-E-L flat: every tilt within TILT_FLAT of the smallest tilt's margin.
            change = min(m for _, m in r_c) / r_c[0][1] - 1 if r_c[0][1] > 0 else -1.0
            out.append(
                Claim(
                    f"tilt_rel_flat_{plant}_{key}_{yaw}",
                    f"Section 4.3 mechanism, {where}, {what}, yaw {yaw}: r-E-L's margin does not fall with the "
                    f"demanded tilt (every tilt within {100 * TILT_FLAT:g}% of the smallest tilt's)",
                    change >= -TILT_FLAT,
                    f"r-E-L {_curve_text(r_c)}, worst {100 * change:+.1f}%",
                    {"curve": r_c, "worst_change": change},
                    why=_why_tilt(
                        "flat", change >= -TILT_FLAT, fam, key, yaw, f"r-E-L's worst change {100 * change:+.1f}%"
                    ),
                )
            )
            fall = e_c[-1][1] / e_c[0][1] - 1 if e_c[0][1] > 0 else 0.0
            out.append(
                Claim(
                    f"tilt_el_falls_{plant}_{key}_{yaw}",
                    f"Section 4.3 mechanism, {where}, {what}, yaw {yaw}: E-L's margin falls with the demanded tilt "
                    f"(the largest tilt's more than {100 * TILT_FLAT:g}% below the smallest's)",
                    fall < -TILT_FLAT,
                    f"E-L {_curve_text(e_c)}, {100 * fall:+.1f}%",
                    {"curve": e_c, "change": fall},
                    why=_why_tilt("falls", fall < -TILT_FLAT, fam, key, yaw, f"E-L {100 * fall:+.1f}%"),
                )
            )
            r_m, e_m = r_c[-1][1], e_c[-1][1]
            ratio = r_m / e_m if e_m > 0 else (math.inf if r_m > 0 else 0.0)
            out.append(
                Claim(
                    f"tilt_rel_over_el_{plant}_{key}_{yaw}",
                    f"Section 4.3, {where}, {what}, yaw {yaw}: at the largest tilt r-E-L's margin is at least "
                    f"{TILT_RATIO:g}x E-L's",
                    ratio >= TILT_RATIO,
                    f"tilt {r_c[-1][0]:g} rad: r-E-L {r_m:.4g} / E-L {e_m:.4g} = {ratio:.3g}x",
                    {"rel": r_m, "el": e_m, "ratio": _finite(ratio)},
                    why=_why_tilt("ratio", ratio >= TILT_RATIO, fam, key, yaw, f"ratio {ratio:.3g}x"),
                )
            )
    return out


def _pairs(mvt: dict[str, Any], comp: str) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """(N-E row, MuJoCo row) of each member both plants flew (MuJoCo may fly fewer tilts)."""
    ne = {(r["tilt"], r["yaw"]): r for r in mvt["ne"][comp]}
    return [(ne[(b["tilt"], b["yaw"])], b) for b in mvt["mujoco"][comp] if (b["tilt"], b["yaw"]) in ne]


def _agreement_claim(mvt: dict[str, Any]) -> Claim:
    """Both plants' margins of every member both flew, compensation and scaling within
    PLANT_AGREEMENT."""
    worst: dict[str, Any] = {}
    diffs = []
    for comp in mvt["ne"]:
        for a, b in _pairs(mvt, comp):
            for key in SCALING_WORDS:
                # equal margins agree (both 0: unstable at the nominal gains on both plants)
                d = 0.0 if b[key] == a[key] else abs(b[key] - a[key]) / a[key] if a[key] > 0 else math.inf
                diffs.append(d)
                if not worst or d > worst["difference"]:
                    worst = {
                        "comp": comp,
                        "tilt": a["tilt"],
                        "yaw": a["yaw"],
                        "scaling": key,
                        "ne": a[key],
                        "mujoco": b[key],
                        "difference": d,
                    }
    within = sum(d <= PLANT_AGREEMENT for d in diffs)
    by_comp = {}
    for comp in mvt["ne"]:
        pairs = [(a[k], b[k]) for a, b in _pairs(mvt, comp) for k in SCALING_WORDS]
        by_comp[comp] = (sum(b == a or abs(b - a) <= PLANT_AGREEMENT * a for a, b in pairs), len(pairs))
    why = (
        f"{'Holds' if within == len(diffs) else 'Fails'}: both plants fly the same first-order motors (and the "
        "rotor-acceleration reaction), so they differ only in how the rigid body is integrated (N-E in Rust, "
        "MuJoCo's multibody RK4 with rotor bodies on hinges); margins within "
        f"{100 * PLANT_AGREEMENT:g}% per compensation: "
        + ", ".join(f"{c} {n} of {total}" for c, (n, total) in by_comp.items())
        + f". The worst pair ({worst['comp']}, {SCALING_WORDS[worst['scaling']]}, tilt {worst['tilt']:g}, "
        f"yaw {worst['yaw']}) is {100 * worst['difference']:.0f}% apart."
    )
    return Claim(
        "tilt_plants_agree",
        f"Both plants agree on each margin of the tilt family within {100 * PLANT_AGREEMENT:g}% (same actuator)",
        within == len(diffs),
        f"{within} of {len(diffs)} margins within; worst: {worst['comp']} {SCALING_WORDS[worst['scaling']]}, "
        f"tilt {worst['tilt']:g} yaw {worst['yaw']}: N-E {worst['ne']:.4g}, MuJoCo {worst['mujoco']:.4g}",
        {"within": within, "count": len(diffs), "worst": {**worst, "difference": _finite(worst["difference"])}},
        why=why,
    )


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _nominal_claims(ctl: dict[str, Any]) -> list[Claim]:
    out = []
    for plant in ctl.get("margins", {}):
        m, k = ctl["margins"][plant], ctl["margins_ki"][plant]
        if "el" in m and "rel" in m:
            spread = {
                what: max(v.values()) / max(min(v.values()), 1e-300) - 1
                for what, v in (("all gains", m), ("Ki alone", k))
            }
            passed = m["rel"] > m["el"] and k["rel"] > k["el"]
            why = (
                f"{'Holds' if passed else 'Fails'}: at this helix's tilt the three compensations are "
                + " and ".join(f"{100 * d:.1f}% apart ({w})" for w, d in spread.items())
                + "; where they are within a few percent the limit is the sampled loop with its motors, common to "
                "all three (even to none, which drops the Coriolis terms), so the sign of r-E-L - E-L is not the "
                "paper's effect; the tilt family shows where the models separate."
            )
            out.append(
                Claim(
                    f"control_margin_nominal_{plant}",
                    "Section 4.3 at the nominal helix (tilt 0.29 rad): feedback linearization with r-E-L stays stable "
                    f"at higher gains than with E-L ({PLANT_WORDS.get(plant, plant)}, all gains and Ki alone)",
                    m["rel"] > m["el"] and k["rel"] > k["el"],
                    f"all gains: r-E-L {m['rel']:.4g}, E-L {m['el']:.4g}, none {m.get('none', math.nan):.4g}; "
                    f"Ki alone: r-E-L {k['rel']:.4g}, E-L {k['el']:.4g}, none {k.get('none', math.nan):.4g}",
                    {"all_gains": m, "ki": k},
                    why=why,
                )
            )
    return out


def control_claims(ctl: dict[str, Any]) -> list[Claim]:
    """The section 4.3 claims (``results["control"]["claims"]``): per plant of the tilt family,
    r-E-L flat, E-L falling, r-E-L at least 2x E-L at the largest tilt (each for all gains and Ki
    alone, and each yaw mode); the plants' agreement; the nominal-helix row; the continuous-time
    limit."""
    out = []
    mvt = ctl.get("margin_vs_tilt") or {}
    for plant, fam in mvt.items():
        if "el" in fam and "rel" in fam:
            out += _tilt_claims(plant, fam)
    if "ne" in mvt and "mujoco" in mvt:
        out.append(_agreement_claim(mvt))
    out += _nominal_claims(ctl)
    if ctl.get("continuous_limit"):
        out += _continuous_claims(ctl["continuous_limit"])
    return out


def _continuous_claims(cl: dict[str, Any]) -> list[Claim]:
    rows = [r for r in cl["rows"] if r["period"] == min(x["period"] for x in cl["rows"])]
    routh = cl["routh_ki_scale"]
    rel = {r["tilt"]: r["margin_ki"] for r in rows if r["compensation"] == "rel"}
    el = {r["tilt"]: r["margin_ki"] for r in rows if r["compensation"] == "el"}
    rel_dev = {t: m / routh - 1 for t, m in rel.items()}
    el_dev = {t: m / routh - 1 for t, m in el.items()}
    period = rows[0]["period"]
    return [
        Claim(
            "continuous_limit_rel_is_routh_hurwitz",
            "Attitude loop alone, control period = step -> 0: r-E-L's Ki limit is kp kd (Routh-Hurwitz, a Ki scale "
            f"of {routh:g}) at every attitude (within {100 * ROUTH_TOLERANCE:g}%): the inversion is exact",
            all(abs(d) <= ROUTH_TOLERANCE for d in rel_dev.values()),
            f"period {period * 1e3:g} ms: "
            + ", ".join(f"tilt {t:.2f} rad {rel[t]:.4g} ({100 * d:+.1f}%)" for t, d in rel_dev.items()),
            {"routh_ki_scale": routh, "period": period, "rel": [[t, m] for t, m in rel.items()]},
            why=(
                f"{'Holds' if all(abs(d) <= ROUTH_TOLERANCE for d in rel_dev.values()) else 'Fails'}: with ideal "
                "actuators and the control period at the step, r-E-L's torque W^-T (J_R a + C eta_dot) - M_g is the "
                "N-E plant's exact inverse, so each axis is eta_ddot = kp e + ki int(e) + kd e_dot, stable iff "
                f"ki < kp kd; the measured limit sits within {100 * max(abs(d) for d in rel_dev.values()):.1f}% "
                "of it at every attitude (what remains is the 0.2 ms sampling)."
            ),
        ),
        Claim(
            "continuous_limit_el_moves_with_tilt",
            "Attitude loop alone, control period = step -> 0: E-L's Ki limit moves away from kp kd as the tilt grows "
            f"(more than {100 * ROUTH_TOLERANCE:g}% at the largest tilt)",
            abs(el_dev[max(el_dev)]) > ROUTH_TOLERANCE,
            f"period {period * 1e3:g} ms: "
            + ", ".join(f"tilt {t:.2f} rad {el[t]:.4g} ({100 * d:+.1f}%)" for t, d in el_dev.items()),
            {"routh_ki_scale": routh, "period": period, "el": [[t, m] for t, m in el.items()]},
            why=(
                f"{'Holds' if abs(el_dev[max(el_dev)]) > ROUTH_TOLERANCE else 'Fails'}: E-L's torque is W^T times "
                "r-E-L's, the same at the level attitude (W = I: "
                f"{100 * el_dev[min(el_dev)]:+.1f}% from kp kd) and a gain and cross-coupling error of the loop once "
                f"tilted ({100 * el_dev[max(el_dev)]:+.1f}% at {max(el_dev):.2f} rad): the paper's mechanism, isolated."
            ),
        ),
    ]


def _paper_hypothesis_claims(ph: dict[str, Any], fits: dict[str, Any]) -> list[Claim]:
    """The hypothesis of issue 16, judged on the fitted vehicles (:mod:`.paper_hypothesis`)."""

    def worst(ratios: dict[str, Any]) -> tuple[float, str]:
        cells = [
            (max(r, 1 / r), f"{MODEL_LABELS[m]} {b} at {ms(dt)} ms")
            for dt, tab in ratios.items()
            for m, blocks in tab.items()
            for b, r in blocks.items()
        ]
        return max(cells)

    out = []
    if "unsigned" in ph:
        w, where = worst(ph["unsigned"]["ratio_to_paper"]["model_vs_model"])
        out.append(
            Claim(
                "paper_hypothesis_unsigned",
                "With the unsigned gyroscopic sum (rotor momenta adding), a physical vehicle fitted to Table 1 reproduces "
                f"all 16 Table 1-2 numbers within {100 * (UNSIGNED_WITHIN - 1):.0f}% (Table 2 predicted, not fitted)",
                w <= UNSIGNED_WITHIN,
                f"worst cell {w:.3g}x off ({where}); fit {fits['unsigned']['wall_time_s']:.1f} s",
                {"worst_factor": w, "worst_cell": where},
            )
        )
        mb = ph["unsigned"]["ratio_to_paper"]["multibody"]
        if mb:
            w, where = worst({dt: {"el": tab["el"]} for dt, tab in mb.items()})
            out.append(
                Claim(
                    "paper_hypothesis_multibody_el",
                    "With the unsigned sum, the same vehicle predicts E-L's rows of the multibody tables "
                    f"({', '.join(ms(d) + ' ms' for d in mb)}) within {100 * (UNSIGNED_WITHIN - 1):.0f}%",
                    w <= UNSIGNED_WITHIN,
                    f"worst cell {w:.3g}x off ({where})",
                    {"worst_factor": w, "worst_cell": where},
                )
            )
    if "signed" in ph:
        w, where = worst({"0.01": ph["signed"]["ratio_to_paper"]["model_vs_model"]["0.01"]})
        f = fits["signed"]
        out.append(
            Claim(
                "paper_hypothesis_signed",
                f"With the signed sum (physics), no physical vehicle the same search finds ({f['search']} screened, "
                f"{f['restarts']} local fits) comes within {SIGNED_BEYOND:g}x of all 8 Table 1 numbers",
                w > SIGNED_BEYOND,
                f"best fit's worst cell {w:.3g}x off ({where})",
                {"worst_factor": w, "worst_cell": where},
            )
        )
    return out


def claims(results: dict[str, Any]) -> list[Claim]:
    """Every claim the results allow (parts not run are left out), in the report's order."""
    out = _model_vs_model_claims(results["model_vs_model"])
    if results.get("step_study"):
        out += _step_study_claims(results["step_study"])
    if results.get("multibody"):
        out += _multibody_claims(results["multibody"])
    dev = results.get("rotor_speed_deviation")
    if dev:
        worst = max(dev.values())
        out.append(
            Claim(
                "mujoco_rotor_tracking",
                f"MuJoCo rotors track the commanded speed within {_sci(ROTOR_SPEED_TOLERANCE)} relative over every run",
                worst <= ROTOR_SPEED_TOLERANCE,
                f"worst relative deviation {worst:.2e}",
                {"worst_relative_deviation": worst},
            )
        )
    if results.get("rotor_acceleration"):
        out.append(_rotor_acceleration_claims(results["rotor_acceleration"]))
    if results.get("paper_hypothesis"):
        out += _paper_hypothesis_claims(results["paper_hypothesis"], results["paper_hypothesis_fit"])
    out += control_claims(results.get("control") or {})
    return out
