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
from .tilt_study import MUJOCO_BRACKET, Searches, run_searches, seeded_bracket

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


class ActuatorTable:
    """The table's computation in its three steps, so that its MuJoCo searches can fly in one
    batch with other MuJoCo searches (:func:`.closed_loop.run_experiments`): :meth:`ne` (the
    Rust plant's batched searches), :meth:`mujoco_searches` (seeded by the N-E margins), then
    :meth:`result` with their results. :func:`actuator_margin_table` runs the three."""

    def __init__(self, quick: bool = True, plants: tuple[str, ...] = ("ne", "mujoco"), rel_tol: float = 0.02) -> None:
        self.plants = tuple(plants)
        self.rel_tol = rel_tol
        self.vehicle, self.helix, self.gains, self.q0, self.duration = scenario_objects(quick, motor=False)
        self.rows: dict[str, dict[str, float | None]] = {label: {} for label, *_ in CASES}
        self.details: dict[str, dict[str, Any]] = {label: {} for label, *_ in CASES}
        self.loops = {}
        for label, tau, ra, lead in CASES:
            veh = self.vehicle.replace(motor=Motor(time_constant=tau)) if tau > 0 else self.vehicle
            for plant in self.plants:
                self.loops[(label, plant)] = scenario_loop(veh, plant, "rel", rotor_acceleration=ra, motor_lead=lead)
        self.steps = next(iter(self.loops.values())).steps_for(self.duration)
        # MuJoCo's hinges always carry the rotor-acceleration reaction: rows that differ only
        # in the Rust plant's switch are one MuJoCo search.
        self._keys = list(dict.fromkeys((tau, lead) for _, tau, _, lead in CASES))
        self._first = {k: next(label for label, tau, _, lead in CASES if (tau, lead) == k) for k in self._keys}
        self.wall_time = 0.0

    def _describe(self, pairs: list[tuple[Any, float]]) -> list[dict[str, Any]]:
        """How each ``(loop, first unstable scale)`` fails, flown side by side."""
        todo = [(lp, u) for lp, u in pairs if math.isfinite(u)]
        jobs = [Job(lp, self.q0, self.helix, _scale(self.gains, "attitude", u)) for lp, u in todo]
        res = iter(run_together(jobs, steps=self.steps))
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

    def ne(self, log: Callable[[str], None] | None = None) -> None:
        """The N-E plant's rows (Rust batched searches) and how each first unstable scale fails."""
        if "ne" not in self.plants:
            return
        tic = time.perf_counter()
        pairs = []
        for label, *_ in CASES:
            loop = self.loops[(label, "ne")]
            m = loop.margin(self.q0, self.helix, self.gains, steps=self.steps, rel_tol=self.rel_tol)
            self.rows[label]["ne"] = m.margin
            pairs.append((loop, m.unstable))
        for (label, *_), d in zip(CASES, self._describe(pairs)):
            self.details[label]["ne"] = d
        self.wall_time += time.perf_counter() - tic
        if log:
            log("[actuators] N-E: " + ", ".join(f"{k} {v['ne']:.3g}" for k, v in self.rows.items()))

    def mujoco_searches(self) -> Searches | None:
        """The MuJoCo searches, one per distinct (motor, lead), started around the N-E margins
        (same actuator) when N-E was run; None without MuJoCo."""
        if "mujoco" not in self.plants or not mujoco_available():
            return None
        loops = [self.loops[(self._first[k], "mujoco")] for k in self._keys]
        return Searches(
            lambda i, s: Job(loops[i], self.q0, self.helix, _scale(self.gains, "attitude", s)),
            [seeded_bracket(self.rows[self._first[k]].get("ne")) for k in self._keys],
            [self.steps] * len(self._keys),
            [self.rel_tol] * len(self._keys),
        )

    def result(
        self, found: list[dict[str, Any]] | None = None, log: Callable[[str], None] | None = None
    ) -> dict[str, Any]:
        """The table (:func:`actuator_margin_table`), given the results of
        :meth:`mujoco_searches` (None: MuJoCo not run or not installed)."""
        if "mujoco" in self.plants:
            if found is None:
                for label in self.rows:
                    self.rows[label]["mujoco"] = None
            else:
                tic = time.perf_counter()
                how = self._describe(
                    [(self.loops[(self._first[k], "mujoco")], f["unstable"]) for k, f in zip(self._keys, found)]
                )
                for label, tau, _, lead in CASES:
                    k = self._keys.index((tau, lead))
                    self.rows[label]["mujoco"], self.details[label]["mujoco"] = found[k]["margin"], how[k]
                self.wall_time += time.perf_counter() - tic
                if log:
                    log("[actuators] MuJoCo: " + ", ".join(f"{k} {v['mujoco']:.3g}" for k, v in self.rows.items()))
        return {
            "rows": self.rows,
            "details": self.details,
            "plants": list(self.plants),
            "duration": self.duration,
            "rel_tol": self.rel_tol,
            "lead": LEAD,
            "mujoco_bracket": list(MUJOCO_BRACKET),
            "wall_time": self.wall_time,
        }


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
    table = ActuatorTable(quick, plants, rel_tol)
    table.ne(log)
    searches = table.mujoco_searches()
    found = None
    if searches is not None:
        tic = time.perf_counter()
        (found,) = run_searches([searches], log)
        table.wall_time += time.perf_counter() - tic
    return table.result(found, log)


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
