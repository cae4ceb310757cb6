"""LQR from the exact linearization, about hover and about a tilted trim (steady forward flight
against the drag), flown on Newton-Euler and on MuJoCo, and its region of attraction measured by
a batched sweep of initial tilts.

For each model the LQR is designed on (``el``, ``rel``, ``ne``): trim (``fr.trim``), the
discrete linearization of one ``ode4`` step at the control rate (``sim.step_jacobian``), the
discrete Riccati gain (``fr.control.lqr``). Each gain then flies

1. hover and a 1 m step in x, y and z on the N-E plant (``fr.Stepper``) and on MuJoCo
   (``fastrotor.mujoco.MujocoPlant``): the settling time and the overshoot;
2. a batched sweep of initial roll and pitch on the N-E plant (one ``fr.Stepper`` of
   ``grid**2`` trajectories, the control law evaluated for the whole batch per step): a start
   *recovers* when after ``T`` seconds it is within 5 cm and 0.01 rad of the reference and
   never reached the Euler singularity. The rotor speeds are clipped to ``[0, 2 u_hover]``.
3. the same about a **tilted trim**: steady forward flight at ``--speed`` m/s against
   a linear drag (``A = 0.5 N s/m``), pitched forward 27 deg at the default 12 m/s. There
   ``W(eta) != I`` and E-L's linearization differs from r-E-L's (which equals N-E's: the same
   dynamics) by ``J_R^-1 (I - W^T)`` on the torque rows (docs/design.md section 8), so the
   gain designed on ``el`` differs. The reference moves, ``p_ref(t) = v t``; the sweep perturbs
   roll and pitch about the trim's attitude, on the N-E plant and on MuJoCo
   (``MujocoPlantBatch``, a coarser grid: its copies step one by one with drag). Also printed:
   the closed-loop eigenvalues of each gain on the true (N-E) linearization. Both plants fly
   this sweep with the same first-order motors (``--motor-ms``, 30 ms by default; the N-E plant
   then carries the rotor-acceleration reaction MuJoCo's hinges have): with ideal actuators
   MuJoCo's rotor servo turns every new command into a speed step whose reaction ``Jr du``
   kicks the pitched frame, and the trim start itself diverges there (printed: the same start
   with a 100x smaller rotor inertia holds), which the N-E plant, whose ideal speeds carry no
   such torque, never sees.

Run: ``python examples/lqr_region_of_attraction.py`` (``--grid 41 --seconds 6`` by default;
MuJoCo is skipped if it is not installed).
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

import fastrotor as fr

MODELS = ("el", "rel", "ne")
#: A linear drag (Luukkonen's 2011 form, twice his 0.25 N s/m for this 1.2 kg vehicle): what
#: tilts the forward-flight trim (27 deg at 12 m/s).
DRAG = fr.Drag(linear=(0.5, 0.5, 0.5))


def design(
    veh: fr.Vehicle, model: str, dt: float, velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> fr.control.LQR:
    """The discrete LQR about the trim at ``velocity`` (hover by default), designed on ``model``."""
    t = fr.trim(veh, velocity=velocity, model=model)
    q_weight = np.array([4.0] * 3 + [2.0] * 3 + [1.0] * 3 + [0.2] * 3)
    r_weight = np.full(veh.n_rotors, 1.0 / veh.hover_speed**2)
    return fr.control.lqr(
        fr.Simulator(veh, model=model, scheme="ode4", dt=dt), t.q, t.rotor_speeds, q_weight, r_weight, dt=dt
    )


def reference(ref: np.ndarray, k: int, dt: float) -> np.ndarray:
    """The reference at step ``k``: ``ref`` with the position moved on at ``ref``'s velocity."""
    r = ref.copy()
    r[0:3] += ref[6:9] * k * dt
    return r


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
    """Closed loop on the N-E plant, batched: ``q0`` (B, 12) -> states (steps + 1, B, 12) (NaN
    from a failure on), one ``fr.Stepper`` (it carries the vehicle's drag; with a first-order
    motor, the motors start at the trim speeds and the rotor-acceleration reaction is on, as on
    MuJoCo's hinges)."""
    sim = fr.Simulator(veh, model="ne", scheme="ode4", dt=dt, rotor_acceleration=not veh.motor.is_ideal)
    u_max = 2.0 * veh.hover_speed
    out = np.empty((steps + 1,) + q0.shape)
    out[0] = q0
    plant = sim.stepper(q0, rotor_speeds0=None if veh.motor.is_ideal else np.tile(ctrl.u_trim, (q0.shape[0], 1)))
    for k in range(steps):
        u = np.clip(ctrl.u_trim - np.nan_to_num(plant.q - reference(ref, k, dt)) @ ctrl.K.T, 0.0, u_max)
        plant.step(u)
        out[k + 1] = plant.q
    return out


