"""Linear-quadratic regulation about a trim (docs/design.md section 8).

:func:`lqr` linearizes a :class:`fastrotor.Simulator`'s model at ``(q_trim, u_trim)`` with its
exact Jacobians (:meth:`fastrotor.Simulator.jacobian`, or :meth:`~fastrotor.Simulator.step_jacobian`
for a sampled design) and solves the Riccati equation with scipy:

- continuous (``dt=None``): ``A^T S + S A - S B R^-1 B^T S + Q = 0``, ``K = R^-1 B^T S``;
- discrete (``dt`` s, zero-order hold over one step of the simulator's scheme):
  ``S = A^T S A - A^T S B (R + B^T S B)^-1 B^T S A + Q``, ``K = (R + B^T S B)^-1 B^T S A``.

The control is ``u = u_trim - K (z - z_trim)`` on the state ``z = q`` (or ``[q, rotor_speeds]``
with a first-order motor). scipy is needed (``fastrotor[mujoco]`` brings it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _checks

if TYPE_CHECKING:
    from ..simulator import Simulator


@dataclass(frozen=True)
class LQR:
    """The regulator of :func:`lqr`."""

    #: The gain ``K`` (n_rotors, nz).
    K: np.ndarray
    #: The Riccati solution ``S`` (nz, nz).
    S: np.ndarray
    #: The linearization the gain was designed on: ``A`` (nz, nz), ``B`` (nz, n_rotors).
    A: np.ndarray
    B: np.ndarray
    #: The closed-loop eigenvalues of ``A - B K`` (continuous: real parts < 0; discrete: inside
    #: the unit circle).
    eigenvalues: np.ndarray
    #: The trim: state ``z_trim`` (nz,) and command ``u_trim`` (n_rotors,).
    z_trim: np.ndarray
    u_trim: np.ndarray
    #: The design's sample time (None: continuous).
    dt: float | None

    def __call__(self, z: Any) -> np.ndarray:
        """``u = u_trim - K (z - z_trim)`` for ``z`` (..., nz) (batched over leading axes)."""
        x = _checks.floats("z", z)
        if x.ndim == 0 or x.shape[-1] != self.z_trim.shape[0]:
            raise _checks.shape_error("z", f"(..., {self.z_trim.shape[0]})", x)
        return self.u_trim - (x - self.z_trim) @ self.K.T


def _matrix(name: str, value: Any, size: int, definite: bool) -> np.ndarray:
    m = _checks.floats(name, value)
    if m.ndim == 1 and m.shape == (size,):
        m = np.diag(m)
    if m.shape != (size, size):
        raise _checks.shape_error(name, f"({size}, {size}) or its diagonal ({size},)", m)
    if not np.isfinite(m).all():
        raise ValueError(f"{name} must be finite, got {m}")
    if not np.allclose(m, m.T, rtol=1e-12, atol=0.0):
        raise ValueError(f"{name} must be symmetric, got {m}")
    eig = np.linalg.eigvalsh(m)
    if (definite and eig.min() <= 0.0) or eig.min() < -1e-12 * max(1.0, abs(eig).max()):
        kind = "positive definite" if definite else "positive semi-definite"
        raise ValueError(f"{name} must be {kind}, got eigenvalues {eig}")
    return m


def lqr(
    sim: Simulator,
    q_trim: Any,
    u_trim: Any,
    Q: Any,
    R: Any,
    dt: float | None = None,
    *,
    rotor_speeds: Any = None,
    wind: Any = None,
) -> LQR:
    """The LQR gain of ``sim``'s model linearized at ``q_trim`` (12,) and ``u_trim`` (n,)
    (e.g. from :func:`fastrotor.trim`), with state weight ``Q`` (nz, nz) (or its diagonal) and
    input weight ``R`` (n, n) (or its diagonal); continuous if ``dt`` is None, else discrete
    at sample time ``dt`` (one step of ``sim``'s scheme at that step). ``rotor_speeds`` and
    ``wind`` as :meth:`fastrotor.Simulator.jacobian` (the rotor speeds default to ``u_trim``).

    Raises ValueError naming the argument for bad weights, and when the Riccati equation has
    no stabilizing solution (an unstabilizable linearization)."""
    from ..simulator import Simulator

    try:
        import scipy.linalg as sla
    except ImportError as e:  # pragma: no cover - scipy comes with the test extras
        raise ImportError("fastrotor.control.lqr needs scipy: pip install 'fastrotor[mujoco]'") from e
    if not isinstance(sim, Simulator):
        raise TypeError(f"sim must be a fastrotor.Simulator, got {type(sim).__name__}")
    q = _checks.floats("q_trim", q_trim)
    if q.shape != (12,):
        raise _checks.shape_error("q_trim", "(12,)", q)
    n = sim.vehicle.n_rotors
    u = _checks.floats("u_trim", u_trim)
    if u.shape != (n,):
        raise _checks.shape_error("u_trim", f"({n},)", u)
    motor = not sim.vehicle.motor.is_ideal
    speeds = None
    if motor:
        speeds = u if rotor_speeds is None else _checks.floats("rotor_speeds", rotor_speeds)
    elif rotor_speeds is not None:
        raise ValueError("rotor_speeds must be None for a vehicle without a first-order motor")
    if dt is None:
        design = sim
        a, b = sim.jacobian(q, u, rotor_speeds=speeds, wind=wind)
    else:
        step = _checks.real("dt", dt)
        if not step > 0.0:
            raise ValueError(f"dt must be > 0 (s) or None, got {step}")
        design = Simulator(
            sim.vehicle,
            model=sim.model,
            scheme=sim.scheme,
            dt=step,
            sequence=sim.sequence,
            gyroscopic=sim.gyroscopic,
            rotor_acceleration=sim.rotor_acceleration,
            singularity_tolerance=sim.singularity_tolerance,
        )
        a, b = design.step_jacobian(q, u, rotor_speeds=speeds, wind=wind)
    nz = a.shape[0]
    qm = _matrix("Q", Q, nz, definite=False)
    rm = _matrix("R", R, n, definite=True)
    try:
        if dt is None:
            s = sla.solve_continuous_are(a, b, qm, rm)
            k = np.linalg.solve(rm, b.T @ s)
        else:
            s = sla.solve_discrete_are(a, b, qm, rm)
            k = np.linalg.solve(rm + b.T @ s @ b, b.T @ s @ a)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise ValueError(
            f"Q and R must admit a stabilizing Riccati solution for the {design.model} linearization "
            f"(is (A, B) stabilizable and (A, Q) detectable?): {e}"
        ) from None
    eig = np.linalg.eigvals(a - b @ k)
    z = q if speeds is None else np.concatenate([q, speeds])
    return LQR(k, s, a, b, eig, z, u.copy(), None if dt is None else float(dt))
