"""fastrotor: fast, correct multirotor dynamics with a Rust core.

Three attitude models — Newton-Euler (``"ne"``), the literature Euler-Lagrange model
(``"el"``) and the revised Euler-Lagrange model (``"rel"``) of Martini et al. (J. Intell.
Robot. Syst. 110, 2024) — for any Euler sequence and rotor layout, fixed-step Runge-Kutta
schemes ``ode1``..``ode5`` and batched rollouts.

>>> import fastrotor as fr, numpy as np
>>> sim = fr.Simulator(fr.Vehicle.preset("paper"), model="rel", scheme="ode3", dt=0.01)
>>> q = sim.rollout(np.zeros(12), fr.Sinusoid.paper(), steps=100)
>>> q.shape
(101, 12)
"""

from __future__ import annotations

from . import control, identify, sweep
from ._core import __version__
from .control import ClosedLoop, Gains, Helix
from .cost import QuadraticCost
from .errors import IntegrationError, SingularityError
from .kinematics import SEQUENCES, coriolis, rotation_matrix, singularity_distance, w_matrix, w_partials
from .metrics import BLOCKS, block_rmse, rmse
from .simulator import ALL_MODELS, KERNELS, MODELS, ORDERS, SCHEMES, Simulator, Sinusoid, Trim, VehicleBatch, trim
from .stepper import Stepper
from .vehicle import GYROSCOPIC_SUMS, LAYOUTS, PRESETS, Drag, Motor, Rotor, Vehicle, layout

__all__ = [
    "__version__",
    "ALL_MODELS",
    "BLOCKS",
    "ClosedLoop",
    "Gains",
    "Helix",
    "IntegrationError",
    "KERNELS",
    "GYROSCOPIC_SUMS",
    "LAYOUTS",
    "MODELS",
    "ORDERS",
    "PRESETS",
    "QuadraticCost",
    "Drag",
    "Motor",
    "Rotor",
    "SCHEMES",
    "SEQUENCES",
    "SingularityError",
    "Simulator",
    "Stepper",
    "Sinusoid",
    "Trim",
    "Vehicle",
    "VehicleBatch",
    "block_rmse",
    "control",
    "identify",
    "coriolis",
    "layout",
    "rmse",
    "rotation_matrix",
    "singularity_distance",
    "sweep",
    "trim",
    "w_matrix",
    "w_partials",
]
