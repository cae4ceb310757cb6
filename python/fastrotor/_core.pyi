# Type stubs of the compiled module fastrotor._core (crates/python). Kept by hand.
from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

_F = npt.NDArray[np.float64]

class Simulator:
    def __init__(
        self,
        vehicle: dict[str, Any],
        model: str,
        scheme: str,
        dt: float,
        sequence: str,
        gyroscopic: bool,
        rotor_acceleration: bool,
        singularity_tolerance: float,
        record_every: int,
        record_final: bool,
    ) -> None: ...
    def samples(self, steps: int) -> int: ...
    def rollout_held(self, q0: _F, u: _F, threads: int | None = None) -> tuple[_F, list[tuple[int, Exception]]]: ...
    def rollout_sinusoid(
        self,
        q0: _F,
        offset: list[float],
        amplitude: list[float],
        omega: list[float],
        phase: list[float],
        steps: int,
        threads: int | None = None,
    ) -> tuple[_F, list[tuple[int, Exception]]]: ...
    def derivative(self, q: _F, u: _F, u_dot: _F | None = None) -> _F: ...

def validate_vehicle(parts: dict[str, Any]) -> None: ...
def allocation_matrix(parts: dict[str, Any]) -> _F: ...
def preset(name: str) -> dict[str, Any]: ...
def layout(kind: str, arm: float, spins: list[float]) -> list[tuple[float, float, float]]: ...
def rotation_matrix(eta: _F, sequence: str) -> _F: ...
def w_matrix(eta: _F, sequence: str) -> _F: ...
def w_partials(eta: _F, sequence: str) -> _F: ...
def singularity_distance(eta: _F, sequence: str) -> _F: ...
def coriolis(eta: _F, eta_dot: _F, inertia: _F, sequence: str) -> _F: ...
