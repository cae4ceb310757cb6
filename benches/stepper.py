"""The stateful stepper's costs (issue 12's goals; a benchmark, not a test).

    python benches/stepper.py [--quick] [--json benches/stepper.json]

1. B = 1: the cost of one ``Stepper.step(u)`` call from Python (one ``ode3`` step of the
   paper vehicle), through the public method and through the compiled method directly, and
   with ``out=`` (step and read in one call), on the default engine (the fast kernels' lanes
   for ``ne`` and ``rel``; ``ne-quat`` runs on the reference path). Goal: at most 1.5 us.
2. B in {1, 64, 1024, 4096}: stepper steps per second (``step(u, 1, out=q)`` once per step,
   new held speeds each call) against ``Simulator.rollout`` of the same steps with held
   per-trajectory inputs ``(B, N, n_rotors)`` into a reused ``out=`` buffer, side by side on
   the same kernel: the default (fast) one and the reference path. Goal at B = 4096: the
   stepper at least 70 % of the rollout.

Best of several repeats, by wall clock or (``--clock cpu``) by this process's CPU time, which a
machine shared with other jobs disturbs less; the machine and load average are printed.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Any, Callable

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import fastrotor as fr  # noqa: E402

VEH = fr.Vehicle.preset("paper")


def machine() -> dict[str, Any]:
    model = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "load_average": os.getloadavg(),
        "fast_kernel": fr.Simulator(VEH).kernel,
    }


#: "wall" (time.perf_counter) or "cpu" (time.process_time: this process's CPU time over all its
#: threads, which a machine shared with other jobs disturbs less than wall time).
CLOCK = "wall"


def best(fn: Callable[[], None], repeats: int) -> float:
    clock = time.process_time if CLOCK == "cpu" else time.perf_counter
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return min(times)


def call_cost(model: str, calls: int, repeats: int) -> dict[str, float]:
    sim = fr.Simulator(VEH, model=model, scheme="ode3", dt=0.01)
    stepper = sim.stepper(np.zeros(12))
    u = np.full((1, 4), VEH.hover_speed)
    out = np.empty((1, 12))
    core = stepper._core.step

    def public() -> None:
        for _ in range(calls):
            stepper.step(u)

    def compiled() -> None:
        for _ in range(calls):
            core(u)

    def with_out() -> None:
        for _ in range(calls):
            stepper.step(u, 1, out)

    def empty_loop() -> None:
        for _ in range(calls):
            pass

    base = best(empty_loop, repeats)
    return {
        name: (best(fn, repeats) - base) / calls * 1e6
        for name, fn in (("public", public), ("compiled", compiled), ("public_out", with_out))
    }


def throughput(model: str, batch: int, steps: int, repeats: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    u_rows = VEH.hover_speed + rng.uniform(-3.0, 3.0, size=(steps, batch, 4))
    u_held = np.ascontiguousarray(u_rows.transpose(1, 0, 2))
    q0 = np.zeros((batch, 12))
    result: dict[str, float] = {}
    for kernel in ("auto", "reference"):
        sim = fr.Simulator(VEH, model=model, scheme="ode3", dt=0.01, kernel=kernel)
        out = np.empty((batch, steps + 1, 12))
        t = best(lambda sim=sim, out=out: sim.rollout(q0, u_held, out=out), repeats)
        stepper = sim.stepper(q0)
        q = np.empty((batch, 12))
        mask = np.ones(batch, dtype=bool)

        def run(stepper=stepper, q=q, mask=mask) -> None:
            stepper.reset(mask, q0)
            for k in range(steps):
                stepper.step(u_rows[k], 1, q)

        name = "fast" if kernel == "auto" else "reference"
        result[f"rollout_{name}"] = batch * steps / t
        result[f"stepper_{name}"] = batch * steps / best(run, repeats)
        result[f"engine_{name}"] = stepper.kernel  # type: ignore[assignment]
    return result

def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer calls and repeats")
    ap.add_argument("--json", help="write the numbers here")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall", help="time by wall clock or process CPU time")
    args = ap.parse_args()
    global CLOCK
    CLOCK = args.clock
    calls, repeats, steps = (5_000, 3, 20) if args.quick else (50_000, 7, 100)
    info = machine()
    print(
        f"machine: {info['cpu']}, {info['cores']} cores, fast kernel {info['fast_kernel']}, load {info['load_average']}"
    )
    report: dict[str, Any] = {"machine": info, "clock": CLOCK, "call_cost_us": {}, "throughput": {}}
    print(f"clock: {CLOCK}")
    print("\nB = 1, one ode3 step per call (us per call):")
    for model in ("ne", "rel", "ne-quat"):
        c = call_cost(model, calls, repeats)
        report["call_cost_us"][model] = c
        print(
            f"  {model:8s} public {c['public']:.2f}  compiled {c['compiled']:.2f}  public with out= {c['public_out']:.2f}"
        )
    for batch in (1, 64, 1024, 4096):
        print(f"\nB = {batch}, {steps} steps of ode3 (steps/s; stepper / rollout on the same kernel):")
        report["throughput"][str(batch)] = {}
        for model in ("ne", "rel", "ne-quat"):
            r = throughput(model, batch, steps, repeats if batch < 1024 else 3)
            report["throughput"][str(batch)][model] = r
            print(
                f"  {model:8s} fast ({r['engine_fast']}): stepper {r['stepper_fast']:.3g}  rollout {r['rollout_fast']:.3g}"
                f"  -> {r['stepper_fast'] / r['rollout_fast']:.0%};   reference: stepper {r['stepper_reference']:.3g}"
                f"  rollout {r['rollout_reference']:.3g}  -> {r['stepper_reference'] / r['rollout_reference']:.0%}"
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
