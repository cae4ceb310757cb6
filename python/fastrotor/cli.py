"""The ``fastrotor`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

from . import __version__, control, reproduce
from .metrics import BLOCKS
from .paper import DURATION, model_vs_model
from .vehicle import PRESETS, Vehicle

BLOCK_LABELS = {"p": "RMSE_p [m]", "eta": "RMSE_eta [rad]", "pdot": "RMSE_pdot [m/s]", "etadot": "RMSE_etadot [rad/s]"}


def _table(results: dict[str, dict[str, float]], title: str) -> str:
    lines = [title, f"{'':22s}{'E-L':>14s}{'r-E-L':>14s}"]
    for b in BLOCKS:
        lines.append(f"{BLOCK_LABELS[b]:22s}{results['el'][b]:14.4e}{results['rel'][b]:14.4e}")
    return "\n".join(lines)


def _simulate(args: argparse.Namespace) -> int:
    vehicle = Vehicle.preset(args.preset)
    results = model_vs_model(vehicle, args.dt, scheme=args.scheme, duration=args.duration, sequence=args.sequence)
    if args.json:
        payload = {
            "version": __version__,
            "preset": args.preset,
            "scheme": args.scheme,
            "dt": args.dt,
            "duration": args.duration,
            "sequence": args.sequence,
            "rmse_vs_ne": results,
        }
        print(json.dumps(payload, indent=2))
    else:
        title = (
            f"Paper scenario, {args.duration:g} s, {args.scheme}, dt = {args.dt:g} s, preset '{args.preset}' "
            f"(reconstructed: the paper publishes no vehicle parameters)\nRMSE against Newton-Euler"
        )
        print(_table(results, title))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fastrotor", description="Multirotor dynamics: N-E, E-L and r-E-L models.")
    parser.add_argument("--version", action="version", version=f"fastrotor {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="run the paper's scenario with the three models and print Table 1")
    sim.add_argument("--preset", default="paper", choices=PRESETS)
    sim.add_argument("--scheme", default="ode3", choices=["ode1", "ode2", "ode3", "ode4", "ode5"])
    sim.add_argument("--dt", type=float, default=0.01, help="step, s (default 0.01)")
    sim.add_argument("--duration", type=float, default=DURATION, help="s (default 60)")
    sim.add_argument("--sequence", default="zyx")
    sim.add_argument("--json", action="store_true", help="print JSON instead of a table")
    sim.set_defaults(func=_simulate)

    reproduce.add_subparser(sub)
    control.add_subparser(sub)

    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, TypeError) as exc:
        print(f"fastrotor: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
