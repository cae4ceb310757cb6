"""The stateful stepper's costs (issue 12's goals; a benchmark, not a test).

    python benches/stepper.py [--quick] [--json benches/stepper.json]

1. B = 1: the cost of one ``Stepper.step(u)`` call from Python (one ``ode3`` step of the
   paper vehicle), through the public method and through the compiled method directly, with
   ``out=`` (step and read in one call), and of ``frame(out)`` alone, on the default engine
   (the fast kernels' lanes for every model). Goal: at most 1.5 us.
2. B in {1, 64, 1024, 4096}: stepper steps per second (``step(u, 1, out=q)`` once per step,
   new held speeds each call) against ``Simulator.rollout`` of the same steps with held
   per-trajectory inputs ``(B, N, n_rotors)`` into a reused ``out=`` buffer, side by side on
   the same kernel: the default (fast) one and the reference path; and, on the fast kernel,
   the loop of an RL environment: ``step(u)`` then ``frame(out)`` (no ``q``: for ``ne-quat``
   no Euler angles at all). Goal at B = 4096: the stepper at least 70 % of the rollout.
3. B = 4096: ``reset`` of 1 % of the trajectories (a vector env's autoreset) against a reset
   of all of them.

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

    frame = np.empty((1, 18))

    def read_frame() -> None:
        for _ in range(calls):
            stepper.frame(frame)

    def empty_loop() -> None:
        for _ in range(calls):
            pass

    base = best(empty_loop, repeats)
    return {
        name: (best(fn, repeats) - base) / calls * 1e6
        for name, fn in (("public", public), ("compiled", compiled), ("public_out", with_out), ("frame", read_frame))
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
        if kernel == "auto":
            frame = np.empty((batch, 18))

            def env_loop(stepper=stepper, frame=frame, mask=mask) -> None:
                stepper.reset(mask, q0)
                for k in range(steps):
                    stepper.step(u_rows[k])
                    stepper.frame(frame)

            result["stepper_frame_fast"] = batch * steps / best(env_loop, repeats)
    return result


def reset_cost(model: str, batch: int, repeats: int) -> dict[str, float]:
    """Seconds per ``reset`` of 1 % of the trajectories and of all of them (the default engine)."""
    sim = fr.Simulator(VEH, model=model, scheme="ode3", dt=0.01)
    q0 = np.zeros((batch, 12))
    stepper = sim.stepper(q0)
    few = np.zeros(batch, dtype=bool)
    few[::100] = True
    every = np.ones(batch, dtype=bool)
    calls = 200
    out = {}
    for name, mask in (("reset_1pct", few), ("reset_all", every)):
        out[name] = best(lambda mask=mask: [stepper.reset(mask, q0) for _ in range(calls)], repeats) / calls * 1e6
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer calls and repeats")
    ap.add_argument("--json", help="write the numbers here")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall", help="time by wall clock or process CPU time")
    ap.add_argument("--batches", default="1,64,1024,4096", help="batch sizes of section 2 (comma-separated)")
    ap.add_argument("--models", default="ne,rel,ne-quat", help="models (comma-separated)")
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
    for model in args.models.split(","):
        c = call_cost(model, calls, repeats)
        report["call_cost_us"][model] = c
        print(
            f"  {model:8s} public {c['public']:.2f}  compiled {c['compiled']:.2f}  public with out= {c['public_out']:.2f}"
            f"  frame(out) {c['frame']:.2f}"
        )
    for batch in (int(b) for b in args.batches.split(",")):
        print(f"\nB = {batch}, {steps} steps of ode3 (steps/s; stepper / rollout on the same kernel):")
        report["throughput"][str(batch)] = {}
        for model in args.models.split(","):
            r = throughput(model, batch, steps, repeats if batch < 1024 else 3)
            report["throughput"][str(batch)][model] = r
            print(
                f"  {model:8s} fast ({r['engine_fast']}): stepper {r['stepper_fast']:.3g}  rollout {r['rollout_fast']:.3g}"
                f"  -> {r['stepper_fast'] / r['rollout_fast']:.0%};   reference: stepper {r['stepper_reference']:.3g}"
                f"  rollout {r['rollout_reference']:.3g}  -> {r['stepper_reference'] / r['rollout_reference']:.0%}"
                f";   step + frame (fast) {r['stepper_frame_fast']:.3g} -> {r['stepper_frame_fast'] / r['rollout_fast']:.0%}"
            )
    print("\nB = 4096, reset (us per call, default engine):")
    report["reset_us"] = {}
    for model in args.models.split(","):
        r = reset_cost(model, 4096, repeats)
        report["reset_us"][model] = r
        print(f"  {model:8s} 1 % of the rows {r['reset_1pct']:.1f}  all rows {r['reset_all']:.1f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
