# Type stubs of the compiled module fastrotor._core (crates/python). Kept by hand and checked
# against the module by `python -m mypy.stubtest fastrotor._core`.
#
# Arguments typed with a `_...Like` protocol are Python objects whose attributes Rust reads
# (`#[derive(FromPyObject)]` in crates/python/src): the package passes its own Vehicle,
# VehicleBatch, Gains, Criterion and reference objects as they are.
from collections.abc import Callable, Sequence
from typing import Protocol, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "MODELS",
    "ALL_MODELS",
    "MODEL_ALIASES",
    "SCHEMES",
    "SCHEME_ALIASES",
    "ORDERS",
    "SEQUENCES",
    "KERNELS",
    "LAYOUTS",
    "PRESETS",
    "COMPENSATIONS",
    "SCALINGS",
    "GYROSCOPIC_SUMS",
    "sequence_name",
    "scaling_name",
    "VehicleParams",
    "preset",
    "validate_vehicle",
    "hover_speed",
    "allocation_matrix",
    "layout",
    "SimConfig",
    "Simulator",
    "Stepper",
    "EnvKernel",
    "linearize",
    "trim",
    "rotation_matrix",
    "w_matrix",
    "w_partials",
    "singularity_distance",
    "coriolis",
    "euler_from_rotation",
    "validate_reference",
    "reference_sample",
    "ControllerConfig",
    "allocate",
    "attitude_torque",
    "desired_attitude",
    "reference_state",
    "ClosedLoopConfig",
    "ClosedLoop",
    "Summary",
    "Records",
    "Outcome",
    "ControlSession",
    "MarginSearch",
    "MarginResult",
    "search_margin",
    "rollout_cost",
]

__version__: str

_F = npt.NDArray[np.float64]

# -- the names the module accepts (crates/python/src/names.rs) ---------------------------------

MODELS: tuple[str, ...]
ALL_MODELS: tuple[str, ...]
MODEL_ALIASES: dict[str, str]
SCHEMES: tuple[str, ...]
SCHEME_ALIASES: dict[str, str]
ORDERS: dict[str, int]
SEQUENCES: tuple[str, ...]
KERNELS: tuple[str, ...]
LAYOUTS: tuple[str, ...]
PRESETS: tuple[str, ...]
COMPENSATIONS: tuple[str, ...]
SCALINGS: tuple[str, ...]
GYROSCOPIC_SUMS: tuple[str, ...]

def sequence_name(name: str) -> str: ...
def scaling_name(name: str) -> str: ...

# -- what Rust reads from Python objects --------------------------------------------------------

class _RotorLike(Protocol):
    @property
    def position(self) -> Sequence[float]: ...
    @property
    def spin(self) -> float: ...

class _MotorLike(Protocol):
    @property
    def time_constant(self) -> float: ...
    @property
    def speed_min(self) -> float: ...
    @property
    def speed_max(self) -> float: ...

class _DragLike(Protocol):
    @property
    def linear(self) -> Sequence[float]: ...
    @property
    def parasitic(self) -> Sequence[float]: ...
    @property
    def rotor(self) -> Sequence[float]: ...

class _VehicleLike(Protocol):
    """A fastrotor.Vehicle: inertia a float64 (3, 3) array."""

    @property
    def mass(self) -> float: ...
    @property
    def inertia(self) -> _F: ...
    @property
    def rotors(self) -> Sequence[_RotorLike]: ...
    @property
    def k_thrust(self) -> float: ...
    @property
    def k_drag(self) -> float: ...
    @property
    def rotor_inertia(self) -> float: ...
    @property
    def gravity(self) -> float: ...
    @property
    def motor(self) -> _MotorLike: ...
    @property
    def drag(self) -> _DragLike: ...
    @property
    def gyroscopic_sum(self) -> str: ...

