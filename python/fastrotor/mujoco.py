"""The independent multibody reference: any `Vehicle` as a MuJoCo model.

The paper checks its models against Simscape Multibody (section 4.2); this project uses MuJoCo
(PyPI ``mujoco``, the optional extra ``fastrotor[mujoco]``). Nothing here uses the equations of
docs/design.md section 3: MuJoCo gets only the structure, the masses and inertias, gravity and the
rotor forces, and its own multibody dynamics produce the rest.

What is modelled (:func:`build_mjcf`)
-------------------------------------
- ``frame``: a body on a free joint. The free-joint origin is the vehicle's centre of mass, our
  ``p``; the body axes are our body frame (x forward, y left, z up).
- ``rotor{i}``: one body per rotor, at ``r_i`` in the frame, on a hinge about body ``+z`` (the
  rotor axis), with its centre of mass on the axis and inertia ``diag(It, It, Jr)``: ``Jr`` is
  the vehicle's ``rotor_inertia``, ``It = Jr / 2`` (a thin disc) and its mass ``m_r`` is
  ``rotor_mass`` (default 1 % of the vehicle's mass, e.g. 12 g for the ``paper`` preset, a
  propeller's mass). The rotors are axisymmetric about their hinges, so spinning them does not
  move the composite centre of mass or change the composite inertia.
- The frame body gets the rest: mass ``m - n m_r``, the centre of mass and the full inertia
  (``fullinertia``) that make the composite mass, centre of mass (at the free-joint origin) and
  inertia about it equal the vehicle's ``m``, ``0`` and ``J`` to round-off
  (:func:`composite_inertia` recomputes them from the compiled model).
- Per rotor, four actuators (``ctrl`` is set every step and held over it):

  * ``aero{i}``: a site actuator at the rotor hub with ``gear = (0, 0, k, 0, 0, -s_i b)`` in the
    rotor's own frame and ``ctrl = u_i^2``: thrust ``k u_i^2`` along the rotor axis and the
    aerodynamic drag torque ``b u_i^2`` opposing the rotor's spin, applied to the rotor body and
    re-evaluated at every RK4 stage, so they follow the body.
  * ``drive{i}``: a hinge motor (the rotor's electric motor, acting between frame and rotor),
    feed-forward torque ``ctrl = s_i b u_i^2``, the torque that holds the rotor at speed against
    its drag.
  * ``servo{i}`` and ``phase{i}``: a PD servo on the hinge that drives the rotor's speed
    relative to the frame to ``s_i u_i``: ``servo{i}`` is a velocity servo
    ``kv (s_i u_i - qvel_i)`` and ``phase{i}`` an integrator actuator whose activation integrates
    the commanded speed into a phase reference ``theta_ref`` and pushes ``kp (theta_ref -
    qpos_i)``. The phase term is integral action on the speed: it cancels the steady speed error
    that a pure velocity servo keeps whenever the frame's yaw accelerates (the motor must then
    also spin the rotor up with the frame, a torque the feed-forward does not know), which would
    make MuJoCo's error first order in the step. Gains in units of the MuJoCo step ``h``:
    ``kv = 2 Jr / h``, ``kp = Jr / h^2`` (a double pole at ``-1/h``, well inside RK4's stability
    region; a tracking error decays by about 0.4 per step).

  The yaw reaction torque (the motors' reaction on the frame), the gyroscopic torque and the
  reaction to rotor acceleration all come out of MuJoCo's multibody dynamics.
- The unsigned gyroscopic sum (``vehicle.gyroscopic_sum == "unsigned"``, docs/design.md section
  7): every hinge spins counter-clockwise (the servos drive ``qvel_i`` to ``+u_i``, ``h_i = +1``
  below in place of ``s_i``), so the rotor momenta add up, while ``aero{i}`` and ``drive{i}``
  keep ``s_i``: the frame still feels the yaw drag reaction ``-s_i b u_i^2`` (for a rotor with
  ``s_i = -1`` the aerodynamic torque on the rotor then points along its spin, which is the
  hypothesis's fiction, not a physical propeller). MuJoCo's dynamics then produce
  ``-Jr (omega x e3) sum u_i`` and, under rotor acceleration, ``-Jr sum u_dot_i e3``, the
  unsigned variant of our models, without our formula. With the signed default ``h_i = s_i``. The commanded
  ``u`` sets the thrust and drag; the achieved hinge speeds are read back and their worst
  relative deviation from the command is reported (:attr:`MujocoResult.max_rotor_speed_deviation`).
- First-order motors and drag (docs/design.md section 7), when the vehicle has them: the motor
  state ``u_m`` follows ``u_m_dot = (clamp(u_cmd, u_min, u_max) - u_m) / tau_m``, integrated in
  closed form over each MuJoCo step (the command is held over the sample); over each step the
  aerodynamic controls are the exact step means of ``u_m^2`` and the hinge servos track the step
  mean of ``u_m`` (the phase reference integrates it exactly), so the rotors spin up as the motor
  does and the reaction of their acceleration, ``-Jr sum s_i u_m_dot_i e3``, reaches the frame
  through the hinges. The drag forces (rotor H-forces at the hubs, parasitic drag at the centre
  of mass, linear drag, with the plant's ``wind``) are applied to the frame body with
  ``mj_applyFT`` from the state at the start of each MuJoCo step.
- ``<option integrator="RK4" timestep="h" gravity="0 0 -g"/>``, contacts disabled (and every
  geom has ``contype = conaffinity = 0``; the geoms are only for viewing),
  ``inertiafromgeom="false"``, no fluid forces, no joint damping or armature.

Inputs and time (:class:`MujocoPlant`)
--------------------------------------
Rotor speeds are an array ``u`` of shape ``(N, n_rotors)`` in rad/s, sample ``k`` held constant
over ``[k dt, (k + 1) dt)`` (zero-order hold). MuJoCo holds ``ctrl`` over a step, and the Rust
rollouts hold array inputs over a step, so passing the same array to both makes the inputs
match exactly. With ``substeps > 1`` MuJoCo takes ``substeps`` steps of ``h = dt / substeps`` per
sample, still with the sample's speeds held (the servo gains follow ``h``). Because the command
is piecewise constant, its derivative inside a step is zero and the feed-forward has no
``Jr u_dot`` term; a jump of the command between samples is followed by the servo within a
few steps, and the reaction torque of that rotor acceleration acts on the frame, as it would on
a real vehicle.

State conventions
-----------------
Our canonical ``q = [p, eta, p_dot, eta_dot]`` (docs/design.md section 1) maps to MuJoCo's free joint
as ``qpos = [p, quat(R(eta))]`` (quaternion ``w, x, y, z``, body to world) and
``qvel = [p_dot, omega]`` with the linear velocity in the world frame and the angular velocity
``omega = W(eta) eta_dot`` in the body frame (MuJoCo's free-joint convention, pinned by a test).
Back, ``eta`` is the chosen sequence's Euler angles of the quaternion's rotation
(:func:`fastrotor.kinematics.euler_from_rotation`, the Rust core's inversion): of the two sets
each rotation has away from the singularity, and their ``2 pi`` copies, the one nearest the
previous sample's, starting from the initial state's, so that the angles are continuous across
+-pi (never wrapped, as in our models); ``eta_dot = W(eta)^-1 omega``. A trajectory passing
through the Euler singularity has no continuous Euler-angle representation; MuJoCo's quaternion
state is not affected by it.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

import mujoco
import numpy as np

from . import _core
from .kinematics import SEQUENCES, euler_from_rotation, rotation_matrix, w_matrix
from .vehicle import Drag, Motor, Rotor, Vehicle

__all__ = ["MujocoPlant", "MujocoPlantBatch", "MujocoResult", "build_mjcf", "composite_inertia"]
# Rotor servo gains in units of the MuJoCo step h: kv = _SERVO_DAMPING Jr / h,
# kp = _SERVO_STIFFNESS Jr / h^2 (a double pole at -1/h).
_SERVO_DAMPING = 2.0
_SERVO_STIFFNESS = 1.0
# Default rotor mass as a fraction of the vehicle mass.
_ROTOR_MASS_FRACTION = 0.01
#: Without drag, a sample of at least this many copies of a MujocoPlantBatch is one threaded
#: ``mujoco.rollout`` call; fewer copies step their own MjData (measured at load 16, CPU per
#: copy and period: 2 copies 1160 us stepped each / 1420 us by rollout, 48 copies 214 / 194 us;
#: the results are the same either way).
ROLLOUT_MIN_COPIES = 8
# Below this command (rad/s) the rotor-speed deviation is measured in rad/s, not relative.
_SPEED_FLOOR = 1.0


def _invalid(name: str, expected: str, got: Any) -> ValueError:
    return ValueError(f"invalid {name}: expected {expected}, got {got!r}")


def _invalid_shape(name: str, expected: str, got: Any) -> ValueError:
    return ValueError(f"invalid shape of {name}: expected {expected}, got {got}")


def _positive_finite(name: str, value: Any, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise _invalid(name, f"a finite number > 0 ({unit})", value) from None
    if not (math.isfinite(v) and v > 0.0):
        raise _invalid(name, f"a finite number > 0 ({unit})", value)
    return v


def _check_sequence(sequence: Any) -> str:
    if not isinstance(sequence, str):
        raise _invalid("sequence", f"one of {', '.join(SEQUENCES)}", sequence)
    return _core.sequence_name(sequence)


def _check_substeps(substeps: Any) -> int:
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise _invalid("substeps", "an integer >= 1", substeps)
    return int(substeps)


def _validated(vehicle: Any) -> Vehicle:
    """``vehicle`` as a :class:`fastrotor.Vehicle`, validated by the Rust core (a duck-typed
    vehicle, with the same attributes, is converted)."""
    if isinstance(vehicle, Vehicle):
        return vehicle
    return Vehicle(
        mass=vehicle.mass,
        inertia=vehicle.inertia,
        rotors=tuple(Rotor(tuple(r.position), r.spin) for r in vehicle.rotors),
        k_thrust=vehicle.k_thrust,
        k_drag=vehicle.k_drag,
        rotor_inertia=vehicle.rotor_inertia,
        gravity=vehicle.gravity,
        motor=getattr(vehicle, "motor", Motor()),
        drag=getattr(vehicle, "drag", Drag()),
        gyroscopic_sum=getattr(vehicle, "gyroscopic_sum", "signed"),
    )


@dataclasses.dataclass(frozen=True)
class _Params:
    """The vehicle's parameters as arrays, from a vehicle the Rust core validated."""

    mass: float
    inertia: np.ndarray  # (3, 3)
    positions: np.ndarray  # (n, 3)
    spins: np.ndarray  # (n,)
    hinges: np.ndarray  # (n,): each hinge's spin direction h_i, s_i (signed) or +1 (unsigned)
    k_thrust: float
    k_drag: float
    rotor_inertia: float
    gravity: float
    motor: Motor = dataclasses.field(default_factory=Motor)
    drag: Drag = dataclasses.field(default_factory=Drag)

    @property
    def n_rotors(self) -> int:
        return len(self.spins)

    @classmethod
    def of(cls, vehicle: Any) -> _Params:
        v = _validated(vehicle)
        # The one check of MuJoCo's own: a spinning rotor body needs an inertia about its hinge
        # (Jr = 0 is valid for our models).
        rotor_inertia = _positive_finite(
            "vehicle.rotor_inertia", v.rotor_inertia, "kg m^2 (the MuJoCo model spins a rotor body)"
        )
        inertia = np.array(v.inertia, dtype=float)
        return cls(
            mass=float(v.mass),
            inertia=0.5 * (inertia + inertia.T),  # symmetric to 1e-12 (relative) already
            positions=np.array([r.position for r in v.rotors], dtype=float),
            spins=np.array([float(r.spin) for r in v.rotors]),
            hinges=np.array([float(r.spin) if v.gyroscopic_sum == "signed" else 1.0 for r in v.rotors]),
            k_thrust=float(v.k_thrust),
            k_drag=float(v.k_drag),
            rotor_inertia=rotor_inertia,
            gravity=float(v.gravity),
            motor=v.motor,
            drag=v.drag,
        )


