"""Environment steps per second with random actions (issue 12's RL benchmark; not a test).

    python benches/rl.py [--quick] [--parts] [--rounds K] [--json benches/rl.json]

fastrotor: ``fastrotor.envs.HoverVectorEnv`` (``ne-quat``, ``ode3``, dt = 10 ms, rotor-speed
actions) at B in {1, 64, 1024, 8192}, every vehicle in one Rust call per step; env steps/s is
``B x steps / wall time`` including the action mapping, observation, reward and flags (the Rust
env kernel) and the autoreset (NumPy, for the reset rows), best of a few repeats. Peers, side by side in the same run where they import: gym-pybullet-drones'
``HoverAviary`` (one vehicle per env: its rate at B = 1 is its rate at any B, B envs being B
processes or B sequential steps) and crazyflow's batched ``DroneReachPos-v0`` (JAX on the CPU,
through gymnasium's ``JaxToNumpy`` wrapper so that both take and return NumPy arrays, as a
NumPy policy would; its step is compiled before timing and each timed step waits for the
result) at every B; a peer that does not import is skipped with a message saying why. The
table prints fastrotor's rate over each peer's at each B (issue 12's goal at B = 1024: at least
10x crazyflow, 100x gym-pybullet-drones). ``--parts`` also prints where an env step's time
goes at B = 1024 (wall time per step: the stepper's Rust call, the kernel's action mapping, the
autoreset of the ended rows, the frame readout, the kernel's observation, reward and flags, the
rest of ``step``). ``--rounds K`` then alternates fastrotor and crazyflow at B = 1024 K times
(each the best of a few repeats) and prints the median ratio with its range: this VM's speed
swings within seconds, and one pair of runs can land on either side of a 10x goal.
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

BATCHES = (1, 64, 1024, 8192)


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
    return {"cpu": model, "cores": os.cpu_count(), "load_average": os.getloadavg()}


def fastrotor_rate(batch: int, steps: int, repeats: int) -> float:
    from fastrotor.envs import HoverVectorEnv

    env = HoverVectorEnv(batch)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, batch, env.engine.action_size)).astype(np.float32)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            env.step(actions[k])
        best = min(best, time.perf_counter() - t0)
    return batch * steps / best


def fastrotor_parts(batch: int, steps: int) -> dict[str, float]:
    """Wall time (us) per env step of each part of ``HoverVectorEnv.step`` (the same calls in
    the same order as ``step``, each timed): the stepper's Rust call, the rest of ``advance``
    (the kernel's action mapping, the motor readout, the step counter), the autoreset (NumPy,
    reset rows only), the frame readout, the kernel's evaluation (observation, reward, flags;
    the rest of ``observe``) and the rest of ``step``."""
    from fastrotor.envs import HoverVectorEnv

    env = HoverVectorEnv(batch)
    env.reset(seed=0)
    e = env.engine
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, batch, env.engine.action_size)).astype(np.float32)
    part = dict.fromkeys(("stepper", "actions", "autoreset", "frame", "evaluate", "rest"), 0.0)
    clock = time.perf_counter

    def timed(name: str, call: Callable[..., Any]) -> Callable[..., Any]:
        def run(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            out = call(*args, **kwargs)
            part[name] += clock() - t0
            return out

        return run

    e.stepper.step = timed("stepper", e.stepper.step)  # type: ignore[method-assign]
    e.read_frame = timed("frame", e.read_frame)  # type: ignore[method-assign]
    resets = 0
    for k in range(steps):
        t0 = clock()
        e.advance(actions[k])
        t1 = clock()
        done = env._autoreset
        resetting = bool(done.any())
        if resetting:
            e.reset(done, env.np_random)
            resets += int(done.sum())
        t2 = clock()
        e.observe(done if resetting else None)
        t3 = clock()
        reward, terminated, truncated = e.outcome()
        env._autoreset = terminated | truncated
        t4 = clock()
        part["actions"] += t1 - t0
        part["autoreset"] += t2 - t1
        part["evaluate"] += t3 - t2
        part["rest"] += t4 - t3
    part["actions"] -= part["stepper"]
    part["evaluate"] -= part["frame"]
    out = {name: 1e6 * total / steps for name, total in part.items()}
    out["reset rows per step"] = resets / steps
    return out


def pybullet_drones_rate(steps: int) -> float:
    from gym_pybullet_drones.envs.HoverAviary import HoverAviary

    env = HoverAviary()
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - t0)


def crazyflow_rate(batch: int, steps: int, repeats: int) -> float:
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import crazyflow  # noqa: F401  (registers its environments; the import is checked first)
    import gymnasium
    from gymnasium.wrappers.vector import JaxToNumpy

    # Its batched position-reaching task (JAX on the CPU).
    try:
        env = gymnasium.make_vec("DroneReachPos-v0", num_envs=batch, device="cpu")
    except TypeError:  # versions without the device argument (JAX_PLATFORMS=cpu then decides)
        env = gymnasium.make_vec("DroneReachPos-v0", num_envs=batch)
    env = JaxToNumpy(env)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = tuple(env.action_space.shape or ())
    actions = rng.uniform(-1, 1, (steps,) + shape).astype(np.float32)
    for k in range(3):
        env.step(actions[k])  # compile
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            obs = env.step(actions[k])[0]
        np.asarray(obs)
        best = min(best, time.perf_counter() - t0)
    env.close()
    return batch * steps / best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--parts", action="store_true", help="where an env step's time goes at B = 1024")
    ap.add_argument("--rounds", type=int, default=0, help="alternating fastrotor / crazyflow rounds at B = 1024")
    ap.add_argument("--json")
    args = ap.parse_args()
    repeats = 2 if args.quick else 5
    info = machine()
    print(f"machine: {info['cpu']}, {info['cores']} cores, load {info['load_average']}")
    report: dict[str, Any] = {"machine": info, "fastrotor": {}, "peers": {}}
    print("\nfastrotor HoverVectorEnv (ne-quat, ode3, 10 ms), random actions:")
    for batch in BATCHES:
        steps = max(20, min(2000, 200_000 // batch)) // (4 if args.quick else 1)
        rate = fastrotor_rate(batch, steps, repeats)
        report["fastrotor"][batch] = rate
        print(f"  B = {batch:5d}: {rate:12.4g} env steps/s")
    if args.parts:
        parts = fastrotor_parts(1024, 100 if args.quick else 400)
        report["fastrotor_parts_us"] = parts
        rows = parts.pop("reset rows per step")
        print("\n  B = 1024, us per env step: " + ", ".join(f"{k} {v:.0f}" for k, v in parts.items()))
        print(f"  (total {sum(parts.values()):.0f} us; {rows:.1f} rows reset per step)")
    print("\npeers (env steps/s; fastrotor's rate over the peer's in brackets):")
    peers: dict[str, Callable[[int], float]] = {
        "gym-pybullet-drones HoverAviary": lambda batch: pybullet_drones_rate(500),
        "crazyflow DroneReachPos-v0": lambda batch: crazyflow_rate(
            batch, max(10, min(200, 20_000 // batch)) // (2 if args.quick else 1), repeats
        ),
    }
    for name, run in peers.items():
        report["peers"][name] = {}
        single = None
        for batch in BATCHES:
            try:
                # One vehicle per env: gym-pybullet-drones' rate is measured once (B = 1).
                rate = single if single is not None else run(batch)
                if name.startswith("gym-pybullet"):
                    single = rate
            except Exception as e:  # a peer that does not install or import is reported, not fatal
                print(f"  {name}: skipped ({type(e).__name__}: {e})")
                report["peers"][name] = f"skipped: {type(e).__name__}: {e}"
                break
            ratio = report["fastrotor"][batch] / rate
            print(f"  {name}, B = {batch:5d}: {rate:12.4g} env steps/s  [fastrotor {ratio:8.3g}x]")
            report["peers"][name][batch] = rate
    if args.rounds:
        ratios = []
        for _ in range(args.rounds):
            ours = fastrotor_rate(1024, 200, repeats)
            theirs = crazyflow_rate(1024, 20, repeats)
            ratios.append(ours / theirs)
            print(
                f"  B = 1024 round: fastrotor {ours:.4g}, crazyflow {theirs:.4g} -> {ours / theirs:.2f}x"
                f" (load {os.getloadavg()[0]:.1f})"
            )
        report["rounds_1024"] = ratios
        print(
            f"  B = 1024 over {args.rounds} alternating rounds: median {np.median(ratios):.2f}x"
            f" (min {min(ratios):.2f}x, max {max(ratios):.2f}x)"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
