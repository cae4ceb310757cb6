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
        kernel: str = "auto",
    ) -> None: ...
    @property
    def kernel(self) -> str: ...
    def samples(self, steps: int) -> int: ...
    def rollout_held(
        self, q0: _F, u: _F, threads: int | None = None, vehicles: dict[str, _F] | None = None, out: _F | None = None
    ) -> tuple[_F, list[tuple[int, Exception]]]: ...
    def rollout_held_shared(
        self, q0: _F, u: _F, threads: int | None = None, vehicles: dict[str, _F] | None = None, out: _F | None = None
    ) -> tuple[_F, list[tuple[int, Exception]]]: ...
    def rollout_sinusoid(
        self,
        q0: _F,
        offset: list[float],
        amplitude: list[float],
        omega: list[float],
        phase: list[float],
        steps: int,
        threads: int | None = None,
        vehicles: dict[str, _F] | None = None,
        out: _F | None = None,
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

# -- closed-loop control (crates/python/src/control.rs) -----------------------------------------
# Dict arguments (controller, criterion, reference, gains, search) are built by
# python/fastrotor/control.py, which documents their keys.

class ClosedLoop:
    def __init__(
        self,
        vehicle: dict[str, Any],
        plant: str,
        scheme: str,
        dt: float,
        sequence: str,
        gyroscopic: bool,
        control_every: int,
        transient: float,
        controller: dict[str, Any],
        criterion: dict[str, Any],
    ) -> None: ...
    def period(self) -> float: ...
    def run(
        self, q0: _F, reference: dict[str, Any], gains: dict[str, Any], steps: int, record_every: int | None = None
    ) -> dict[str, Any]: ...
    def run_batch(
        self,
        q0: _F,
        reference: dict[str, Any],
        gains: list[dict[str, Any]],
        steps: int,
        record_every: int | None = None,
        threads: int | None = None,
    ) -> list[dict[str, Any]]: ...
    def margin(
        self,
        q0: _F,
        reference: dict[str, Any],
        gains: dict[str, Any],
        scaling: str,
        steps: int,
        search: dict[str, Any],
        threads: int | None = None,
    ) -> dict[str, Any]: ...

class ControlSession:
    def __init__(
        self,
        vehicle: dict[str, Any],
        sequence: str,
        controller: dict[str, Any],
        criterion: dict[str, Any],
        reference: dict[str, Any],
        gains: dict[str, Any],
        q0: _F,
        period: float,
        transient: float,
        record_every: int,
        record_rows: int,
    ) -> None: ...
    def update(self, q: _F) -> _F: ...
    def fail_non_finite(self, time: float) -> None: ...
    def time(self) -> float: ...
    def stopped(self) -> bool: ...
    def outcome(self) -> dict[str, Any]: ...

def allocate(
    vehicle: dict[str, Any], u_min: float, u_max: float, thrust: _F, torque: _F
) -> tuple[_F, npt.NDArray[np.float64]]: ...
def attitude_torque(
    compensation: str, inertia: _F, eta: _F, eta_dot: _F, eta_ddot_cmd: _F, sequence: str
) -> _F: ...
def reference_sample(reference: dict[str, Any], t: _F) -> dict[str, _F]: ...
def desired_attitude(
    force: _F, yaw: _F, max_tilt: float, hint: _F, sequence: str
) -> tuple[_F, npt.NDArray[np.bool_]]: ...
def reference_state(vehicle: dict[str, Any], sequence: str, max_tilt: float, reference: dict[str, Any], t: float) -> _F: ...
def search_margin(evaluate: Any, search: dict[str, Any]) -> dict[str, Any]: ...