@dataclasses.dataclass(frozen=True)
class _FrameInertial:
    """Mass properties of the frame body and of each rotor body (body frame, SI)."""

    frame_mass: float
    frame_com: np.ndarray  # (3,)
    frame_inertia: np.ndarray  # (3, 3) about frame_com
    rotor_mass: float
    rotor_diag: np.ndarray  # (3,): (It, It, Jr) about the rotor's centre (its hub)


def _point_inertia(mass: float, r: np.ndarray) -> np.ndarray:
    """Inertia of a point mass at ``r`` about the origin: ``m (|r|^2 I - r r^T)``."""
    return mass * (np.dot(r, r) * np.eye(3) - np.outer(r, r))


def _split_inertia(par: _Params, rotor_mass: float) -> _FrameInertial:
    """The frame's mass properties that make the composite equal the vehicle's.

    With rotor bodies of mass ``m_r`` and inertia ``diag(It, It, Jr)`` at ``r_i``:
    ``m_f = m - n m_r``, ``c_f = -m_r sum r_i / m_f`` (composite centre of mass at the origin) and
    ``J_f = J - sum_i [diag(It, It, Jr) + m_r (|r_i|^2 I - r_i r_i^T)]
    - m_f (|c_f|^2 I - c_f c_f^T)`` about ``c_f``.
    """
    n = par.n_rotors
    jr = par.rotor_inertia
    rotor_diag = np.array([0.5 * jr, 0.5 * jr, jr])
    frame_mass = par.mass - n * rotor_mass
    if not frame_mass > 0.0:
        raise _invalid("rotor_mass", f"less than vehicle.mass / n_rotors = {par.mass / n!r} kg", rotor_mass)
    frame_com = -rotor_mass * par.positions.sum(axis=0) / frame_mass
    j_origin = par.inertia.copy()
    for r in par.positions:
        j_origin -= np.diag(rotor_diag) + _point_inertia(rotor_mass, r)
    frame_inertia = j_origin - _point_inertia(frame_mass, frame_com)
    frame_inertia = 0.5 * (frame_inertia + frame_inertia.T)
    # MuJoCo wants a physical inertia: positive principal moments obeying A + B >= C.
    lam = np.linalg.eigvalsh(frame_inertia)
    if lam.min() <= 0.0 or lam[0] + lam[1] < lam[2]:
        raise _invalid(
            "rotor_mass",
            "a rotor mass small enough that the frame body keeps a physical inertia "
            f"(principal moments {lam.tolist()} kg m^2 left)",
            rotor_mass,
        )
    return _FrameInertial(frame_mass, frame_com, frame_inertia, rotor_mass, rotor_diag)


