"""The exact Jacobians' cost (crates/dynamics/src/jacobian.rs), side by side in one process with
the f64 evaluation of the same model at the same states, so that the ratio is comparable between
runs on a shared machine (docs/design.md section 8).

    python benches/jacobian.py [--batch 4096] [--repeat 7]

Rows: model x map (continuous ``sim.jacobian``, one ``ode4`` step ``sim.step_jacobian``) x
vehicle (the paper quadrotor ideal, and with a first-order motor and drag: z = [q, u_r],
``nz = 16``). Columns: microseconds per point (best of ``--repeat`` batched calls of ``--batch``
random states, every core; rayon, GIL released), and that time over the f64 path's at the same
points (``sim.derivative`` for the continuous map, a one-step ``sim.rollout`` for the step):
one Jacobian costs ``nz + n`` dual evaluations of that path plus the f64 value.
"""

from __future__ import annotations

import argparse
import os
import time
from functools import partial
from typing import Any, Callable

import numpy as np

import fastrotor as fr


def best(fn: Callable[[], Any], repeat: int) -> float:
    fn()  # warm up (thread pool, caches)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    paper = fr.Vehicle.preset("paper")
    effects = paper.replace(
        motor=fr.Motor(time_constant=0.03, speed_max=1000.0),
        drag=fr.Drag(linear=(0.25, 0.25, 0.25), parasitic=(0.02, 0.02, 0.03), rotor=(2e-5, 1e-5)),
    )
    b = args.batch
    q = np.zeros((b, 12))
    q[:, 0:3] = rng.uniform(-1, 1, (b, 3))
    q[:, 3:6] = rng.uniform(-0.6, 0.6, (b, 3))
    q[:, 6:12] = rng.uniform(-1, 1, (b, 6))
    u = paper.hover_speed * rng.uniform(0.8, 1.2, (b, 4))
    print(f"load average {os.getloadavg()}, {os.cpu_count()} cores; batch {b}, best of {args.repeat}")
    print(f"{'model':>8} {'vehicle':>8} {'map':>10} {'us/point':>9} {'f64 us/pt':>9} {'ratio':>7}")
    for model in ("ne", "el", "rel", "ne-quat"):
        for label, veh in (("ideal", paper), ("effects", effects)):
            sim = fr.Simulator(veh, model=model, scheme="ode4", dt=0.01)
            speeds = None if veh.motor.is_ideal else u
            for kind in ("continuous", "step"):
                if kind == "step" and model == "ne-quat" and label == "effects":
                    continue  # not built (as rollouts)
                if kind == "continuous":
                    jac = partial(sim.jacobian, q, u, rotor_speeds=speeds)
                    ref = partial(sim.derivative, q, u, rotor_speeds=speeds)
                else:
                    jac = partial(sim.step_jacobian, q, u, rotor_speeds=speeds)
                    ref = partial(sim.rollout, q, u[:, None, :], steps=1)
                tj, tr = best(jac, args.repeat), best(ref, args.repeat)
                print(f"{model:>8} {label:>8} {kind:>10} {tj / b * 1e6:9.3f} {tr / b * 1e6:9.3f} {tj / tr:7.1f}")


if __name__ == "__main__":
    main()
