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
  (:class:`~fastrotor.control.ClosedLoop` ``motor_lead`` = :data:`LEAD` s: the motor made to
  follow the allocated speeds with that time constant).

Besides each margin, ``details[label][plant]`` records how the first unstable scale fails
(status, time, saturated samples; on MuJoCo the worst rotor-speed deviation), which is what
explains a row. :func:`actuator_margin_table` computes them; :func:`format_table` writes a
markdown table.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

from ..control.loop import _scale
from ..vehicle import Motor
from .closed_loop import mujoco_available, scenario_loop, scenario_objects

#: The motor lead's time constant in the ``+ lead`` rows, s.
LEAD = 0.01
#: (label, motor time constant s, rotor-acceleration torque on the Rust plant, motor lead s).
CASES: tuple[tuple[str, float, bool, float | None], ...] = (
    ("ideal", 0.0, False, None),
    ("servo + Jr u_dot", 0.0, True, None),
    ("tau_m = 20 ms", 0.020, True, None),
    ("tau_m = 40 ms", 0.040, True, None),
    ("tau_m = 70 ms", 0.070, True, None),
    ("tau_m = 20 ms + lead", 0.020, True, LEAD),
    ("tau_m = 40 ms + lead", 0.040, True, LEAD),
    ("tau_m = 70 ms + lead", 0.070, True, LEAD),
)


def actuator_margin_table(
    quick: bool = True,
    plants: tuple[str, ...] = ("ne", "mujoco"),
    rel_tol: float = 0.02,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The margins ``rows[label][plant]`` (all attitude gains) and ``details[label][plant]``
    (the first unstable scale and how it fails), with the scenario and the wall time. MuJoCo
    is skipped (``None``) when it is not installed."""
    say = log or (lambda _s: None)
    vehicle, helix, gains, q0, duration = scenario_objects(quick, motor=False)
    rows: dict[str, dict[str, float | None]] = {}
    details: dict[str, dict[str, Any]] = {}
    tic = time.perf_counter()
    for label, tau, ra, lead in CASES:
        veh = vehicle.replace(motor=Motor(time_constant=tau)) if tau > 0 else vehicle
        rows[label], details[label] = {}, {}
        for plant in plants:
            if plant == "mujoco" and not mujoco_available():
                rows[label][plant] = None
                continue
            loop = scenario_loop(veh, plant, "rel", rotor_acceleration=ra, motor_lead=lead)
            steps = loop.steps_for(duration)
            m = loop.margin(q0, helix, gains, steps=steps, rel_tol=rel_tol)
            rows[label][plant] = m.margin
            details[label][plant] = {"unstable_scale": None}
            if math.isfinite(m.unstable):
                fail = loop.run(q0, helix, _scale(gains, "attitude", m.unstable), steps=steps, record_every=None)
                details[label][plant] = {
                    "unstable_scale": m.unstable,
                    "status": fail.status,
                    "violation_time": fail.violation_time,
                    "saturated_samples": fail.saturated_samples,
                    "max_rotor_speed_deviation": fail.extra.get("max_rotor_speed_deviation"),
                }
        say(f"[actuators] {label}: " + ", ".join(f"{p} {rows[label][p]}" for p in plants))
    return {
        "rows": rows,
        "details": details,
        "plants": list(plants),
        "duration": duration,
        "rel_tol": rel_tol,
        "lead": LEAD,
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