def _fmt(x: float) -> str:
    return repr(float(x) + 0.0)  # + 0.0 turns -0.0 into 0.0


def _vec(v: Any) -> str:
    return " ".join(_fmt(x) for x in np.ravel(v))


def build_mjcf(vehicle: Any, *, dt: float, rotor_mass: float | None = None) -> str:
    """The MJCF text of ``vehicle`` as a frame body plus one hinged body per rotor.

    ``dt`` is the MuJoCo time step ``h`` in seconds (it also sets the servo gains
    ``kv = 2 Jr / h``, ``kp = Jr / h^2``); ``rotor_mass`` is the mass of each rotor body in kg
    (default 1 % of ``vehicle.mass``). See the module docstring for what is modelled. The
    ``4 n`` actuators are ordered ``aero0..aero{n-1}``, ``drive0..``, ``servo0..``, ``phase0..``
    with controls ``u_i^2`` (rad^2/s^2), ``s_i b u_i^2`` (N m), ``h_i u_i`` and ``h_i u_i``
    (rad/s), ``h_i`` the hinge direction (``s_i``, or ``+1`` under the unsigned gyroscopic sum). Numbers are written with full double precision (``repr``).
    """
    h = _positive_finite("dt", dt, "s")
    par = _Params.of(vehicle)
    if rotor_mass is None:
        rotor_mass = _ROTOR_MASS_FRACTION * par.mass
    m_r = _positive_finite("rotor_mass", rotor_mass, "kg")
    fi = _split_inertia(par, m_r)
    n = par.n_rotors
    kv = _SERVO_DAMPING * par.rotor_inertia / h
    kp = _SERVO_STIFFNESS * par.rotor_inertia / h**2

    j = fi.frame_inertia
    full = [j[0, 0], j[1, 1], j[2, 2], j[0, 1], j[0, 2], j[1, 2]]
    arm = float(np.max(np.linalg.norm(par.positions, axis=1)))
    disc = max(0.3 * arm, 0.01)  # visual only
    vis = 'contype="0" conaffinity="0" group="1"'

    lines = [
        '<mujoco model="fastrotor">',
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{_fmt(h)}" gravity="0 0 {_fmt(-par.gravity)}" integrator="RK4"',
        '          density="0" viscosity="0" wind="0 0 0">',
        '    <flag contact="disable"/>',
        "  </option>",
        "  <worldbody>",
        '    <body name="frame" pos="0 0 0">',
        '      <freejoint name="root"/>',
        f'      <inertial pos="{_vec(fi.frame_com)}" mass="{_fmt(fi.frame_mass)}" fullinertia="{_vec(full)}"/>',
        f'      <geom name="hub" type="sphere" size="{_fmt(0.25 * disc)}" {vis} rgba="0.3 0.3 0.3 1"/>',
    ]
    for i, (r, s) in enumerate(zip(par.positions, par.hinges)):
        rgba = "0.2 0.4 0.9 0.6" if s > 0 else "0.9 0.3 0.2 0.6"
        lines += [
            f'      <geom name="arm{i}" type="capsule" fromto="0 0 0 {_vec(r)}"'
            f' size="{_fmt(0.03 * disc)}" {vis} rgba="0.3 0.3 0.3 1"/>',
            f'      <body name="rotor{i}" pos="{_vec(r)}">',
            f'        <joint name="spin{i}" type="hinge" axis="0 0 1"/>',
            f'        <inertial pos="0 0 0" mass="{_fmt(fi.rotor_mass)}" diaginertia="{_vec(fi.rotor_diag)}"/>',
            f'        <site name="hub{i}" pos="0 0 0"/>',
            f'        <geom name="disc{i}" type="cylinder" size="{_fmt(disc)} {_fmt(0.02 * disc)}"'
            f' {vis} rgba="{rgba}"/>',
            "      </body>",
        ]
    lines += ["    </body>", "  </worldbody>", "  <actuator>"]
    for i, s in enumerate(par.spins):
        gear = [0.0, 0.0, par.k_thrust, 0.0, 0.0, -s * par.k_drag]
        lines.append(f'    <general name="aero{i}" site="hub{i}" gear="{_vec(gear)}"/>')
    for i in range(n):
        lines.append(f'    <motor name="drive{i}" joint="spin{i}" gear="1"/>')
    for i in range(n):
        lines.append(f'    <velocity name="servo{i}" joint="spin{i}" kv="{_fmt(kv)}"/>')
    for i in range(n):
        lines.append(
            f'    <general name="phase{i}" joint="spin{i}" dyntype="integrator"'
            f' gainprm="{_fmt(kp)}" biastype="affine" biasprm="0 {_fmt(-kp)} 0"/>'
        )
    lines += ["  </actuator>", "</mujoco>", ""]
    return "\n".join(lines)


