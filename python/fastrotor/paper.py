"""The paper's open-loop experiment (DESIGN.md section 5, paper section 4.1).

Scenario: ``q0 = 0``, ``u(t) = [475.9 + 0.1 sin t, 476.2 + 0.1 sin t, 476, 476.1]`` rad/s for
60 s, gyroscopic torque on, steps of 10 ms and 1 ms under ``ode3``. The paper publishes no
vehicle parameters: the ``paper`` preset is a reconstruction (see ``Vehicle.preset``), so
absolute RMSE values are not comparable with the paper's; their structure is.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .metrics import block_rmse
from .simulator import MODELS, Simulator, Sinusoid
from .vehicle import Vehicle

DURATION = 60.0
STEPS_S = (0.01, 0.001)

#: The paper's published numbers (Tables 1-4), ``[table][model][block]``.
PUBLISHED = {
    "model_vs_model": {
        "0.01": {
            "el": {"p": 1.853, "eta": 8.135e-3, "pdot": 160.833e-3, "etadot": 4.416e-3},
            "rel": {"p": 67.976e-6, "eta": 496.720e-9, "pdot": 6.210e-6, "etadot": 21.692e-9},
        },
        "0.001": {
            "el": {"p": 1.853, "eta": 8.135e-3, "pdot": 160.828e-3, "etadot": 4.436e-3},
            "rel": {"p": 68.297e-9, "eta": 499.466e-12, "pdot": 6.240e-9, "etadot": 21.821e-12},
        },
    },
    "multibody": {
        "0.01": {
            "ne": {"p": 130.785e-6, "eta": 255.423e-6, "pdot": 6.535e-6, "etadot": 461.558e-6},
            "el": {"p": 1.853, "eta": 8.338e-3, "pdot": 160.833e-3, "etadot": 4.354e-3},
            "rel": {"p": 149.865e-6, "eta": 255.868e-6, "pdot": 9.841e-6, "etadot": 461.559e-6},
        },
        "0.001": {
            "ne": {"p": 130.965e-6, "eta": 25.550e-6, "pdot": 6.550e-6, "etadot": 46.303e-6},
            "el": {"p": 1.853, "eta": 8.155e-3, "pdot": 160.828e-3, "etadot": 4.429e-3},
            "rel": {"p": 130.968e-6, "eta": 25.551e-6, "pdot": 6.551e-6, "etadot": 46.303e-6},
        },
    },
}


def dt_key(dt: float) -> str:
    """The step as results.json writes it: ``0.01`` -> ``"0.01"``."""
    return repr(float(dt))


def scenario_input() -> Sinusoid:
    """The paper's rotor speeds."""
    return Sinusoid.paper()


def run_models(
    vehicle: Vehicle,
    dt: float,
    *,
    scheme: str = "ode3",
    duration: float = DURATION,
    sequence: str = "zyx",
    rotor_acceleration: bool = False,
    u: Any = None,
    models: tuple[str, ...] = MODELS,
) -> dict[str, np.ndarray]:
    """Trajectories (N+1, 12) of each model on the scenario (or on held inputs ``u``)."""
    out = {}
    for model in models:
        sim = Simulator(
            vehicle, model=model, scheme=scheme, dt=dt, sequence=sequence, rotor_acceleration=rotor_acceleration
        )
        steps = sim.steps_for(duration)
        inputs = scenario_input() if u is None else u
        out[model] = sim.rollout(np.zeros(12), inputs, steps=steps)
    return out


def model_vs_model(
    vehicle: Vehicle, dt: float, *, scheme: str = "ode3", duration: float = DURATION, sequence: str = "zyx"
) -> dict[str, dict[str, float]]:
    """RMSE of E-L and r-E-L against N-E per block (the paper's Tables 1 and 2)."""
    traj = run_models(vehicle, dt, scheme=scheme, duration=duration, sequence=sequence)
    return {m: block_rmse(traj[m], traj["ne"]) for m in ("el", "rel")}
