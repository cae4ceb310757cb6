"""LQR about hover from the exact linearization, flown on Newton-Euler and on MuJoCo, and its
region of attraction measured by a batched sweep of initial tilts.

For each model the LQR is designed on (``el``, ``rel``, ``ne``): trim (``fr.trim``), the
discrete linearization of one ``ode4`` step at the control rate (``sim.step_jacobian``), the
discrete Riccati gain (``fr.control.lqr``). Each gain then flies

1. hover and a 1 m step in x, y and z on the N-E plant (``fr.Stepper``) and on MuJoCo
   (``fastrotor.mujoco.MujocoPlant``): the settling time and the overshoot;
2. a batched sweep of initial roll and pitch on the N-E plant (one ``fr.Stepper`` of
   ``grid**2`` trajectories, the control law evaluated for the whole batch per step): a start
   *recovers* when after ``T`` seconds it is within 5 cm and 0.01 rad of hover and never
   reached the Euler singularity. The rotor speeds are clipped to ``[0, 2 u_hover]``.

Run: ``python examples/lqr_region_of_attraction.py`` (``--grid 41 --seconds 6`` by default;
MuJoCo is skipped if it is not installed).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import fastrotor as fr

MODELS = ("el", "rel", "ne")


def design(veh: fr.Vehicle, model: str, dt: float) -> fr.control.LQR:
    """The discrete LQR about hover, designed on ``model``."""
    t = fr.trim(veh, model=model)
    q_weight = np.array([4.0] * 3 + [2.0] * 3 + [1.0] * 3 + [0.2] * 3)
    r_weight = np.full(veh.n_rotors, 1.0 / veh.hover_speed**2)
    return fr.control.lqr(
        fr.Simulator(veh, model=model, scheme="ode4", dt=dt), t.q, t.rotor_speeds, q_weight, r_weight, dt=dt
    )


def step_response(times: np.ndarray, x: np.ndarray, target: float) -> tuple[float, float]:
    """(2 % settling time s, overshoot %) of ``x`` towards ``target`` from ``x[0]``."""
    span = target - x[0]
    err = np.abs(x - target)
    outside = np.nonzero(err > 0.02 * abs(span))[0]
    settle = (
        times[outside[-1] + 1]
        if outside.size and outside[-1] + 1 < times.size
        else (times[0] if not outside.size else np.inf)
    )
    over = max(0.0, float(np.max((x - target) * np.sign(span)))) / abs(span) * 100.0
    return float(settle), over


def fly_ne(veh: fr.Vehicle, ctrl: fr.control.LQR, q0: np.ndarray, ref: np.ndarray, steps: int, dt: float) -> np.ndarray:
    """Closed loop on the N-E plant, batched: ``q0`` (B, 12) -> states (steps + 1, B, 12)."""
    plant = fr.Simulator(veh, model="ne", scheme="ode4", dt=dt).stepper(q0)
    u_max = 2.0 * veh.hover_speed
    out = np.empty((steps + 1,) + q0.shape)
    out[0] = q0
    for k in range(steps):
        q = plant.q
        u = np.clip(ctrl.u_trim - np.nan_to_num(q - ref) @ ctrl.K.T, 0.0, u_max)
        plant.step(u)
        out[k + 1] = plant.q
    return out


def fly_mujoco(
    veh: fr.Vehicle, ctrl: fr.control.LQR, q0: np.ndarray, ref: np.ndarray, steps: int, dt: float
) -> np.ndarray:
    from fastrotor.mujoco import MujocoPlant

    plant = MujocoPlant(veh, dt=dt, substeps=4)
    q = plant.reset(q0, ctrl.u_trim)
    u_max = 2.0 * veh.hover_speed
    out = [q]
    for _ in range(steps):
        q = plant.step(np.clip(ctrl(q - ref + ctrl.z_trim), 0.0, u_max))
        out.append(q)
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=41, help="initial roll x pitch grid points per axis")
    parser.add_argument("--max-tilt", type=float, default=85.0, help="largest initial roll/pitch, degrees")
    parser.add_argument("--seconds", type=float, default=6.0, help="flight time per start, s")
    parser.add_argument("--dt", type=float, default=0.01, help="control and plant step, s")
    args = parser.parse_args()
    veh = fr.Vehicle.preset("paper")
    dt = args.dt
    steps = int(round(args.seconds / dt))
    gains = {m: design(veh, m, dt) for m in MODELS}
    print(f"paper vehicle, hover {veh.hover_speed:.2f} rad/s; discrete LQR at dt = {dt} s (ode4 step Jacobian)")
    for m in MODELS:
        diff = np.abs(gains[m].K - gains["ne"].K).max() / np.abs(gains["ne"].K).max()
        print(
            f"  {m:>3}: max |K - K_ne| / max |K_ne| = {diff:.1e}, slowest closed-loop |z| = {np.abs(gains[m].eigenvalues).max():.4f}"
        )

    print("\n1 m step in x, y, z from hover (2 % settling time, overshoot):")
    ref = np.zeros(12)
    ref[0:3] = 1.0
    times = np.arange(steps + 1) * dt
    for m in MODELS:
        q = fly_ne(veh, gains[m], np.zeros((1, 12)), ref, steps, dt)[:, 0]
        cells = [step_response(times, q[:, i], 1.0) for i in range(3)]
        line = ", ".join(f"{'xyz'[i]} {s:.2f} s / {o:.1f} %" for i, (s, o) in enumerate(cells))
        print(
            f"  N-E plant, LQR on {m:>3}: {line}; hover held: |q| = {np.abs(fly_ne(veh, gains[m], np.zeros((1, 12)), np.zeros(12), 100, dt)[-1]).max():.1e}"
        )
    try:
        for m in ("rel",):
            q = fly_mujoco(veh, gains[m], np.zeros(12), ref, steps, dt)
            cells = [step_response(times, q[:, i], 1.0) for i in range(3)]
            line = ", ".join(f"{'xyz'[i]} {s:.2f} s / {o:.1f} %" for i, (s, o) in enumerate(cells))
            print(f"  MuJoCo plant, LQR on {m:>3}: {line}; final error {np.abs(q[-1] - ref).max():.1e}")
    except ImportError:
        print("  (MuJoCo not installed: pip install 'fastrotor[mujoco]')")

    print(
        f"\nregion of attraction on the N-E plant: {args.grid}x{args.grid} initial (roll, pitch) in +-{args.max_tilt} deg, {args.seconds} s"
    )
    tilts = np.deg2rad(np.linspace(-args.max_tilt, args.max_tilt, args.grid))
    roll, pitch = np.meshgrid(tilts, tilts, indexing="ij")
    q0 = np.zeros((roll.size, 12))
    q0[:, 3], q0[:, 4] = roll.ravel(), pitch.ravel()
    tilt = np.arccos(np.cos(roll.ravel()) * np.cos(pitch.ravel()))  # angle of the thrust axis from vertical
    for m in MODELS:
        start = time.perf_counter()
        q = fly_ne(veh, gains[m], q0, np.zeros(12), steps, dt)
        wall = time.perf_counter() - start
        end = q[-1]
        ok = (
            np.isfinite(end).all(axis=1)
            & (np.abs(end[:, 0:3]).max(axis=1) < 0.05)
            & (np.abs(end[:, 3:6]).max(axis=1) < 0.01)
        )
        fail = tilt[~ok]
        largest = np.rad2deg(tilt[ok].max())
        smallest_fail = np.rad2deg(fail.min()) if fail.size else float("nan")
        print(
            f"  LQR on {m:>3}: {ok.mean() * 100:.1f} % of starts recover; largest recovered tilt {largest:.1f} deg, "
            f"smallest failing tilt {smallest_fail:.1f} deg ({roll.size} trajectories x {steps} steps in {wall:.1f} s)"
        )


if __name__ == "__main__":
    main()