def composite_inertia(model: mujoco.MjModel) -> tuple[float, np.ndarray, np.ndarray]:
    """Composite mass (kg), centre of mass (m) and inertia about it (kg m^2) of the free body.

    Computed from the compiled model's body tables (``body_mass``, ``body_ipos``,
    ``body_iquat``, ``body_inertia``, ``body_pos``, ``body_quat``) at the reference
    configuration, summed over the subtree of the body that carries the free joint and expressed
    in that body's frame (for :func:`build_mjcf` models: our body frame, origin at ``p``).
    """
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    if free.size != 1:
        raise _invalid("model", "a model with exactly one free joint", f"{free.size} free joints")
    root = int(model.jnt_bodyid[free[0]])
    pos = {root: np.zeros(3)}
    rot = {root: np.eye(3)}
    mat = np.zeros(9)
    for b in range(root + 1, model.nbody):  # parents precede their children
        p = int(model.body_parentid[b])
        if p not in pos:
            continue
        mujoco.mju_quat2Mat(mat, model.body_quat[b])
        pos[b] = pos[p] + rot[p] @ model.body_pos[b]
        rot[b] = rot[p] @ mat.reshape(3, 3)
    bodies = sorted(pos)
    masses = np.array([model.body_mass[b] for b in bodies])
    coms = []
    inertias = []
    for b in bodies:
        mujoco.mju_quat2Mat(mat, model.body_iquat[b])
        ri = rot[b] @ mat.reshape(3, 3)
        coms.append(pos[b] + rot[b] @ model.body_ipos[b])
        inertias.append(ri @ np.diag(model.body_inertia[b]) @ ri.T)
    total = float(masses.sum())
    com = np.einsum("b,bi->i", masses, np.array(coms)) / total
    inertia = np.zeros((3, 3))
    for m_b, c_b, i_b in zip(masses, coms, inertias):
        inertia += i_b + _point_inertia(float(m_b), np.asarray(c_b) - com)
    return total, com, inertia


@dataclasses.dataclass(frozen=True)
class MujocoResult:
    """A MuJoCo rollout in our canonical coordinates.

    ``q``: ``(N + 1, 12)`` states ``[p, eta, p_dot, eta_dot]`` at ``t``, the first being the
    initial state; ``t``: ``(N + 1,)`` sample times, s; ``max_rotor_speed_deviation``: the worst
    ``|h_i qvel_i - u_i| / max(u_i, 1 rad/s)`` over all rotors and samples (achieved hinge speed
    at the end of each step against the speed commanded over it); ``rotor_speed``:
    ``(N + 1, n_rotors)`` achieved rotor speeds ``h_i qvel_i`` (``h_i = s_i``, or ``+1`` under the
    unsigned gyroscopic sum), rad/s; ``motor_speed``: with a
    first-order motor, ``(N + 1, n_rotors)`` motor states ``u_m`` (what the hinges track and the
    deviation is measured against), rad/s.
    """

    q: np.ndarray
    max_rotor_speed_deviation: float
    t: np.ndarray
    rotor_speed: np.ndarray | None = None
    motor_speed: np.ndarray | None = None