class _VehicleBatchLike(Protocol):
    """A fastrotor.VehicleBatch: C-contiguous float64 arrays with a leading batch axis."""

    @property
    def mass(self) -> _F: ...
    @property
    def inertia(self) -> _F: ...
    @property
    def positions(self) -> _F: ...
    @property
    def spins(self) -> _F: ...
    @property
    def k_thrust(self) -> _F: ...
    @property
    def k_drag(self) -> _F: ...
    @property
    def motor_time_constant(self) -> _F: ...
    @property
    def motor_speed_min(self) -> _F: ...
    @property
    def motor_speed_max(self) -> _F: ...
    @property
    def drag_linear(self) -> _F: ...
    @property
    def drag_parasitic(self) -> _F: ...
    @property
    def drag_rotor(self) -> _F: ...
    @property
    def rotor_inertia(self) -> _F: ...
    @property
    def gravity(self) -> _F: ...
    @property
    def gyroscopic_sum(self) -> str: ...

class _PidLike(Protocol):
    @property
    def kp(self) -> Sequence[float]: ...
    @property
    def ki(self) -> Sequence[float]: ...
    @property
    def kd(self) -> Sequence[float]: ...

class _GainsLike(Protocol):
    @property
    def position(self) -> _PidLike: ...
    @property
    def attitude(self) -> _PidLike: ...

class _CriterionLike(Protocol):
    @property
    def max_attitude_error(self) -> float: ...
    @property
    def stop_on_violation(self) -> bool: ...
    @property
    def singularity_tolerance(self) -> float: ...
    @property
    def saturation_after_transient(self) -> bool: ...

class _HoverLike(Protocol):
    @property
    def position(self) -> Sequence[float]: ...
    @property
    def yaw(self) -> float: ...

class _StepLike(Protocol):
    @property
    def start(self) -> Sequence[float]: ...
    @property
    def end(self) -> Sequence[float]: ...
    @property
    def time(self) -> float: ...
    @property
    def yaw_start(self) -> float: ...
    @property
    def yaw_end(self) -> float: ...

class _HelixLike(Protocol):
    @property
    def radius(self) -> float: ...
    @property
    def rate(self) -> float: ...
    @property
    def climb(self) -> float: ...
    @property
    def start(self) -> Sequence[float]: ...
    @property
    def yaw(self) -> str: ...
    @property
    def yaw0(self) -> float: ...

class _SampledLike(Protocol):
    """p, v, a, jerk, snap: float64 (N, 3); yaw, yaw_rate, yaw_acc: float64 (N,)."""

    @property
    def p(self) -> _F: ...
    @property
    def v(self) -> _F: ...
    @property
    def a(self) -> _F: ...
    @property
    def jerk(self) -> _F: ...
    @property
    def snap(self) -> _F: ...
    @property
    def yaw(self) -> _F: ...
    @property
    def yaw_rate(self) -> _F: ...
    @property
    def yaw_acc(self) -> _F: ...
    @property
    def dt(self) -> float: ...
    @property
    def t0(self) -> float: ...

# A fastrotor.control Hover, Step, Helix or SampledTrajectory (told apart by their attributes).
_ReferenceLike = _SampledLike | _StepLike | _HelixLike | _HoverLike

# -- vehicles (vehicle.rs) -----------------------------------------------------------------------

@final
class VehicleParams:
    @property
    def mass(self) -> float: ...
    @property
    def inertia(self) -> _F: ...
    @property
    def positions(self) -> _F: ...
    @property
    def spins(self) -> _F: ...
    @property
    def k_thrust(self) -> float: ...
    @property
    def k_drag(self) -> float: ...
    @property
    def rotor_inertia(self) -> float: ...
    @property
    def gravity(self) -> float: ...
    @property
    def motor(self) -> tuple[float, float, float]: ...
    @property
    def drag(self) -> tuple[list[float], list[float], list[float]]: ...
    @property
    def gyroscopic_sum(self) -> str: ...

def preset(name: str) -> VehicleParams: ...
def validate_vehicle(vehicle: _VehicleLike) -> None: ...
def hover_speed(vehicle: _VehicleLike) -> float: ...
def allocation_matrix(vehicle: _VehicleLike) -> _F: ...
def layout(
    kind: str, arm: float, spins: Sequence[float] | None = None
) -> tuple[list[tuple[float, float, float]], list[float]]: ...

