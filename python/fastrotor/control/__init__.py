"""Model-based tracking control (paper section 4.3): feedback-linearization PID with E-L or
r-E-L compensation, helix tracking, stability margins.

The controller lives in the Rust core (``crates/dynamics/src/control``, documented there
equation by equation); this module is its Python face and the MuJoCo closed loop. The
experiment of ``fastrotor control`` is in :mod:`fastrotor.experiments.closed_loop`.

Controller (one update every control period ``T_c = control_every dt``, zero-order hold)
---------------------------------------------------------------------------------------
- Outer loop: ``a_des = p_ddot_ref + Kp_p e_p + Ki_p int(e_p) + Kd_p e_v``; the rotor force
  ``f = m (a_des + g e3)`` gives the thrust ``T = f . R e3`` and the desired thrust axis
  ``z_d = f / |f|`` (tilted back to ``max_tilt``), whose rotation with the reference heading
  gives the desired attitude exactly for every Euler sequence (for ``zyx``: the reference yaw
  and the roll and pitch that point ``R e3`` along ``z_d``).
- Inner loop: ``eta_ddot_cmd = eta_ddot_ref + Kp e + Ki int(e) + Kd e_dot`` with
  ``e = wrap(eta_ref - eta)``; ``eta_dot_ref`` and ``eta_ddot_ref`` are the feed-forward of the
  reference alone (from its jerk, snap and yaw derivatives).
- Torque by dynamic inversion (``compensation``): ``"el"`` ``M = J_R a + C eta_dot - M_g``;
  ``"rel"`` ``M = W^-T (J_R a + C eta_dot) - M_g`` (the exact N-E inversion); ``"none"``
  ``M = J W a``.
- Allocation ``(T, M) -> u`` through the vehicle's allocation matrix (pseudo-inverse beyond four
  rotors), speeds clipped to ``speed_limits`` (default ``[0, 2 u_hover]``), saturation counted;
  anti-windup by conditional integration.

Stability criterion (:class:`Criterion`)
----------------------------------------
A closed-loop trajectory is *stable* when at every control sample the state is finite and away
from the Euler singularity, the attitude error ``max_i |e_i|`` stays below 0.5 rad, and no rotor
saturates at or after the transient (5 s): a too-fast sampled attitude loop grows into a bang-bang
limit cycle at the control rate whose attitude amplitude is tiny, bounded but not the designed
loop. Violations are reported per trajectory (``result.status``), never raised.
"""

from __future__ import annotations

from .gains import MAX_POLE as MAX_POLE
from .gains import PID, Gains
from .loop import (
    COMPENSATIONS,
    PLANTS,
    SCALINGS,
    ClosedLoop,
    ClosedLoopResult,
    ControlSession,
    Criterion,
    Job,
    Margin,
    allocate,
    attitude_torque,
    run_together,
)
from .lqr import LQR, lqr
from .mppi import MPPI
from .references import Helix, Hover, SampledTrajectory, Step, reference_state
from .references import References as References

__all__ = [
    "COMPENSATIONS",
    "LQR",
    "PLANTS",
    "SCALINGS",
    "ClosedLoop",
    "ClosedLoopResult",
    "ControlSession",
    "Criterion",
    "Gains",
    "Helix",
    "Hover",
    "Job",
    "MPPI",
    "Margin",
    "PID",
    "SampledTrajectory",
    "Step",
    "allocate",
    "attitude_torque",
    "lqr",
    "reference_state",
    "run_together",
]
