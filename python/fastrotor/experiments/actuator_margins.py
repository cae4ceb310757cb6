"""All-gain stability margins of the section 4.3 controller with actuator dynamics (issue 10).

Question: is the gap between the margins on the N-E plant (about 33) and on MuJoCo (about 1.2)
made by MuJoCo's rotor servo, whose every new command becomes a rotor-speed step within a
fraction of a millisecond and kicks the frame in yaw through the rotor-acceleration reaction
``Jr u_dot``, which the N-E plant with ideal rotor speeds never sees?

Rows (:data:`CASES`), each on the N-E plant and on MuJoCo, the nominal helix of
:data:`~.scenario.CONTROL_SCENARIO`, r-E-L compensation, all attitude gains scaled together:

- ``ideal``: today's actuators (N-E: ideal speeds, no rotor-acceleration torque; MuJoCo: its
  rotor servo, a double pole at -1/h with the MuJoCo step h = 1 ms);
- ``servo + Jr u_dot``: MuJoCo's servo as always, and the N-E plant's rotor-acceleration torque
  on (with ideal speeds held over a period it is zero within every step);
- ``tau_m = 20, 40, 70 ms``: first-order motors on both plants (the MuJoCo servos track the
  motor state), rotor-acceleration torque on;
- ``+ lead``: the same motors with the controller's motor lead
  (:class:`~fastrotor.control.ClosedLoop` ``motor_lead`` = :data:`LEAD` ``tau_m``: the motor
  made to follow the allocated speeds with that time constant).

Besides each margin, ``details[label][plant]`` records how the first unstable scale fails
(status, time, saturated samples; on MuJoCo the worst rotor-speed deviation), which is what
explains a row. :func:`actuator_margin_table` computes them; :func:`format_table` writes a
markdown table.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

from ..control import Job, run_together
from ..control.loop import _scale
from ..vehicle import Motor
from .closed_loop import mujoco_available, scenario_loop, scenario_objects

#: The motor lead's time constant in the ``+ lead`` rows, as a fraction of the motor's: the
#: motor made twice as fast (a stronger lead saturates the rotors sooner: at tau_m = 40 ms a
#: 10 ms lead lowers the N-E margin from 22.5 to 13.6, a 20 ms lead raises it to 26.5).
LEAD = 0.5
#: (label, motor time constant s, rotor-acceleration torque on the Rust plant, motor lead s).
CASES: tuple[tuple[str, float, bool, float | None], ...] = (
    ("ideal", 0.0, False, None),
    ("servo + Jr u_dot", 0.0, True, None),
    ("tau_m = 20 ms", 0.020, True, None),
    ("tau_m = 40 ms", 0.040, True, None),
    ("tau_m = 70 ms", 0.070, True, None),
    ("tau_m = 20 ms + lead", 0.020, True, LEAD * 0.020),
    ("tau_m = 40 ms + lead", 0.040, True, LEAD * 0.040),
    ("tau_m = 70 ms + lead", 0.070, True, LEAD * 0.070),
)


def actuator_margin_table(
    quick: bool = True,
    plants: tuple[str, ...] = ("ne", "mujoco"),
    rel_tol: float = 0.02,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The margins ``rows[label][plant]`` (all attitude gains) and ``details[label][plant]``
    (the first unstable scale and how it fails), with the scenario and the wall time. N-E: the
    Rust plant's batched searches; MuJoCo: every row's search at once, side by side
    (:func:`.tilt_study.parallel_margins`, bracket :data:`.tilt_study.MUJOCO_BRACKET`; the
    copies differ in their motor and controller). MuJoCo is skipped (``None``) when it is not
    installed."""
    from .tilt_study import MUJOCO_BRACKET, parallel_margins, seeded_bracket

    say = log or (lambda _s: None)
    vehicle, helix, gains, q0, duration = scenario_objects(quick, motor=False)
    rows: dict[str, dict[str, float | None]] = {label: {} for label, *_ in CASES}
    details: dict[str, dict[str, Any]] = {label: {} for label, *_ in CASES}
    tic = time.perf_counter()
    loops = {}
    for label, tau, ra, lead in CASES:
        veh = vehicle.replace(motor=Motor(time_constant=tau)) if tau > 0 else vehicle
        for plant in plants:
            loops[(label, plant)] = scenario_loop(veh, plant, "rel", rotor_acceleration=ra, motor_lead=lead)
    steps = next(iter(loops.values())).steps_for(duration)

    def describe(pairs: list[tuple[Any, float]]) -> list[dict[str, Any]]:
        """How each ``(loop, first unstable scale)`` fails, flown side by side."""
        todo = [(lp, u) for lp, u in pairs if math.isfinite(u)]
        res = iter(run_together([Job(lp, q0, helix, _scale(gains, "attitude", u)) for lp, u in todo], steps=steps))
        out: list[dict[str, Any]] = []
        for _lp, u in pairs:
            if not math.isfinite(u):
                out.append({"unstable_scale": None})
                continue
            fail = next(res)
            out.append(
                {
                    "unstable_scale": u,
                    "status": fail.status,
                    "violation_time": fail.violation_time,
                    "saturated_samples": fail.saturated_samples,
                    "max_rotor_speed_deviation": fail.extra.get("max_rotor_speed_deviation"),
                }
            )
        return out

    if "ne" in plants:
        pairs = []
        for label, *_ in CASES:
            loop = loops[(label, "ne")]
            m = loop.margin(q0, helix, gains, steps=steps, rel_tol=rel_tol)
            rows[label]["ne"] = m.margin
            pairs.append((loop, m.unstable))
        for (label, *_), d in zip(CASES, describe(pairs)):
            details[label]["ne"] = d
        say("[actuators] N-E: " + ", ".join(f"{k} {v['ne']:.3g}" for k, v in rows.items()))
    if "mujoco" in plants:
        if not mujoco_available():
            for label in rows:
                rows[label]["mujoco"] = None
        else:
            # MuJoCo's hinges always carry the rotor-acceleration reaction: rows that differ
            # only in the Rust plant's switch are one MuJoCo search.
            keys = list(dict.fromkeys((tau, lead) for _, tau, _, lead in CASES))
            first = {k: next(label for label, tau, _, lead in CASES if (tau, lead) == k) for k in keys}
            # Started around the N-E margins (same actuator), when N-E was run.
            found = parallel_margins(
                lambda i, s: Job(loops[(first[keys[i]], "mujoco")], q0, helix, _scale(gains, "attitude", s)),
                len(keys),
                steps,
                [seeded_bracket(rows[first[k]].get("ne")) for k in keys],
                rel_tol,
                say,
            )
            how = describe([(loops[(first[k], "mujoco")], f["unstable"]) for k, f in zip(keys, found)])
            for label, tau, _, lead in CASES:
                k = keys.index((tau, lead))
                rows[label]["mujoco"], details[label]["mujoco"] = found[k]["margin"], how[k]
            say("[actuators] MuJoCo: " + ", ".join(f"{k} {v['mujoco']:.3g}" for k, v in rows.items()))
    return {
        "rows": rows,
        "details": details,
        "plants": list(plants),
        "duration": duration,
        "rel_tol": rel_tol,
        "lead": LEAD,
        "mujoco_bracket": list(MUJOCO_BRACKET),
        "wall_time": time.perf_counter() - tic,
    }


def format_table(result: dict[str, Any]) -> str:
    """A markdown table of :func:`actuator_margin_table`'s margins."""
    plants = result["plants"]
    lines = [
        "| actuators | " + " | ".join(f"margin ({p})" for p in plants) + " |",
        "|---|" + "---|" * len(plants),
    ]
    for label, row in result["rows"].items():
        cells = ["-" if row[p] is None else f"{row[p]:.3g}" for p in plants]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    import sys

    res = actuator_margin_table(quick="--full" not in sys.argv, log=print)
    print(format_table(res))
    print(f"wall time {res['wall_time']:.1f} s, duration {res['duration']} s, rel_tol {res['rel_tol']}")