class MujocoPlant:
    """A vehicle simulated by MuJoCo, seen through our canonical state.

    ``dt`` is the sample step (s) over which each input is held, ``sequence`` the Euler sequence
    of the output angles (one of the 12, docs/design.md section 1), ``substeps`` the number of MuJoCo
    RK4 steps per sample (time step ``dt / substeps``), ``rotor_mass`` as in :func:`build_mjcf`.
    Open loop: :meth:`rollout`. Closed loop: :meth:`reset`, then :meth:`step` once per sample
    and :meth:`state`. The compiled model is :attr:`model`, the live data :attr:`data`, the MJCF
    text :attr:`mjcf`; :attr:`max_rotor_speed_deviation` is the worst rotor-speed deviation since
    the last reset or rollout (as in :class:`MujocoResult`).
    """

    def __init__(
        self,
        vehicle: Any,
        *,
        dt: float,
        sequence: str = "zyx",
        substeps: int = 1,
        rotor_mass: float | None = None,
        wind: Any = (0.0, 0.0, 0.0),
    ) -> None:
        self.dt = _positive_finite("dt", dt, "s")
        self.substeps = _check_substeps(substeps)
        self.sequence = _check_sequence(sequence)
        self._par = _Params.of(vehicle)
        self.timestep = self.dt / self.substeps
        self.mjcf = build_mjcf(vehicle, dt=self.timestep, rotor_mass=rotor_mass)
        self.model: mujoco.MjModel = mujoco.MjModel.from_xml_string(self.mjcf)
        self.data = mujoco.MjData(self.model)
        n = self._par.n_rotors
        self.rotor_mass = float(self.model.body_mass[self.model.body("rotor0").id])
        self.servo_gain = float(self.model.actuator_gainprm[2 * n, 0])  # kv, N m s / rad
        self.servo_stiffness = float(self.model.actuator_gainprm[3 * n, 0])  # kp, N m / rad
        self._hinge_dof = np.array([self.model.joint(f"spin{i}").dofadr[0] for i in range(n)])
        self._free_qpos = int(self.model.joint("root").qposadr[0])
        self._free_dof = int(self.model.joint("root").dofadr[0])
        self._eta_prev: np.ndarray | None = None
        self.max_rotor_speed_deviation = 0.0
        w = np.array(wind, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise _invalid("wind", "3 finite numbers (m/s, world frame)", wind)
        #: The constant wind (m/s, world frame) the drag sees.
        self.wind = w
        self._frame_id = int(self.model.body("frame").id)
        #: The motor state ``u_m`` (n_rotors,), rad/s (with a first-order motor; else None).
        self.motor_speed: np.ndarray | None = None

    @property
    def n_rotors(self) -> int:
        return self._par.n_rotors

    # ---------------------------------------------------------------- conversions
    def _check_q(self, q0: Any) -> np.ndarray:
        q = np.array(q0, dtype=float)
        if q.shape != (12,):
            raise _invalid_shape("q0", "(12,)", q.shape)
        if not np.all(np.isfinite(q)):
            raise _invalid("q0", "finite values", q.tolist())
        return q

    def _check_u(self, name: str, u: Any, shape: tuple[int, ...] | None) -> np.ndarray:
        arr = np.array(u, dtype=float)
        n = self.n_rotors
        if shape is None:
            if arr.ndim != 2 or arr.shape[1] != n:
                raise _invalid_shape(name, f"(N, {n}) (N samples, n_rotors)", arr.shape)
        elif arr.shape != shape:
            raise _invalid_shape(name, str(shape), arr.shape)
        if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
            bad = arr[~(np.isfinite(arr) & (arr >= 0.0))]
            raise _invalid(name, "finite rotor speeds >= 0 (rad/s)", bad.ravel()[:4].tolist())
        return arr

    def _ctrl(self, u: np.ndarray) -> np.ndarray:
        """Controls for rotor speeds ``u`` (..., n): ``[u^2, s b u^2, h u, h u]``."""
        s, h = self._par.spins, self._par.hinges
        u2 = u * u
        return np.concatenate([u2, s * self._par.k_drag * u2, h * u, h * u], axis=-1)

    @property
    def _effects(self) -> bool:
        return not (self._par.motor.is_ideal and self._par.drag.is_zero)

    def _advance(self, u: np.ndarray) -> None:
        """One sample ``dt`` under the command ``u`` (n,): ``substeps`` MuJoCo steps, with the
        motor state and the drag (module docstring) updated between them."""
        m, d = self.model, self.data
        if not self._effects:
            d.ctrl[:] = self._ctrl(u)
            mujoco.mj_step(m, d, nstep=self.substeps)
            return
        for _ in range(self.substeps):
            if self.motor_speed is None:
                mean, mean_sq = u, u * u
            else:
                mean, mean_sq, self.motor_speed = self._motor_step(self.motor_speed, u)
            d.ctrl[:] = self._ctrl_of_means(mean, mean_sq)
            if not self._par.drag.is_zero:
                self._apply_drag(mean)
            mujoco.mj_step(m, d)

    def _motor_step(self, speed: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One MuJoCo step of the vehicle's first-order motor (:func:`_motor_step`)."""
        m = self._par.motor
        return _motor_step(speed, u, m.time_constant, m.speed_min, m.speed_max, self.timestep)

    def _ctrl_of_means(self, mean: np.ndarray, mean_sq: np.ndarray) -> np.ndarray:
        """Controls (..., 4 n) for a step whose rotor speeds have the means ``mean`` and
        ``mean_sq`` (of ``u``, ``u^2``; ..., n): ``[u^2, s b u^2, h u, h u]`` with the means
        (``h`` the hinges' spin directions, :class:`_Params`)."""
        s, h, b = self._par.spins, self._par.hinges, self._par.k_drag
        return np.concatenate([mean_sq, s * b * mean_sq, h * mean, h * mean], axis=-1)

    def _apply_drag(self, speeds: np.ndarray) -> None:
        """Drag of docs/design.md section 7 on the frame body (``qfrc_applied``), from the
        current state, rotor speeds ``speeds`` and :attr:`wind`."""
        m, d, drag = self.model, self.data, self._par.drag
        a, v = self._free_qpos, self._free_dof
        p = d.qpos[a : a + 3].copy()
        r = _rotation_of_quaternion(d.qpos[None, a + 3 : a + 7])[0]
        p_dot = d.qvel[v : v + 3]
        omega = d.qvel[v + 3 : v + 6]
        v_a = r.T @ (p_dot - self.wind)
        parasitic = -np.linalg.norm(v_a) * np.asarray(drag.parasitic) * v_a
        force = -np.asarray(drag.linear) * (p_dot - self.wind) + r @ parasitic
        d.qfrc_applied[:] = 0.0
        zero = np.zeros(3)
        mujoco.mj_applyFT(m, d, force, zero, p, self._frame_id, d.qfrc_applied)
        if any(drag.rotor):
            k = np.array([drag.rotor[0], drag.rotor[0], drag.rotor[1]])
            for u_i, r_i in zip(speeds, self._par.positions):
                h_i = -u_i * k * (v_a + np.cross(omega, r_i))
                mujoco.mj_applyFT(m, d, r @ h_i, zero, p + r @ r_i, self._frame_id, d.qfrc_applied)

    def _w(self, eta: np.ndarray) -> np.ndarray:
        """``W(eta)`` (..., 3, 3) of the plant's sequence, from the package (docs/design.md section 1)."""
        return np.asarray(w_matrix(np.ascontiguousarray(eta, dtype=float), sequence=self.sequence))

    def _set_state(self, q: np.ndarray, u0: np.ndarray) -> None:
        eta = q[3:6].copy()
        w = self._w(eta)
        if abs(np.linalg.det(w)) < 1e-12:
            raise _invalid("q0", f"eta away from the singularity of sequence {self.sequence!r}", eta.tolist())
        r = np.asarray(rotation_matrix(eta, sequence=self.sequence), dtype=float)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(r).ravel())
        d = self.data
        mujoco.mj_resetData(self.model, d)
        a, v = self._free_qpos, self._free_dof
        d.qpos[a : a + 3] = q[0:3]
        d.qpos[a + 3 : a + 7] = quat
        d.qvel[v : v + 3] = q[6:9]
        d.qvel[v + 3 : v + 6] = w @ q[9:12]
        d.qvel[self._hinge_dof] = self._par.hinges * u0
        d.ctrl[:] = self._ctrl(u0)
        self.motor_speed = None if self._par.motor.is_ideal else np.array(u0, dtype=float)
        self.max_rotor_speed_deviation = 0.0
        self._eta_prev = eta.copy()

    def _to_q(self, qpos: np.ndarray, qvel: np.ndarray, eta_ref: np.ndarray) -> np.ndarray:
        """Canonical ``q`` (M, 12) from free-joint ``qpos`` (M, 7) and ``qvel`` (M, 6).

        ``eta`` is continuous along the samples, the first one nearest ``eta_ref``.
        """
        rot = _rotation_of_quaternion(qpos[:, 3:7])
        eta = euler_from_rotation(rot, self.sequence, eta_ref, continuous=True)
        eta_dot = np.linalg.solve(self._w(eta), qvel[:, 3:6, None])[..., 0]
        return np.concatenate([qpos[:, 0:3], eta, qvel[:, 0:3], eta_dot], axis=1)

    def _deviation(self, u: np.ndarray, speed: np.ndarray) -> float:
        return float(np.max(np.abs(speed - u) / np.maximum(u, _SPEED_FLOOR), initial=0.0))

    # ---------------------------------------------------------------- closed loop
    def reset(self, q0: Any, u0: Any) -> np.ndarray:
        """Set the state to ``q0`` (12,) with the rotors spinning at ``u0`` (n_rotors,) rad/s
        (with a first-order motor: the motor state).

        Time restarts at 0 and the running worst rotor-speed deviation at 0. Returns ``q0`` as
        MuJoCo holds it (equal to ``q0`` to round-off).
        """
        q = self._check_q(q0)
        u = self._check_u("u0", u0, (self.n_rotors,))
        self._set_state(q, u)
        return self.state()

    def step(self, u: Any) -> np.ndarray:
        """Advance one sample ``dt`` holding rotor speeds ``u`` (n_rotors,) rad/s; return ``q``."""
        if self._eta_prev is None:
            raise RuntimeError("MujocoPlant.step: call reset(q0, u0) first")
        u = self._check_u("u", u, (self.n_rotors,))
        d = self.data
        self._advance(u)
        speed = self._par.hinges * d.qvel[self._hinge_dof]
        dev = self._deviation(u if self.motor_speed is None else self.motor_speed, speed)
        self.max_rotor_speed_deviation = max(self.max_rotor_speed_deviation, dev)
        return self.state()

    def state(self) -> np.ndarray:
        """The current canonical state ``q`` (12,), its angles continuous since :meth:`reset`."""
        if self._eta_prev is None:
            raise RuntimeError("MujocoPlant.state: call reset(q0, u0) first")
        d = self.data
        a, v = self._free_qpos, self._free_dof
        q = self._to_q(d.qpos[None, a : a + 7], d.qvel[None, v : v + 6], self._eta_prev)[0]
        self._eta_prev = q[3:6].copy()
        return q

    @property
    def time(self) -> float:
        """Simulated time since :meth:`reset`, s."""
        return float(self.data.time)

    @property
    def rotor_speed(self) -> np.ndarray:
        """Achieved rotor speeds ``h_i qvel_i`` (n_rotors,), rad/s."""
        return self._par.hinges * self.data.qvel[self._hinge_dof]

    # ---------------------------------------------------------------- open loop
    def rollout(self, q0: Any, u: Any, rotor_speeds0: Any = None) -> MujocoResult:
        """Simulate from ``q0`` (12,) under speeds ``u`` (N, n_rotors) rad/s, each held over ``dt``.

        The rotors start at ``u[0]`` (at rest when ``N = 0``); with a first-order motor at
        ``rotor_speeds0`` (n_rotors,) if given, else at ``u[0]`` clamped to the motor's bounds.
        Returns the ``N + 1`` canonical states at ``t = k dt`` and the worst rotor-speed
        deviation; leaves the plant at the final state (so :meth:`step` can continue from it).
        """
        q0 = self._check_q(q0)
        u = self._check_u("u", u, None)
        n_steps = u.shape[0]
        motor = self._par.motor
        if rotor_speeds0 is not None:
            if motor.is_ideal:
                raise _invalid("rotor_speeds0", "None for a vehicle without a first-order motor", "an array")
            start = self._check_u("rotor_speeds0", rotor_speeds0, (self.n_rotors,))
        elif n_steps:
            start = u[0] if motor.is_ideal else np.clip(u[0], motor.speed_min, motor.speed_max)
        else:
            start = np.zeros(self.n_rotors)
        self._set_state(q0, start)
        if self._effects:
            return self._rollout_stepwise(q0, u)
        m, d = self.model, self.data
        a, v = self._free_qpos, self._free_dof
        ctrl = self._ctrl(u)
        qpos = np.empty((n_steps + 1, 7))
        qvel = np.empty((n_steps + 1, 6))
        hinge = np.empty((n_steps + 1, self.n_rotors))
        qpos[0] = d.qpos[a : a + 7]
        qvel[0] = d.qvel[v : v + 6]
        hinge[0] = d.qvel[self._hinge_dof]
        dof = self._hinge_dof
        nsub = self.substeps
        for k in range(n_steps):
            d.ctrl[:] = ctrl[k]
            mujoco.mj_step(m, d, nstep=nsub)
            qpos[k + 1] = d.qpos[a : a + 7]
            qvel[k + 1] = d.qvel[v : v + 6]
            hinge[k + 1] = d.qvel[dof]
        speed = hinge * self._par.hinges
        dev = self._deviation(u, speed[1:]) if n_steps else 0.0
        self.max_rotor_speed_deviation = dev
        q = self._to_q(qpos, qvel, q0[3:6])
        self._eta_prev = q[-1, 3:6].copy()
        t = self.dt * np.arange(n_steps + 1)
        return MujocoResult(q=q, max_rotor_speed_deviation=dev, t=t, rotor_speed=speed)

    def _rollout_stepwise(self, q0: np.ndarray, u: np.ndarray) -> MujocoResult:
        """:meth:`rollout` with motors or drag, sample by sample through :meth:`_advance`."""
        d = self.data
        a, v = self._free_qpos, self._free_dof
        n_steps = u.shape[0]
        qpos = np.empty((n_steps + 1, 7))
        qvel = np.empty((n_steps + 1, 6))
        hinge = np.empty((n_steps + 1, self.n_rotors))
        motor = np.empty((n_steps + 1, self.n_rotors))
        qpos[0], qvel[0], hinge[0] = d.qpos[a : a + 7], d.qvel[v : v + 6], d.qvel[self._hinge_dof]
        motor[0] = 0.0 if self.motor_speed is None else self.motor_speed
        for k in range(n_steps):
            self._advance(u[k])
            qpos[k + 1], qvel[k + 1], hinge[k + 1] = d.qpos[a : a + 7], d.qvel[v : v + 6], d.qvel[self._hinge_dof]
            motor[k + 1] = u[k] if self.motor_speed is None else self.motor_speed
        speed = hinge * self._par.hinges
        target = u if self.motor_speed is None else motor[1:]
        dev = self._deviation(target, speed[1:]) if n_steps else 0.0
        self.max_rotor_speed_deviation = dev
        q = self._to_q(qpos, qvel, q0[3:6])
        self._eta_prev = q[-1, 3:6].copy()
        t = self.dt * np.arange(n_steps + 1)
        return MujocoResult(
            q=q,
            max_rotor_speed_deviation=dev,
            t=t,
            rotor_speed=speed,
            motor_speed=None if self.motor_speed is None else motor,
        )


class MujocoPlantBatch:
    """``size`` independent copies of one :class:`MujocoPlant` (one compiled model, ``size``
    ``MjData``) stepped in lockstep, for closed loops flown side by side.

    :meth:`reset` sets every copy, :meth:`step` advances the copies marked ``active`` by one
    sample holding their rotor speeds and returns the canonical states ``(size, 12)`` of all
    (the inactive ones as they were). The conversions to the canonical state are vectorized
    over the batch, which is what makes a batch cheaper than ``size`` separate plants; each
    copy's angles are continuous since its reset, as in :class:`MujocoPlant`.
    ``max_rotor_speed_deviation`` (size,) is each copy's worst relative rotor-speed deviation
    since the reset. With first-order motors or drag every copy carries them as
    :meth:`MujocoPlant.step` does (the motor states ``motor_speed`` (size, n_rotors), stepped
    for the whole batch at once); ``motors`` (one :class:`~fastrotor.Motor` per copy, default
    the plant vehicle's) lets the copies differ in their motor (the MuJoCo model does not
    depend on it). Without drag a sample of all copies is one ``mujoco.rollout`` call on
    ``threads`` threads (default one per core; MuJoCo's thread pool, the GIL released; the
    results do not depend on it).
    """

    def __init__(self, plant: MujocoPlant, size: int, motors: Any = None, threads: int | None = None) -> None:
        if not isinstance(plant, MujocoPlant):
            raise TypeError(f"plant must be a fastrotor.mujoco.MujocoPlant, got {type(plant).__name__}")
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise _invalid("size", "an integer >= 1", size)
        self.plant = plant
        self.size = size
        if motors is None:
            motors = [plant._par.motor] * size
        motors = list(motors)
        if len(motors) != size or not all(isinstance(m, Motor) for m in motors):
            raise _invalid("motors", f"None or {size} fastrotor.Motor (one per copy)", motors)
        #: Each copy's motor (default the plant vehicle's): copies may differ in their motor only.
        self.motors = motors
        self._tau = np.array([[m.time_constant] for m in motors])
        self._bounds = (np.array([[m.speed_min] for m in motors]), np.array([[m.speed_max] for m in motors]))
        self._ideal = np.array([m.is_ideal for m in motors])
        self.data = [plant.data] + [mujoco.MjData(plant.model) for _ in range(size - 1)]
        if threads is None:
            threads = os.cpu_count() or 1
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise _invalid("threads", "None or an integer >= 1", threads)
        #: Threads of each ``mujoco.rollout`` call (MuJoCo's pool, the GIL released): at most
        #: one per copy, default one per core. The copies' ``MjData`` are its scratch.
        self.threads = min(threads, size)
        # Every copy's MuJoCo state (mjSTATE_FULLPHYSICS rows: time, qpos, qvel, act, ...). Without
        # drag a sample of all copies is one mujoco.rollout call on these rows (the controls of
        # each MuJoCo step given in advance: the motor does not depend on the frame's state);
        # with drag (state-dependent forces every step) the copies step their own MjData.
        m = plant.model
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._state = np.zeros((size, mujoco.mj_stateSize(m, self._spec)))
        t_size = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)
        self._qpos_at = t_size
        self._qvel_at = t_size + mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_QPOS)
        self._eta_prev: np.ndarray | None = None
        self._q: np.ndarray | None = None
        self.max_rotor_speed_deviation = np.zeros(size)
        #: The motor states ``u_m`` (size, n_rotors), rad/s (with a first-order motor; else None).
        self.motor_speed: np.ndarray | None = None

    def reset(self, q0: Any, u0: Any) -> np.ndarray:
        """Set copy ``i`` to ``q0[i]`` (size, 12) with rotors at ``u0[i]`` (size, n_rotors);
        returns the states (size, 12)."""
        pl = self.plant
        q0 = np.array(q0, dtype=float)
        u0 = np.array(u0, dtype=float)
        if q0.shape != (self.size, 12):
            raise _invalid_shape("q0", f"({self.size}, 12)", q0.shape)
        if u0.shape != (self.size, pl.n_rotors):
            raise _invalid_shape("u0", f"({self.size}, {pl.n_rotors})", u0.shape)
        eta = np.empty((self.size, 3))
        for i, d in enumerate(self.data):
            pl.data = d
            pl.reset(q0[i], u0[i])
            eta[i] = pl._eta_prev
            mujoco.mj_getState(pl.model, d, self._state[i], self._spec)
        pl.data = self.data[0]
        self.motor_speed = None if self._ideal.all() else u0.copy()
        self._eta_prev = eta
        self.max_rotor_speed_deviation = np.zeros(self.size)
        self._q = self._states()
        return self._q.copy()

    def _states(self, idx: np.ndarray | None = None) -> np.ndarray:
        """The canonical states (len(idx), 12) of copies ``idx`` (default all), NaN for a copy
        whose MuJoCo state is not finite or whose ``W(eta)`` is singular."""
        pl = self.plant
        assert self._eta_prev is not None
        idx = np.arange(self.size) if idx is None else idx
        a, v = self._qpos_at + pl._free_qpos, self._qvel_at + pl._free_dof
        qpos = self._state[idx, a : a + 7]
        qvel = self._state[idx, v : v + 6]
        q = np.full((idx.size, 12), np.nan)
        ok = np.all(np.isfinite(qpos), axis=1) & np.all(np.isfinite(qvel), axis=1)
        if np.any(ok):
            rot = _rotation_of_quaternion(qpos[ok, 3:7])
            eta = euler_from_rotation(rot, pl.sequence, self._eta_prev[idx[ok]])
            w = pl._w(eta)
            good = np.abs(np.linalg.det(w)) > 1e-12
            eta_dot = np.full((eta.shape[0], 3), np.nan)
            if np.any(good):
                eta_dot[good] = np.linalg.solve(w[good], qvel[ok][good, 3:6, None])[..., 0]
            q[ok] = np.concatenate([qpos[ok, 0:3], eta, qvel[ok, 0:3], eta_dot], axis=1)
            self._eta_prev[idx[ok]] = eta
        return q

    def step(self, u: Any, active: Any = None) -> np.ndarray:
        """Advance the ``active`` copies (bool (size,), default all) one sample holding rotor
        speeds ``u`` (size, n_rotors) rad/s (rows of inactive copies are not read); return every
        copy's state (size, 12), NaN rows for a copy whose state is no longer finite (or that
        MuJoCo reset after a bad acceleration)."""
        if self._q is None or self._eta_prev is None:
            raise RuntimeError("MujocoPlantBatch.step: call reset(q0, u0) first")
        pl = self.plant
        act = np.ones(self.size, bool) if active is None else np.asarray(active, bool)
        if act.shape != (self.size,):
            raise _invalid_shape("active", f"({self.size},)", act.shape)
        idx = np.flatnonzero(act)
        if idx.size == 0:
            return self._q.copy()
        u = np.array(u, dtype=float)
        if u.shape != (self.size, pl.n_rotors):
            raise _invalid_shape("u", f"({self.size}, {pl.n_rotors})", u.shape)
        ua = pl._check_u("u", u[idx], (idx.size, pl.n_rotors))
        t_end = self._state[idx, 0] + pl.substeps * pl.timestep
        if pl._par.drag.is_zero and idx.size >= ROLLOUT_MIN_COPIES:
            target = self._advance_rollout(idx, ua)
        else:
            target = self._advance_each(idx, ua)
        speed = self._state[idx][:, self._qvel_at + pl._hinge_dof] * pl._par.hinges
        # MuJoCo resets a copy whose acceleration blew up (mjWARN_BADQACC): its time restarts.
        bad = self._state[idx, 0] < t_end - 0.5 * pl.timestep
        dev = np.max(np.abs(speed - target) / np.maximum(target, _SPEED_FLOOR), axis=1)
        self.max_rotor_speed_deviation[idx] = np.maximum(self.max_rotor_speed_deviation[idx], dev)
        q = self._states(idx)
        q[bad] = np.nan
        self._q[idx] = q
        return self._q.copy()

    def _controls(self, idx: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The controls (len(idx), substeps, 4 n) of copies ``idx`` under commands ``u``
        (len(idx), n) over one sample, each MuJoCo step's from the step means of the motor
        speeds (:func:`_motor_step`; the command itself for ideal copies), the motor states
        advanced; and the step means of the speeds (len(idx), substeps, n)."""
        pl = self.plant
        nsub = pl.substeps
        if self.motor_speed is None:
            mean = np.repeat(u[:, None, :], nsub, axis=1)
            return pl._ctrl_of_means(mean, mean * mean), mean
        ideal = self._ideal[idx, None]
        tau = np.where(ideal, 1.0, self._tau[idx])  # ideal copies: u itself, below
        lo, hi = self._bounds[0][idx], self._bounds[1][idx]
        means, squares = np.empty((idx.size, nsub, u.shape[1])), np.empty((idx.size, nsub, u.shape[1]))
        speed = self.motor_speed[idx]
        for j in range(nsub):
            mean, mean_sq, speed = _motor_step(speed, u, tau, lo, hi, pl.timestep)
            means[:, j], squares[:, j] = np.where(ideal, u, mean), np.where(ideal, u * u, mean_sq)
            speed = np.where(ideal, u, speed)
        self.motor_speed[idx] = speed
        return pl._ctrl_of_means(means, squares), means

    def _target(self, idx: np.ndarray, u: np.ndarray) -> np.ndarray:
        """What the hinges of copies ``idx`` track at the end of a sample: the motor states, or
        the commands ``u``."""
        return u if self.motor_speed is None else self.motor_speed[idx]

    def _advance_rollout(self, idx: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One sample of copies ``idx`` (no drag): one ``mujoco.rollout`` call over their state
        rows with every MuJoCo step's controls (:meth:`_controls`)."""
        from mujoco import rollout

        pl = self.plant
        ctrl, _ = self._controls(idx, u)
        data = self.data[0] if self.threads == 1 else self.data[: self.threads]
        out, _ = rollout.rollout(
            pl.model, data, self._state[idx], ctrl, nstep=pl.substeps, persistent_pool=self.threads > 1
        )
        self._state[idx] = out[:, -1]
        return self._target(idx, u)

    def _advance_each(self, idx: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One sample of copies ``idx``, each copy's MuJoCo steps on its own ``MjData`` (with
        drag, :meth:`MujocoPlant._apply_drag` from its state at every step)."""
        pl = self.plant
        m = pl.model
        drag = not pl._par.drag.is_zero
        ctrl, means = self._controls(idx, u)
        for k, i in enumerate(idx):
            d = self.data[i]
            mujoco.mj_setState(m, d, self._state[i], self._spec)
            pl.data = d
            for j in range(pl.substeps):
                d.ctrl[:] = ctrl[k, j]
                if drag:
                    pl._apply_drag(means[k, j])
                mujoco.mj_step(m, d)
            mujoco.mj_getState(m, d, self._state[i], self._spec)
        pl.data = self.data[0]
        return self._target(idx, u)


def _motor_step(
    speed: np.ndarray, u: np.ndarray, tau: Any, speed_min: Any, speed_max: Any, h: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One MuJoCo step ``h`` of first-order motors from the motor states ``speed`` (..., n)
    under the held commands ``u`` (..., n), time constants ``tau`` (> 0) and bounds broadcasting
    against them: ``u_m(t) = c + d0 exp(-t / tau)``, ``c = clamp(u, u_min, u_max)``,
    ``d0 = speed - c``; returns the exact step means of ``u_m`` and ``u_m^2`` and the motor
    states at the step's end."""
    c = np.clip(u, speed_min, speed_max)
    e = np.exp(-h / np.asarray(tau, dtype=float))
    d0 = speed - c
    f1 = tau * (1.0 - e) / h
    f2 = tau * (1.0 - e * e) / (2.0 * h)
    return c + d0 * f1, c * c + 2.0 * c * d0 * f1 + d0 * d0 * f2, c + d0 * e


def _rotation_of_quaternion(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (M, 3, 3), body to world, of MuJoCo's quaternions (M, 4) ``w, x, y, z``
    (normalized first, as MuJoCo does)."""
    w, x, y, z = (quat / np.linalg.norm(quat, axis=-1, keepdims=True)).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )
