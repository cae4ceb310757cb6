""":class:`Stepper`: B trajectories stepped one call at a time under rotor speeds chosen from
the current state (reinforcement learning, model-predictive control, hardware in the loop).

The native state of every trajectory stays in Rust between calls; a call holds its
``(B, n_rotors)`` speeds over its steps (a zero-order hold, like a held rollout input), releases
the GIL and allocates nothing when given ``out``. Stepping N steps in any number of calls gives
bit for bit the samples of :meth:`fastrotor.Simulator.rollout` with the same held rows on the
same kernel: on the fast SIMD kernels (the default, every model) the states stay in the kernels'
lanes between calls and the samples equal a default rollout's; with ``kernel="reference"`` they
equal a ``kernel="reference"`` rollout's. :attr:`Stepper.kernel` names the engine.

``"ne-quat"`` forms its Euler angles only when ``q`` is read (:attr:`Stepper.q`,
:meth:`Stepper.read_q`, ``step(..., out=)``), not at every step (:meth:`Stepper.frame` needs
none). A read continues the angles from the trajectory's previous read (or its ``q0`` at the
reset), where a rollout continues them from the previous step's: read after every step, ``q``
equals the rollout's bit for bit; read every k steps, it still does as long as the angles move
by less than pi/sqrt(2) rad between reads (the motion stays on the branch: the conversion picks
the nearest of finitely many angle sets, and only that choice depends on the previous angles).
Read more rarely (a fast spin, say), the read may pick another 2 pi copy of an angle (or the
other solution) than the rollout: the same attitude and velocities, other angle values. Within
1e-7 rad of the singularity ``eta1`` is held at the previous read's (a rollout: the previous
step's). docs/design.md section 7 has the details.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from . import _checks, _core

if TYPE_CHECKING:
    from .simulator import Simulator

__all__ = ["Stepper"]


def _check_out(out: Any) -> np.ndarray:
    if not isinstance(out, np.ndarray):
        raise TypeError(f"out must be a numpy.ndarray, got {type(out).__name__}")
    if out.dtype != np.float64 or not out.flags.c_contiguous or not out.flags.writeable:
        raise ValueError(
            f"out must be a writable C-contiguous float64 array, got dtype {out.dtype}, "
            f"C-contiguous {out.flags.c_contiguous}, writable {out.flags.writeable}"
        )
    return out


class Stepper:
    """B trajectories of one :class:`fastrotor.Simulator`, made by
    :meth:`fastrotor.Simulator.stepper`.

    - :meth:`step` ``(u, steps=1, out=None)``: advance every running trajectory ``steps``
      steps under ``u`` (B, n_rotors) rad/s, held; with ``out`` (B, 12) also write the new
      ``q`` into it. ``u`` as a float64 C-contiguous array is read in place; anything else is
      converted first.
    - :attr:`q` (B, 12) canonical state (a copy; :meth:`read_q` ``(out)`` fills a buffer),
      :meth:`frame` ``(out=None)`` (B, 18) ``[p, v_world, R row-major, omega_body]`` from the
      native state (what a policy observes: no Euler angles),
      :attr:`time` (B,) s since each trajectory's reset (:meth:`read_time` ``(out)``).
    - :attr:`status` (B,) uint8: ``Stepper.OK`` (0), ``Stepper.SINGULAR`` (1, the Euler
      singularity of an Euler-angle model), ``Stepper.NON_FINITE`` (2); :attr:`stopped_at` (B,)
      the step at which a trajectory stopped (-1 while running). A stopped trajectory reads NaN
      and is no longer stepped until reset (the ``"ne-quat"`` model never stops at the
      singularity).
    - :meth:`reset` ``(mask, q0, rotor_speeds0=None, vehicles=None)``: restart the
      trajectories where ``mask`` (B,) is true from ``q0`` ((12,) for all of them, or (B, 12))
      at time 0.
    - With first-order motors (:attr:`has_motor`), the motor speeds are states integrated with
      ``q`` (bit-identical to a rollout's ``return_rotor_speeds``): :attr:`rotor_speeds`
      (B, n_rotors) rad/s (:meth:`read_rotor_speeds` ``(out)``), NaN for a stopped trajectory
      and, after a reset without ``rotor_speeds0``, until the next step (whose commands,
      clamped to the motor's bounds, start them, as a rollout's default).

    Thread safety: calls from several threads are serialized by a lock inside (each runs whole,
    with the GIL released, except calls of at most 16 trajectory-steps, which are cheaper with it
    held); they never interleave inside a step.
    """

    OK = 0
    SINGULAR = 1
    NON_FINITE = 2

    def __init__(self, core: _core.Stepper, simulator: Simulator) -> None:
        self._core = core
        self.simulator = simulator
        self.batch: int = core.batch
        self.n_rotors: int = core.n_rotors
        self.dt: float = core.dt
        #: The engine: "reference", "avx2" or "avx512".
        self.kernel: str = core.kernel
        #: Whether the vehicles have first-order motors (their speeds are states).
        self.has_motor: bool = core.has_motor
        self._step = core.step

    def __repr__(self) -> str:
        return f"Stepper(batch={self.batch}, model={self.simulator.model!r}, dt={self.dt})"

    def step(self, u: Any, steps: int = 1, out: np.ndarray | None = None) -> None:
        """Advance every running trajectory ``steps`` (int >= 0) steps under ``u``
        (B, n_rotors) rad/s held; with ``out`` (a writable C-contiguous float64 (B, 12) array)
        also write the new canonical ``q`` into it."""
        try:
            self._step(u, steps, out)
        except TypeError:
            # Not a float64 array (a list, float32, ...), or a bad steps / out: convert and
            # check, then call again (the error, if any, names the argument).
            # (steps checked here too: an OverflowError of the call below would escape the
            # handler beside this one.)
            steps = _checks.integer("steps", steps, minimum=0)
            if out is not None:
                _check_out(out)
            speeds = _checks.floats("u", u)
            if speeds.ndim != 2:
                raise _checks.shape_error("u", f"({self.batch}, {self.n_rotors})", speeds) from None
            self._core.step(speeds, steps, out)
        except OverflowError:
            _checks.integer("steps", steps, minimum=0)
            raise

    def reset(self, mask: Any, q0: Any, rotor_speeds0: Any = None, vehicles: Any = None) -> None:
        """Restart the trajectories where ``mask`` ((B,) bool) is true from ``q0`` ((12,) or
        (B, 12), finite) at time 0 with status ok; the others are untouched. With first-order
        motors, ``rotor_speeds0`` ((n_rotors,) or (B, n_rotors) rad/s, finite, >= 0; the
        unmasked rows ignored) restarts their motor speeds (None: the next step's commands,
        clamped, as a rollout's default). ``vehicles``: a :class:`fastrotor.VehicleBatch` (or
        sequence) of B vehicles whose masked rows replace those trajectories' vehicles (domain
        randomization per episode, motor time constants included; first-order motors stay
        first-order)."""
        m = self._mask(mask)
        x = _checks.floats("q0", q0, copy=False)  # only read (its masked rows)
        if x.shape == (12,):
            x = x[None, :]  # one row for all: the core reads the masked rows only
        elif x.shape != (self.batch, 12):
            raise _checks.shape_error("q0", f"(12,) or ({self.batch}, 12)", x)
        u0 = None
        if rotor_speeds0 is not None:
            u0 = _checks.floats("rotor_speeds0", rotor_speeds0)
            n = self.n_rotors
            if u0.shape == (n,):
                u0 = np.broadcast_to(u0, (self.batch, n))
            if u0.shape != (self.batch, n):
                raise _checks.shape_error("rotor_speeds0", f"({n},) or ({self.batch}, {n})", u0)
            u0 = np.ascontiguousarray(u0)
        if vehicles is not None:
            fleet = self.simulator._fleet(vehicles, self.batch)
            if fleet is not None:
                self._core.set_vehicles(m, fleet)
        self._core.reset(m, np.ascontiguousarray(x), u0)

    def _mask(self, mask: Any) -> np.ndarray:
        m = np.asarray(mask)
        if m.dtype != np.bool_:
            raise TypeError(f"mask must be a boolean array of shape ({self.batch},), got dtype {m.dtype}")
        if m.shape != (self.batch,):
            raise _checks.shape_error("mask", f"({self.batch},)", m)
        return np.ascontiguousarray(m)

    @property
    def q(self) -> np.ndarray:
        """Canonical ``q`` (B, 12) (a copy; NaN rows for stopped trajectories). For
        ``"ne-quat"`` converted now, the angles continued from the previous read (module
        docstring)."""
        return self._core.read_q()

    def read_q(self, out: np.ndarray) -> np.ndarray:
        """Write canonical ``q`` into ``out`` (a writable C-contiguous float64 (B, 12) array)
        and return it."""
        return self._core.read_q(_check_out(out))

    def frame(self, out: np.ndarray | None = None) -> np.ndarray:
        """The body frame of every trajectory, float64 (B, 18): per row ``[p (3), v_world (3),
        R (9), omega_body (3)]``, with ``v_world = p_dot`` (m/s, world frame), ``R`` the
        body-to-world rotation row-major (``R.reshape(3, 3)``) and ``omega_body`` the body rates
        (rad/s). Computed in Rust from the native state of the model, without the Euler
        angles for ``"ne-quat"`` (``R`` of its quaternion, valid through pitch = 90 deg); for
        the Euler-angle models ``R = R(eta)`` and ``omega = W(eta) eta_dot`` (docs/design.md
        section 2), equal to :func:`fastrotor.kinematics.rotation_matrix` and ``w_matrix`` of
        :attr:`q` to rounding. NaN rows for stopped trajectories. ``out``: a writable
        C-contiguous float64 (B, 18) array to fill and return (no allocation). The GIL is
        released (but for batches of at most 16, where releasing it costs more)."""
        if out is None:
            return self._core.read_frame()
        return self._core.read_frame(_check_out(out))

    @property
    def rotor_speeds(self) -> np.ndarray:
        """Motor speeds (B, n_rotors), rad/s (a copy; NaN rows for stopped trajectories and
        until the first step after a reset without ``rotor_speeds0``). Only with first-order
        motors (:attr:`has_motor`)."""
        return self._core.read_rotor_speeds()

    def read_rotor_speeds(self, out: np.ndarray) -> np.ndarray:
        """Write :attr:`rotor_speeds` into ``out`` (a writable C-contiguous float64
        (B, n_rotors) array) and return it."""
        return self._core.read_rotor_speeds(_check_out(out))

    @property
    def time(self) -> np.ndarray:
        """Time since each trajectory's reset (B,), s."""
        return self._core.read_time()

    def read_time(self, out: np.ndarray) -> np.ndarray:
        """Write :attr:`time` into ``out`` (a writable float64 (B,) array) and return it."""
        return self._core.read_time(_check_out(out))

    @property
    def status(self) -> np.ndarray:
        """Per trajectory (B,) uint8: ``OK`` 0, ``SINGULAR`` 1, ``NON_FINITE`` 2."""
        return self._core.read_status()[0]

    @property
    def stopped_at(self) -> np.ndarray:
        """Per trajectory (B,) int64: the step at which it stopped, -1 while running."""
        return self._core.read_status()[1]