# -- simulation (simulator.rs) ------------------------------------------------------------------

@final
class SimConfig:
    def __new__(
        cls,
        *,
        model: str,
        scheme: str,
        dt: float,
        sequence: str,
        gyroscopic: bool,
        rotor_acceleration: bool,
        singularity_tolerance: float,
        record_every: int,
        record: str,
    ) -> SimConfig: ...
    @property
    def model(self) -> str: ...
    @property
    def scheme(self) -> str: ...
    @property
    def order(self) -> int: ...
    @property
    def sequence(self) -> str: ...
    @property
    def dt(self) -> float: ...

_Failures = list[tuple[int, Exception]]

@final
class Simulator:
    def __new__(cls, vehicle: _VehicleLike, config: SimConfig, kernel: str) -> Simulator: ...
    @property
    def config(self) -> SimConfig: ...
    @property
    def kernel(self) -> str: ...
    def samples(self, steps: int) -> int: ...
    def rollout_held(
        self,
        q0: _F,
        u: _F,
        threads: int | None = None,
        vehicles: _VehicleBatchLike | None = None,
        out: _F | None = None,
    ) -> tuple[_F, _Failures]: ...
    def rollout_held_shared(
        self,
        q0: _F,
        u: _F,
        threads: int | None = None,
        vehicles: _VehicleBatchLike | None = None,
        out: _F | None = None,
    ) -> tuple[_F, _Failures]: ...
    def rollout_sinusoid(
        self,
        q0: _F,
        offset: Sequence[float],
        amplitude: Sequence[float],
        omega: Sequence[float],
        phase: Sequence[float],
        steps: int,
        threads: int | None = None,
        vehicles: _VehicleBatchLike | None = None,
        out: _F | None = None,
    ) -> tuple[_F, _Failures]: ...
    def derivative(self, q: _F, u: _F, u_dot: _F | None = None) -> _F: ...
    def rollout_effects(
        self,
        q0: _F,
        steps: int,
        u_held: _F | None = None,
        u_shared: _F | None = None,
        u_sine: Sequence[Sequence[float]] | None = None,
        rotor_speeds0: _F | None = None,
        wind_held: _F | None = None,
        wind_sine: Sequence[Sequence[float]] | None = None,
        threads: int | None = None,
        vehicles: _VehicleBatchLike | None = None,
        out: _F | None = None,
        return_speeds: bool = True,
    ) -> tuple[_F, _F | None, _Failures]: ...
    def derivative_effects(
        self,
        q: _F,
        u: _F,
        rotor_speeds: _F | None = None,
        u_dot: _F | None = None,
        wind: _F | None = None,
    ) -> tuple[_F, _F | None]: ...
    def stepper(
        self,
        q0: _F,
        vehicles: _VehicleBatchLike | None = None,
        rotor_speeds0: _F | None = None,
        wind: _F | None = None,
    ) -> Stepper: ...

# -- linearization and trim (jacobian.rs) ---------------------------------------------------------

def linearize(
    sim: Simulator,
    map: str,
    q: _F,
    u: _F,
    rotor_speeds: _F | None = None,
    wind: _F | None = None,
) -> tuple[_F, _F, _F]: ...
def trim(
    sim: Simulator, velocity: Sequence[float], yaw_rate: float, wind: Sequence[float]
) -> tuple[_F, _F, int, float]: ...

# -- the stepper (stepper.rs) --------------------------------------------------------------------

@final
class Stepper:
    @property
    def batch(self) -> int: ...
    @property
    def n_rotors(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def kernel(self) -> str: ...
    @property
    def has_motor(self) -> bool: ...
    def step(self, u: _F, steps: int = 1, out: _F | None = None) -> None: ...
    def reset(self, mask: npt.NDArray[np.bool_], q0: _F, rotor_speeds0: _F | None = None) -> None: ...
    def read_rotor_speeds(self, out: _F | None = None) -> _F: ...
    def set_vehicles(self, mask: npt.NDArray[np.bool_], vehicles: _VehicleBatchLike) -> None: ...
    def read_q(self, out: _F | None = None) -> _F: ...
    def read_frame(self, out: _F | None = None) -> _F: ...
    def read_time(self, out: _F | None = None) -> _F: ...
    def read_status(self) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]: ...

# -- the RL environments' kernel (envs.rs) -------------------------------------------------------

@final
class EnvKernel:
    def __new__(
        cls,
        *,
        n_rotors: int,
        action_mode: str,
        motor: bool,
        step_time: float,
        box_half_width: float,
        max_tilt: float,
        max_episode_steps: int,
        hover: Sequence[float] | None = None,
        helix: Sequence[float] | None = None,
    ) -> EnvKernel: ...
    @property
    def action_size(self) -> int: ...
    @property
    def obs_size(self) -> int: ...
    @property
    def n_rotors(self) -> int: ...
    def actions(
        self,
        actions: npt.NDArray[np.float32] | _F,
        frame: _F,
        hover: _F,
        weight: _F,
        inertia: _F,
        alloc_pinv: _F,
        applied: _F,
        speeds: _F,
    ) -> None: ...
    def evaluate(
        self,
        frame: _F,
        hover: _F,
        rotor_speeds: _F | None,
        last_action: _F,
        steps: npt.NDArray[np.int64],
        phase: _F | None,
        resetting: npt.NDArray[np.bool_] | None,
        obs: npt.NDArray[np.float32],
        reward: _F,
        terminated: npt.NDArray[np.bool_],
        truncated: npt.NDArray[np.bool_],
    ) -> None: ...

# -- cost rollouts (cost.rs) ----------------------------------------------------------------------

def rollout_cost(
    sim: Simulator,
    q0: _F,
    q: _F,
    q_final: _F,
    r: _F,
    reference: _F,
    u_ref: _F,
    u_held: _F | None = None,
    u_shared: _F | None = None,
    u_sine: list[_F] | None = None,
    steps: int | None = None,
    threads: int | None = None,
    vehicles: _VehicleBatchLike | None = None,
) -> tuple[_F, _F, _Failures]: ...

# -- kinematics (kinematics.rs) -----------------------------------------------------------------

def rotation_matrix(eta: _F, sequence: str) -> _F: ...
def w_matrix(eta: _F, sequence: str) -> _F: ...
def w_partials(eta: _F, sequence: str) -> _F: ...
def singularity_distance(eta: _F, sequence: str) -> _F: ...
def coriolis(eta: _F, eta_dot: _F, inertia: _F, sequence: str) -> _F: ...
def euler_from_rotation(rotation: _F, hint: _F, sequence: str, continuous: bool) -> _F: ...

# -- references (reference.rs) ------------------------------------------------------------------

def validate_reference(reference: _ReferenceLike) -> None: ...
def reference_sample(reference: _ReferenceLike, t: _F) -> dict[str, _F]: ...

# -- the controller (controller.rs) -------------------------------------------------------------

@final
class ControllerConfig:
    def __new__(
        cls,
        vehicle: _VehicleLike,
        *,
        compensation: str,
        speed_limits: tuple[float, float] | None,
        max_tilt: float,
        gyroscopic: bool,
        anti_windup: bool,
        attitude_hold: tuple[float, float, float] | None = None,
        motor_lead: float | None = None,
    ) -> ControllerConfig: ...
    @property
    def compensation(self) -> str: ...
    @property
    def speed_limits(self) -> tuple[float, float]: ...
    @property
    def attitude_hold(self) -> list[float] | None: ...
    @property
    def motor_lead(self) -> float | None: ...

