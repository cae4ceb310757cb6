"""Fit a vehicle to the paper's Table 1 (E-L and r-E-L vs N-E, 10 ms, ode3, the paper's
scenario) under physical constraints, starting from Luukkonen's airframe, and print how close
it gets, the fitted parameters, Table 2 (1 ms) predicted with them, and the run time.

    python examples/fit_paper_table1.py [--gyroscopic-sum unsigned] [--search 2048] [--restarts 8]
                                        [--constraints physical] [--simulator-option KEY=VALUE ...]

``--gyroscopic-sum`` picks the rotor-speed sum of the gyroscopic torque (docs/design.md sections 2
and 7): ``signed`` (physics, default) or ``unsigned`` (the rotor momenta adding, the variant the
paper's numbers point to; ``fastrotor reproduce`` runs both in its section "The paper's absolute
numbers", :mod:`fastrotor.experiments.paper_hypothesis`). Further Simulator switches are passed
with --simulator-option.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import fastrotor as fr
from fastrotor import identify
from fastrotor.experiments.scenario import PUBLISHED


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--search", type=int, default=2048, help="candidates screened before the local fits")
    ap.add_argument("--restarts", type=int, default=8, help="local fits (from Luukkonen + the best screened)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--gyroscopic-sum", choices=fr.GYROSCOPIC_SUMS, default="signed", help="the vehicle's gyroscopic rotor-speed sum"
    )
    ap.add_argument("--search-factor", type=float, default=4.0, help="search within this factor of the start where unbounded")
    ap.add_argument(
        "--constraints",
        choices=("plausible", "physical"),
        default="plausible",
        help="physical: only m, k > 0, b, Jr >= 0, J_zz <= 2 J_xx (and hover within 10%%); plausible: also an airframe's ranges",
    )
    ap.add_argument(
        "--simulator-option", action="append", default=[], metavar="KEY=VALUE", help="JSON value, e.g. gyroscopic=true"
    )
    ap.add_argument("--json", help="write the result here")
    args = ap.parse_args()
    options = {}
    for item in args.simulator_option:
        key, _, value = item.partition("=")
        options[key] = json.loads(value)

    luukkonen = fr.Vehicle.preset("luukkonen")
    k_hover = luukkonen.mass * luukkonen.gravity / (4 * 476.0**2)  # the paper's inputs hover at 476 rad/s
    start = luukkonen.replace(
        k_thrust=k_hover, k_drag=luukkonen.k_drag * k_hover / luukkonen.k_thrust, gyroscopic_sum=args.gyroscopic_sum
    )
    params = [("inertia.xx", "inertia.yy"), "inertia.zz", "arm_length", "k_drag", "rotor_inertia", "k_thrust"]
    # Physical constraints (mass, k > 0, b, Jr >= 0, J_zz <= 2 J_xx: the parametrization) and a
    # plausible airframe: J_xx within 5x of Luukkonen's, arm 0.1-0.5 m, b/k below 0.1 m,
    # Jr below 2e-4 kg m^2, hover within 10% of 476 rad/s.
    bounds = {
        "inertia.xx=inertia.yy": (1e-3, 2.5e-2),
        "arm_length": (0.1, 0.5),
        "k_thrust": (0.9 * k_hover, 1.1 * k_hover),
        "rotor_inertia": (0.0, 2e-4),
        "k_drag": (0.0, 0.1 * k_hover),
    }
    if args.constraints == "physical":
        bounds = {"k_thrust": bounds["k_thrust"]}
    table1 = {"0.01": PUBLISHED["model_vs_model"]["0.01"]}

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", identify.IdentifiabilityWarning)  # a misfit leaves every parameter uncertain
        fit = identify.fit_tables(
            start,
            table1,
            params,
            bounds=bounds,
            search=args.search,
            restarts=args.restarts,
            search_factor=args.search_factor,
            seed=args.seed,
            simulator_options=options,
        )
    elapsed = time.perf_counter() - t0
    table2 = identify.error_tables(fit.vehicle, (0.001,), simulator_options=options)["0.001"]
    ratio2 = {
        m: {b: table2[m][b] / PUBLISHED["model_vs_model"]["0.001"][m][b] for b in fr.BLOCKS} for m in ("el", "rel")
    }

    print(
        f"gyroscopic sum: {args.gyroscopic_sum}; simulator options: {options or 'none'}; "
        f"constraints: {args.constraints} {bounds}"
    )
    print(fit.summary())
    print(f"fit wall time {elapsed:.1f} s ({fit.searched} screened, {len(fit.local_fits)} local fits)")
    print("local fits (start cost -> final cost):", [(round(a, 3), round(b, 3)) for _, a, b in fit.local_fits])
    for name, ratios in (("Table 1 (10 ms, fitted)", fit.ratios["0.01"]), ("Table 2 (1 ms, predicted)", ratio2)):
        print(name)
        for m in ("el", "rel"):
            print(f"  {m:>3}: " + "  ".join(f"{b} {ratios[m][b]:.3g}" for b in fr.BLOCKS))
    worst = max(max(r, 1 / r) for m in fit.ratios["0.01"].values() for r in m.values())
    print(f"worst Table 1 cell off by {worst:.3g}x")
    print("vehicle:", json.dumps(fit.vehicle.to_dict()))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "gyroscopic_sum": args.gyroscopic_sum,
                    "options": options,
                    "bounds": bounds,
                    "values": fit.values,
                    "start": fit.start,
                    "ratios_table1": fit.ratios["0.01"],
                    "ratios_table2": ratio2,
                    "tables": fit.tables,
                    "table2": table2,
                    "local_fits": fit.local_fits,
                    "wall_time": elapsed,
                    "vehicle": fit.vehicle.to_dict(),
                },
                fh,
                indent=1,
            )


if __name__ == "__main__":
    main()
