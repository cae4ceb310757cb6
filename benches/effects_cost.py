"""Issue 10's cost goal: a compute-bound step with every effect of docs/design.md section 7 on,
against the ideal step, on the fast kernels, side by side in one process (a benchmark, not a test).

    python benches/effects_cost.py [--batch 1024] [--steps 1000] [--repeats 7] [--clock cpu]

Each model: ``record="final"``, ``ode4``, dt = 10 ms, the paper's sinusoidal inputs; effects =
a 30 ms first-order motor, linear, parasitic and rotor drag, and a sinusoidal wind ("all"), and
the same drag and wind without the motors ("drag"). Goal: at most 1.3x the ideal step. The
runs of a model are interleaved (ideal, all, drag, ideal, ...) and each keeps its best of
``--repeats``, by wall clock or (``--clock cpu``) by this process's CPU time on one thread,
which a machine shared with other jobs disturbs less; prints the load average before and
after. The arithmetic alone of the effects step is ``cargo bench --bench flops``'s count.
"""

from __future__ import annotations

import argparse
import os
import time
from functools import partial
from typing import Callable

import numpy as np

import fastrotor as fr


def interleaved(runs: dict[str, Callable[[], object]], repeats: int, clock: Callable[[], float]) -> dict[str, float]:
    """The best time of each run, the runs taken in turn ``repeats`` times (after one warm-up)."""
    best = {k: float("inf") for k in runs}
    for f in runs.values():
        f()
    for _ in range(repeats):
        for k, f in runs.items():
            t = clock()
            f()
            best[k] = min(best[k], clock() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument(
        "--clock", choices=("wall", "cpu"), default="wall", help="wall clock, or process CPU time on one thread"
    )
    args = ap.parse_args()
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    threads = 1 if args.clock == "cpu" else None
    base = fr.Vehicle.preset("paper")
    drag = fr.Drag(linear=(0.25, 0.25, 0.25), parasitic=(0.1, 0.1, 0.2), rotor=(1e-4, 1e-4))
    fx = base.replace(motor=fr.Motor(time_constant=0.03, speed_min=0.0, speed_max=900.0), drag=drag)
    drag_only = base.replace(drag=drag)
    q0 = np.zeros((args.batch, 12))
    q0[:, 3:6] = np.random.default_rng(0).normal(0.0, 0.1, (args.batch, 3))
    u = fr.Sinusoid.paper()
    wind = fr.Sinusoid(offset=[1.0, 0.5, 0.0], amplitude=[0.5, 0.5, 0.1], omega=[1.0, 1.3, 0.7], phase=[0, 0, 0])
    print(f"load {os.getloadavg()}, B = {args.batch}, N = {args.steps}, ode4, record final, clock {args.clock}")
    for m in fr.MODELS + ("ne-quat",):
        ideal = fr.Simulator(base, model=m, scheme="ode4", dt=0.01, record="final")
        eff = fr.Simulator(fx, model=m, scheme="ode4", dt=0.01, record="final")
        dr = fr.Simulator(drag_only, model=m, scheme="ode4", dt=0.01, record="final")
        t = interleaved(
            {
                "ideal": partial(ideal.rollout, q0, u, steps=args.steps, threads=threads),
                "all": partial(eff.rollout, q0, u, steps=args.steps, wind=wind, threads=threads),
                "drag": partial(dr.rollout, q0, u, steps=args.steps, wind=wind, threads=threads),
            },
            args.repeats,
            clock,
        )
        t0, t1, t2 = t["ideal"], t["all"], t["drag"]
        print(
            f"{m:8s} ideal {t0 * 1e3:8.2f} ms  all {t1 * 1e3:8.2f} ms  drag {t2 * 1e3:8.2f} ms"
            f"  all / ideal {t1 / t0:.2f}x  drag / ideal {t2 / t0:.2f}x"
        )
    print(f"load {os.getloadavg()}")


if __name__ == "__main__":
    main()