def allocate(
    vehicle: _VehicleLike, speed_limits: tuple[float, float] | None, thrust: _F, torque: _F
) -> tuple[_F, _F]: ...
def attitude_torque(compensation: str, inertia: _F, eta: _F, eta_dot: _F, eta_ddot_cmd: _F, sequence: str) -> _F: ...
def desired_attitude(
    force: _F, yaw: _F, max_tilt: float, hint: _F, sequence: str
) -> tuple[_F, npt.NDArray[np.bool_]]: ...
def reference_state(
    vehicle: _VehicleLike, sequence: str, max_tilt: float, reference: _ReferenceLike, t: float
) -> _F: ...

# -- closed loops (control.rs, session.rs, margin.rs) --------------------------------------------

@final
class ClosedLoopConfig:
    def __new__(
        cls,
        *,
        plant: str,
        scheme: str,
        dt: float,
        sequence: str,
        gyroscopic: bool,
        control_every: int,
        transient: float,
        criterion: _CriterionLike,
        rotor_acceleration: bool = False,
    ) -> ClosedLoopConfig: ...
    @property
    def plant(self) -> str: ...
    @property
    def scheme(self) -> str: ...
    @property
    def sequence(self) -> str: ...
    @property
    def period(self) -> float: ...

@final
class Summary:
    @property
    def status(self) -> str: ...
    @property
    def stable(self) -> bool: ...
    @property
    def time(self) -> float | None: ...
    @property
    def max_attitude_error(self) -> float: ...
    @property
    def position_rmse(self) -> float: ...
    @property
    def attitude_rmse(self) -> float: ...
    @property
    def saturated_samples(self) -> int: ...
    @property
    def control_samples(self) -> int: ...
    @property
    def rmse_samples(self) -> int: ...

@final
class Records:
    @property
    def t(self) -> _F: ...
    @property
    def q(self) -> _F: ...
    @property
    def p_ref(self) -> _F: ...
    @property
    def eta_ref(self) -> _F: ...
    @property
    def attitude_error(self) -> _F: ...
    @property
    def u(self) -> _F: ...
    @property
    def saturated(self) -> _F: ...

@final
class Outcome:
    @property
    def summary(self) -> Summary: ...
    @property
    def records(self) -> Records | None: ...

@final
class MarginSearch:
    def __new__(
        cls, *, start: float, growth: float, max_scale: float, min_scale: float, rel_tol: float, points: int
    ) -> MarginSearch: ...

@final
class MarginResult:
    @property
    def margin(self) -> float: ...
    @property
    def unstable(self) -> float: ...
    @property
    def evaluations(self) -> int: ...
    @property
    def batches(self) -> int: ...
    @property
    def monotone(self) -> bool: ...

@final
class ClosedLoop:
    def __new__(cls, vehicle: _VehicleLike, config: ClosedLoopConfig, controller: ControllerConfig) -> ClosedLoop: ...
    def run(
        self, q0: _F, reference: _ReferenceLike, gains: _GainsLike, steps: int, record_every: int | None = None
    ) -> Outcome: ...
    def run_batch(
        self,
        q0: _F,
        reference: _ReferenceLike,
        gains: Sequence[_GainsLike],
        steps: int,
        record_every: int | None = None,
        threads: int | None = None,
    ) -> list[Outcome]: ...
    def margin(
        self,
        q0: _F,
        reference: _ReferenceLike,
        gains: _GainsLike,
        scaling: str,
        steps: int,
        search: MarginSearch,
        threads: int | None = None,
    ) -> MarginResult: ...

@final
class ControlSession:
    def __new__(
        cls,
        closed_loop: ClosedLoop,
        q0: _F,
        reference: _ReferenceLike,
        gains: _GainsLike,
        steps: int,
        record_every: int | None,
    ) -> ControlSession: ...
    def update(self, q: _F) -> _F: ...
    def fail_non_finite(self, time: float) -> None: ...
    @property
    def time(self) -> float: ...
    @property
    def stopped(self) -> bool: ...
    def outcome(self) -> Outcome: ...

def search_margin(evaluate: Callable[[list[float]], list[bool]], search: MarginSearch) -> MarginResult: ...
