"""The paper's absolute numbers: what its Table 1 implies about its gyroscopic term (issue 16).

The paper publishes no vehicle, and with the reconstructed ``paper`` preset our errors are far
from its absolute values (the vehicle tumbles under the stated inputs). This experiment asks
which vehicle *would* give the paper's numbers, for each rotor-speed sum of the gyroscopic torque
(:attr:`fastrotor.Vehicle.gyroscopic_sum`, docs/design.md section 7):

1. **Fit.** From Luukkonen's (2011) airframe with ``k`` scaled so that the paper's inputs hover
   (476 rad/s) and ``b`` scaled with it (:func:`start_vehicle`), fit the five parameters
   :data:`PARAMS` (``J_zz``, arm ``l``, ``b``, ``Jr``, ``k``) to the paper's Table 1 (E-L and
   r-E-L against N-E, 10 ms, ``ode3``, 60 s: eight numbers) with
   :func:`fastrotor.identify.fit_tables` under the physical constraints only: ``J`` positive with
   ``J_zz <= J_xx + J_yy`` (the parametrization), ``b, Jr >= 0`` and the hover speed within
   about 5% of 476 rad/s (:data:`K_RANGE`). ``J_xx = J_yy`` stays Luukkonen's and so does the
   mass, because the tables cannot see them: scaling ``J``, ``l``, ``b`` and ``Jr`` by one
   factor scales every torque and every inertia alike and leaves all three models' motion, hence
   every table, unchanged (only ``l / J``, ``b / J``, ``Jr / J``, ``J_zz / J_xx`` and ``k / m``
   are seen; tested), so ``J_xx`` sets the scale at the airframe's. Every candidate of the
   search and every Jacobian column is one vehicle of a batched per-trajectory-vehicle rollout;
   the local fits start from the start vehicle and from the best screened candidates. The same
   fit (start, parameters, constraints, search) is run for both sums.
2. **Predict, no refitting.** With each fitted vehicle: Table 2 (1 ms) and Tables 3-4 (N-E, E-L
   and r-E-L against MuJoCo at 10 ms and 1 ms, as :func:`.open_loop.multibody` runs them: MuJoCo
   with ``substeps`` RK4 steps per sample; the MuJoCo plant follows the vehicle's sum, its
   hinges all spinning one way under the unsigned one).
3. **Compare.** Every cell beside the paper's, as the ratio ours / paper (16 cells of Tables
   1-2, 24 of Tables 3-4), and how far the fit moved each parameter from the start.

Results: ``results["paper_hypothesis"][variant]`` for ``variant`` in :data:`VARIANTS`, with
``vehicle`` (the fitted vehicle's ``to_dict()``), ``model_vs_model[dt][model][block]``
(Tables 1-2, N-E included as 0), ``multibody[dt][model][block]`` (Tables 3-4) and
``ratio_to_paper`` (``{"model_vs_model": {dt: {model: {block}}}, "multibody": ...}``); and
``results["paper_hypothesis_fit"][variant]``: the start and fitted parameter values, their
ratio (``moved``), the fit's cost, work and wall time, the search settings,
``multibody_error`` (why MuJoCo cannot build the fitted vehicle, or None) and
``multibody_rotor_acceleration[dt][model][block]`` (N-E and r-E-L against MuJoCo with the models'
rotor-acceleration reaction on: under the unsigned sum the paper's inputs no longer cancel it).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

from .. import identify
from ..metrics import BLOCKS, block_rmse
from ..simulator import MODELS
from ..vehicle import Vehicle
from .open_loop import mujoco_reference
from .scenario import DURATION, PUBLISHED, STEPS_S, dt_key, rmse_against_ne, run_models, scenario_input

#: The two sums, in the report's order: the hypothesis first.
VARIANTS = ("unsigned", "signed")
#: The hover speed of the paper's inputs, rad/s.
HOVER_SPEED = 476.0
#: The fitted parameters (``J_xx = J_yy`` held: the tables' free scale, see the module docstring).
PARAMS: list[Any] = ["inertia.zz", "arm_length", "k_drag", "rotor_inertia", "k_thrust"]
#: Bounds of ``k`` as factors of the hover value at 476 rad/s (hover within about 5%).
K_RANGE = (0.9, 1.1)
#: The global stage of the fit: candidates screened and local fits, the first from the start
#: (full run, ``--quick``).
SEARCH = {"full": (64, 3), "quick": (16, 2)}
#: Trust-region steps per local fit (``least_squares``'s ``max_nfev``).
MAX_EVALUATIONS = 30
#: The screening's range where a parameter is unbounded: within this factor of the start.
SEARCH_FACTOR = 4.0
#: Seed of the screening.
SEED = 0
#: The claims' thresholds: the unsigned fit's 16 Table 1-2 cells within this factor of the paper,
#: and the signed fit's worst Table 1 cell further than this.
UNSIGNED_WITHIN = 1.25
SIGNED_BEYOND = 2.0


def start_vehicle(gyroscopic_sum: str) -> Vehicle:
    """Luukkonen's airframe with ``k`` for hover at 476 rad/s and ``b`` scaled by the same
    factor (``b / k`` kept), with the given gyroscopic sum."""
    lk = Vehicle.preset("luukkonen")
    k = lk.mass * lk.gravity / (lk.n_rotors * HOVER_SPEED**2)
    return lk.replace(k_thrust=k, k_drag=lk.k_drag * k / lk.k_thrust, gyroscopic_sum=gyroscopic_sum)


def _worst(ratios: Any) -> float:
    """The largest ``max(r, 1/r)`` over a nested dict of ratios."""
    if isinstance(ratios, dict):
        return max(_worst(v) for v in ratios.values())
    r = float(ratios)
    return max(r, 1.0 / r) if r > 0 else float("inf")


def fit(variant: str, *, quick: bool = False, threads: int | None = None) -> tuple[Vehicle, dict[str, Any]]:
    """The fit of step 1 for ``variant``: the fitted vehicle and ``paper_hypothesis_fit[variant]``."""
    start = start_vehicle(variant)
    k = start.k_thrust
    search, restarts = SEARCH["quick" if quick else "full"]
    table1 = {"0.01": PUBLISHED["model_vs_model"]["0.01"]}
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        # A misfit (the signed sum) leaves parameters uncertain; the report shows the misfit itself.
        warnings.simplefilter("ignore", identify.IdentifiabilityWarning)
        res = identify.fit_tables(
            start,
            table1,
            PARAMS,
            bounds={"k_thrust": (K_RANGE[0] * k, K_RANGE[1] * k)},
            search=search,
            restarts=restarts,
            search_factor=SEARCH_FACTOR,
            seed=SEED,
            max_evaluations=MAX_EVALUATIONS,
            threads=threads,
        )
    wall = time.perf_counter() - t0
    moved = {n: (res.values[n] / res.start[n] if res.start[n] else None) for n in res.names}
    info = {
        "start": res.start,
        "values": res.values,
        "moved": moved,
        "stderr": res.stderr,
        "at_bound": res.at_bound,
        "hover_speed": res.vehicle.hover_speed,
        "inertia_flatness": _flatness(res.vehicle),
        "cost": res.cost,
        "worst_table1_ratio": _worst(res.ratios),
        "evaluations": res.evaluations,
        "trajectories": res.trajectories,
        "iterations": res.iterations,
        "local_fits": [[s, c0, c1] for s, c0, c1 in res.local_fits],
        "search": search,
        "restarts": restarts,
        "search_factor": SEARCH_FACTOR,
        "seed": SEED,
        "k_range": list(K_RANGE),
        "params": ["=".join(p) if isinstance(p, tuple) else p for p in PARAMS],
        "wall_time_s": wall,
    }
    return res.vehicle, info


def _flatness(v: Vehicle) -> float:
    """``J_zz / (J_xx + J_yy)``: 1 is the flat-body limit of the triangle inequality."""
    j = v.inertia
    return float(j[2, 2] / (j[0, 0] + j[1, 1]))


def predict(
    vehicle: Vehicle,
    *,
    substeps: int = 10,
    scheme: str = "ode3",
    sequence: str = "zyx",
    duration: float = DURATION,
    multibody_dts: tuple[float, ...] = STEPS_S,
    progress: Callable[[str], None] = lambda _msg: None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Tables 1-4 of ``vehicle`` (the keys of ``paper_hypothesis[variant]``), with the ratio
    of every cell to the paper's; and ``{"multibody_error": why MuJoCo cannot build the vehicle
    (its rotors' inertia must fit inside the vehicle's: :func:`fastrotor.mujoco.build_mjcf`) or
    None, "multibody_rotor_acceleration": Tables 3-4's N-E and r-E-L rows with the models'
    rotor-acceleration reaction on}``. A vehicle MuJoCo cannot build has no multibody cells."""
    mvm: dict[str, Any] = {}
    mb: dict[str, Any] = {}
    mb_ra: dict[str, Any] = {}
    unbuildable: str | None = None
    u = scenario_input()
    for dt in STEPS_S:
        progress(f"paper hypothesis ({vehicle.gyroscopic_sum}): models, dt = {dt} s")
        traj = run_models(vehicle, dt, scheme=scheme, duration=duration, sequence=sequence)
        mvm[dt_key(dt)] = rmse_against_ne(traj, MODELS)
        if dt in multibody_dts and unbuildable is None:
            progress(f"paper hypothesis ({vehicle.gyroscopic_sum}): MuJoCo, dt = {dt} s")
            try:
                ref, _ = mujoco_reference(vehicle, dt, duration, u, substeps, sequence)
            except ValueError as e:  # e.g. rotors holding more inertia than the vehicle has
                unbuildable = str(e)
                continue
            mb[dt_key(dt)] = {m: block_rmse(traj[m], ref) for m in MODELS}
            # The rotor-acceleration reaction, which MuJoCo always has (the paper's models, and
            # ours by default, leave it out): on the paper's inputs sum s_i u_dot_i = 0, but
            # sum u_dot_i = 0.2 cos t.
            ra = run_models(
                vehicle,
                dt,
                scheme=scheme,
                duration=duration,
                sequence=sequence,
                rotor_acceleration=True,
                models=("ne", "rel"),
            )
            mb_ra[dt_key(dt)] = {m: block_rmse(ra[m], ref) for m in ra}
    ratio = {
        "model_vs_model": {
            dt: {m: {b: mvm[dt][m][b] / pub[m][b] for b in BLOCKS} for m in pub}
            for dt, pub in PUBLISHED["model_vs_model"].items()
        },
        "multibody": {
            dt: {m: {b: mb[dt][m][b] / pub[m][b] for b in BLOCKS} for m in pub}
            for dt, pub in PUBLISHED["multibody"].items()
            if dt in mb
        },
    }
    out = {"vehicle": vehicle.to_dict(), "model_vs_model": mvm, "multibody": mb, "ratio_to_paper": ratio}
    return out, {"multibody_error": unbuildable, "multibody_rotor_acceleration": mb_ra}


def run(
    *,
    quick: bool = False,
    substeps: int = 10,
    progress: Callable[[str], None] = lambda _msg: None,
    threads: int | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Both variants: ``(paper_hypothesis, paper_hypothesis_fit)`` as results.json holds them.
    ``--quick`` screens fewer candidates with fewer local fits and predicts Tables 3-4 at 10 ms
    only (MuJoCo at 1 ms over 60 s is the slow part); the scenario is the paper's 60 s always
    (the targets are 60 s numbers)."""
    out: dict[str, Any] = {}
    fits: dict[str, Any] = {}
    for variant in VARIANTS:
        progress(f"paper hypothesis ({variant}): fitting Table 1")
        vehicle, fits[variant] = fit(variant, quick=quick, threads=threads)
        out[variant], extra = predict(
            vehicle, substeps=substeps, multibody_dts=STEPS_S[:1] if quick else STEPS_S, progress=progress
        )
        fits[variant].update(extra)
    return out, fits