def fly_mujoco(
    veh: fr.Vehicle, ctrl: fr.control.LQR, q0: np.ndarray, ref: np.ndarray, steps: int, dt: float
) -> np.ndarray:
    """Closed loop on MuJoCo (``MujocoPlantBatch``): ``q0`` (B, 12) -> the final states (B, 12)
    (NaN rows for copies that failed)."""
    from fastrotor.mujoco import MujocoPlant, MujocoPlantBatch

    plant = MujocoPlantBatch(MujocoPlant(veh, dt=dt, substeps=4), q0.shape[0])
    q = plant.reset(q0, np.tile(ctrl.u_trim, (q0.shape[0], 1)))
    u_max = 2.0 * veh.hover_speed
    for k in range(steps):
        u = np.clip(ctrl.u_trim - np.nan_to_num(q - reference(ref, k, dt)) @ ctrl.K.T, 0.0, u_max)
        q = plant.step(u)
    return q


def recovered(end: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Which final states (B, 12) are within 5 cm and 0.01 rad of ``ref`` (12,)."""
    err = end - ref
    return (
        np.isfinite(end).all(axis=1)
        & (np.abs(err[:, 0:3]).max(axis=1) < 0.05)
        & (np.abs(err[:, 3:6]).max(axis=1) < 0.01)
    )


def sweep(
    label: str,
    fly: Any,
    veh: fr.Vehicle,
    gains: dict[str, fr.control.LQR],
    grid: int,
    max_tilt: float,
    seconds: float,
    dt: float,
) -> None:
    """The region of attraction of each gain: a ``grid`` x ``grid`` sweep of initial roll and pitch
    offsets from the trim's attitude, in +-``max_tilt`` degrees, flown ``seconds`` by ``fly``."""
    steps = int(round(seconds / dt))
    tilts = np.deg2rad(np.linspace(-max_tilt, max_tilt, grid))
    roll, pitch = np.meshgrid(tilts, tilts, indexing="ij")
    print(f"  {label}: {grid}x{grid} initial (roll, pitch) offsets in +-{max_tilt} deg, {seconds} s")
    offset = np.arccos(np.cos(roll.ravel()) * np.cos(pitch.ravel()))  # the offset's angle
    for m in MODELS:
        ctrl = gains[m]
        q_trim = ctrl.z_trim[:12]
        q0 = np.tile(q_trim, (roll.size, 1))
        q0[:, 3] += roll.ravel()
        q0[:, 4] += pitch.ravel()
        start = time.perf_counter()
        end = fly(veh, ctrl, q0, q_trim, steps, dt)
        if end.ndim == 3:
            end = end[-1]
        wall = time.perf_counter() - start
        ok = recovered(end, reference(q_trim, steps, dt))
        fail = offset[~ok]
        largest = np.rad2deg(offset[ok].max()) if ok.any() else float("nan")
        smallest_fail = np.rad2deg(fail.min()) if fail.size else float("nan")
        print(
            f"    LQR on {m:>3}: {ok.mean() * 100:.1f} % of starts recover; largest recovered offset {largest:.1f} deg, "
            f"smallest failing offset {smallest_fail:.1f} deg ({roll.size} trajectories x {steps} steps in {wall:.1f} s)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=41, help="initial roll x pitch grid points per axis")
    parser.add_argument("--max-tilt", type=float, default=85.0, help="largest initial roll/pitch at hover, degrees")
    parser.add_argument("--seconds", type=float, default=6.0, help="flight time per start, s")
    parser.add_argument("--dt", type=float, default=0.01, help="control and plant step, s")
    parser.add_argument("--speed", type=float, default=12.0, help="forward speed of the tilted trim, m/s")
    parser.add_argument(
        "--max-offset", type=float, default=55.0, help="largest roll/pitch offset at the tilted trim, deg"
    )
    parser.add_argument("--mujoco-grid", type=int, default=15, help="grid of the MuJoCo sweep at the tilted trim")
    parser.add_argument(
        "--motor-ms",
        type=float,
        default=30.0,
        help="first-order motor time constant of the tilted-trim sweeps on both plants, ms (0: ideal actuators)",
    )
    args = parser.parse_args()
    veh = fr.Vehicle.preset("paper")
    dt = args.dt
    steps = int(round(args.seconds / dt))
    try:
        import fastrotor.mujoco  # noqa: F401

        mujoco = True
    except ImportError:
        mujoco = False
    print(f"load average {os.getloadavg()}, {os.cpu_count()} cores")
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
    if mujoco:
        from fastrotor.mujoco import MujocoPlant

        for m in ("rel",):
            plant = MujocoPlant(veh, dt=dt, substeps=4)
            qs = [plant.reset(np.zeros(12), gains[m].u_trim)]
            for _ in range(steps):
                qs.append(plant.step(np.clip(gains[m](qs[-1] - ref + gains[m].z_trim), 0.0, 2.0 * veh.hover_speed)))
            q = np.array(qs)
            cells = [step_response(times, q[:, i], 1.0) for i in range(3)]
            line = ", ".join(f"{'xyz'[i]} {s:.2f} s / {o:.1f} %" for i, (s, o) in enumerate(cells))
            print(f"  MuJoCo plant, LQR on {m:>3}: {line}; final error {np.abs(q[-1] - ref).max():.1e}")
    else:
        print("  (MuJoCo not installed: pip install 'fastrotor[mujoco]')")

    print("\nregion of attraction about hover:")
    sweep("N-E plant", fly_ne, veh, gains, args.grid, args.max_tilt, args.seconds, dt)

    fast = veh.replace(drag=DRAG)
    velocity = (args.speed, 0.0, 0.0)
    tilted = {m: design(fast, m, dt, velocity) for m in MODELS}
    q_trim = tilted["ne"].z_trim
    print(
        f"\ntilted trim: forward flight at {args.speed} m/s against linear drag {DRAG.linear[0]} N s/m: "
        f"pitch {np.rad2deg(q_trim[4]):.2f} deg, rotors {tilted['ne'].u_trim.mean():.2f} rad/s"
    )
    a_true, b_true = tilted["ne"].A, tilted["ne"].B  # N-E's linearization: the plant's
    for m in MODELS:
        g = tilted[m]
        diff = np.abs(g.K - tilted["ne"].K).max() / np.abs(tilted["ne"].K).max()
        on_true = np.abs(np.linalg.eigvals(a_true - b_true @ g.K)).max()
        print(
            f"  {m:>3}: trim differs from ne's by {np.abs(g.z_trim - q_trim).max():.1e}; max |A - A_ne| = "
            f"{np.abs(g.A - a_true).max():.1e}, max |B - B_ne| = {np.abs(g.B - b_true).max():.1e}; "
            f"max |K - K_ne| / max |K_ne| = {diff:.1e}; slowest closed-loop |z|: designed {np.abs(g.eigenvalues).max():.5f}, "
            f"on N-E's linearization {on_true:.5f}"
        )
    if mujoco:
        # The trim start itself, with ideal actuators: on MuJoCo every new command is a rotor-speed
        # step of its servo, whose reaction Jr du kicks the pitched frame about body z (issue 10).
        one = q_trim[None, :12].copy()
        for label, v in (
            ("ideal actuators", fast),
            ("rotor inertia / 100", fast.replace(rotor_inertia=fast.rotor_inertia / 100)),
        ):
            err = np.abs(
                fly_mujoco(v, tilted["rel"], one, q_trim[:12], steps, dt)[0] - reference(q_trim[:12], steps, dt)
            )
            print(
                f"  MuJoCo, LQR on rel, from the trim itself, {label}: after {args.seconds} s max |q - q_ref| = {err.max():.2e}"
            )
    flown = fast if args.motor_ms <= 0 else fast.replace(motor=fr.Motor(time_constant=args.motor_ms * 1e-3))
    actuator = "ideal actuators" if args.motor_ms <= 0 else f"first-order motors of {args.motor_ms:g} ms on both plants"
    print(f"region of attraction about the tilted trim ({actuator}; the LQRs as designed above):")
    sweep("N-E plant", fly_ne, flown, tilted, args.grid, args.max_offset, args.seconds, dt)
    if mujoco:
        sweep("MuJoCo plant", fly_mujoco, flown, tilted, args.mujoco_grid, args.max_offset, args.seconds, dt)


if __name__ == "__main__":
    main()
