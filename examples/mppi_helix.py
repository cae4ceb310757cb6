"""Track the helix with sampling MPC (MPPI) on the Newton-Euler plant.

    python examples/mppi_helix.py [--samples 1024] [--horizon 50] [--duration 8] [--seed 0] [--out mppi_helix.png] [--profile]

The controller (:class:`fastrotor.control.MPPI`) predicts with N-E (ode3, 20 ms steps): every
20 ms it samples ``samples`` input sequences of ``horizon`` steps around its shifted plan and
scores them with one batched cost rollout in Rust (:class:`fastrotor.QuadraticCost` on the
helix's reference states over the horizon: position, attitude, velocity and angle rates, plus
the rotor speeds' deviation from hover). The plant is N-E too (ode4, 5 ms steps, the command
held over the 4 steps of a control period) started 0.3 m off the helix. Prints the position
tracking RMSE after the first 2 s, the control rate reached (MPPI steps per second of wall
time; real time needs 50 Hz) and the machine load; plots x-y and z against the reference.
``--profile`` also prints where the controller's time goes (cProfile of the MPPI steps: the
cost rollout in Rust, the noise draw, the in-place arithmetic, the softmin average).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import time

import numpy as np

import fastrotor as fr

CONTROL_DT = 0.02
PLANT_SUBSTEPS = 4
Q = np.array([40.0, 40.0, 40.0, 2.0, 2.0, 2.0, 4.0, 4.0, 4.0, 0.2, 0.2, 0.2])
R = np.full(4, 2e-4)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--horizon", type=int, default=50)
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--temperature", type=float, default=1.0)
    ap.add_argument("--sigma", type=float, default=8.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="plot here (needs matplotlib)")
    ap.add_argument("--profile", action="store_true", help="print a cProfile of the MPPI steps")
    args = ap.parse_args()

    vehicle = fr.Vehicle.preset("paper")
    helix = fr.control.Helix(radius=2.0, rate=0.8, climb=0.2, start=(0.0, 0.0, 1.0), yaw="held")
    steps = round(args.duration / CONTROL_DT)
    h = args.horizon
    t_ref = np.arange(steps + h + 1) * CONTROL_DT
    reference = np.array([fr.control.reference_state(helix, vehicle, t=t) for t in t_ref])

    model = fr.Simulator(vehicle, model="ne", scheme="ode3", dt=CONTROL_DT)
    cost = fr.QuadraticCost(Q, R, reference[: h + 1])
    mppi = fr.control.MPPI(
        model, h, args.samples, cost, sigma=args.sigma, temperature=args.temperature, seed=args.seed
    )
    plant = fr.Simulator(vehicle, model="ne", scheme="ode4", dt=CONTROL_DT / PLANT_SUBSTEPS)
    q0 = reference[0].copy()
    q0[:3] += [0.3, -0.2, 0.1]
    stepper = plant.stepper(q0)
    q = np.empty((1, 12))
    stepper.read_q(q)
    path = [q[0].copy()]
    spent = 0.0
    profile = cProfile.Profile() if args.profile else None
    for k in range(steps):
        t0 = time.perf_counter()
        if profile is not None:
            profile.enable()
        u = mppi.step(q[0], reference[k : k + h + 1])
        if profile is not None:
            profile.disable()
        spent += time.perf_counter() - t0
        stepper.step(u[None, :], PLANT_SUBSTEPS, out=q)
        if stepper.status[0] != fr.Stepper.OK:
            raise SystemExit(f"the plant stopped at step {k}: status {stepper.status[0]}")
        path.append(q[0].copy())
    path_a = np.array(path)
    settle = round(2.0 / CONTROL_DT)
    err = path_a[settle:, :3] - reference[settle : steps + 1, :3]
    rmse = float(np.sqrt((err**2).sum(axis=1).mean()))
    rate = steps / spent
    print(
        f"MPPI K={args.samples} horizon={h} ({h * CONTROL_DT:.2f} s), {steps} control steps of {CONTROL_DT * 1e3:.0f} ms"
    )
    print(f"position RMSE after 2 s: {rmse * 100:.2f} cm (max {np.linalg.norm(err, axis=1).max() * 100:.2f} cm)")
    print(
        f"control rate: {rate:.0f} Hz ({spent / steps * 1e3:.2f} ms per step, "
        f"{args.samples * h * rate:.3g} model steps/s; real time needs {1 / CONTROL_DT:.0f} Hz)"
    )
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()}, kernel {model.kernel}")
    if profile is not None:
        pstats.Stats(profile).sort_stats("tottime").print_stats(8)
    if args.out:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
        a.plot(reference[: steps + 1, 0], reference[: steps + 1, 1], "k--", label="helix")
        a.plot(path_a[:, 0], path_a[:, 1], label="N-E plant")
        a.set(xlabel="x (m)", ylabel="y (m)", aspect="equal")
        a.legend()
        tt = np.arange(steps + 1) * CONTROL_DT
        b.plot(tt, reference[: steps + 1, 2], "k--", tt, path_a[:, 2])
        b.set(xlabel="t (s)", ylabel="z (m)")
        fig.suptitle(f"MPPI K={args.samples}, horizon {h}: RMSE {rmse * 100:.1f} cm, {rate:.0f} Hz")
        fig.tight_layout()
        fig.savefig(args.out, dpi=120)
        print(f"plot: {args.out}")


if __name__ == "__main__":
    main()
