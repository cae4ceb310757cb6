//! The cascaded tracking controller: an outer position PID with acceleration feed-forward, an
//! exact inversion of the thrust direction into a desired attitude, an inner attitude PID and
//! the body torque by dynamic inversion of a selectable attitude model (paper section 4.3).
//!
//! One control update at time `t` from the measured `q = [p, eta, p_dot, eta_dot]`:
//!
//! ```text
//! a_des = p_ddot_ref + Kp_p e_p + Ki_p int(e_p) + Kd_p e_v,   e_p = p_ref - p, e_v = p_dot_ref - p_dot
//! f     = m (a_des + g e3)                                    (the force the rotors must give)
//! z_d   = f / |f|  (tilted back to max_tilt if needed);   T = f . R(eta) e3   (>= 0)
//! R_d   = [x_d, y_d, z_d],  x_d = y_c x z_d / |y_c x z_d|,  y_c = (-sin psi, cos psi, 0),  y_d = z_d x x_d
//! eta_ref = the Euler angles of R_d (branch nearest the previous eta_ref)
//! e     = wrap(eta_ref - eta),   e_dot = eta_dot_ref - eta_dot
//! eta_ddot_cmd = eta_ddot_ref + Kp e + Ki int(e) + Kd e_dot
//! ```
//!
//! `R_d e3 = z_d` makes `p_ddot = (T/m) R e3 - g e3 = a_des` exactly once the attitude is
//! reached (exact inversion for every sequence). `x_d` lies in the vertical plane of heading
//! `psi`, so for the sequence `zyx` the third angle of `R_d` is the reference yaw itself and
//! `(phi_d, theta_d)` solve `R_z(psi)^T z_d = (c_phi s_theta, -s_phi, c_phi c_theta)`.
//!
//! `eta_dot_ref` and `eta_ddot_ref` are the feed-forward: the derivatives of the attitude that
//! the reference alone demands, `eta_ff(t) = Phi(m (p_ddot_ref + g e3), psi_ref)`, by central
//! differences (step `h` = [`FEEDFORWARD_STEP`]) along the second-order Taylor curve of
//! `(p_ddot_ref, psi_ref)` built from the reference's jerk, snap, yaw rate and yaw acceleration
//! at `t` (second-order accurate; zero when those are zero). The feedback part of `eta_ref` is
//! not differentiated.
//!
//! The body torque, by [`Compensation`] (`J_R = W^T J W`, `C eta_dot` of
//! [`LagrangeTerms`], `M_g = -Jr (omega x e3) Omega_r`):
//!
//! ```text
//! el:   M = J_R eta_ddot_cmd + C eta_dot - M_g               (the literature E-L, inverted)
//! rel:  M = W^-T (J_R eta_ddot_cmd + C eta_dot) - M_g        (the r-E-L, inverted)
//!         = J (W eta_ddot_cmd + W_dot eta_dot) + omega x J omega - M_g   (the N-E inversion)
//! none: M = J W eta_ddot_cmd                                 (no Coriolis or gyroscopic term)
//! ```
//!
//! `M_g` depends on the rotor speeds being computed (`Omega_r = sum s_i u_i`): the allocation is
//! iterated to a fixed point from the previous sample's `Omega_r` (a contraction by about
//! `Jr |omega| |du/dM|`, 1e-2 for the `paper` vehicle; at most [`GYRO_ITERATIONS`]).
//!
//! **Motor lead** ([`ControllerConfig::motor_lead`], off by default): with the vehicle's
//! first-order motor `tau_m u_dot = clamp(c) - u` (docs/design.md section 7) a sampled command `c`
//! held over the period `T` moves the motor by `u_{k+1} = c_k + (u_k - c_k) a`,
//! `a = exp(-T / tau_m)`. The controller runs that model on its own commands (an open-loop
//! observer `u_hat`, exact when the plant's motor is the model: it starts, like the plants, at
//! the start speeds) and commands
//!
//! ```text
//! c_k = clamp(u_hat_k + K (u_des_k - u_hat_k)),   K = (1 - exp(-T / tau_l)) / (1 - a)
//! ```
//!
//! for the allocated speeds `u_des`: at the samples the motor then follows `u_des` as a
//! first-order lag of time constant `tau_l` (`u_{k+1} = u_k + (1 - exp(-T / tau_l)) (u_des_k - u_k)`)
//! instead of `tau_m`, the lead-lag `(1 + tau_m s) / (1 + tau_l s)` on the command. `tau_l =
//! tau_m` is no lead (`K = 1`); `tau_l -> 0` is dead-beat (`K = 1 / (1 - a)`, about `tau_m / T`).
//! Commands clipped to the speed limits count as saturated rotors.
//!
//! Anti-windup by conditional integration: the attitude integrator does not integrate over a
//! sample whose allocation saturated a rotor, the position integrator not over one that
//! saturated a rotor or hit the tilt limit. Integrators are advanced by forward Euler over the
//! control period, after the output is computed: `int_{k+1} = int_k + T_c e_k`.

use std::fmt;
use std::str::FromStr;

use nalgebra::{Matrix3, Vector3};

use crate::control::allocation::{Allocator, SpeedLimits};
use crate::control::reference::{RefSample, Reference};
use crate::effects::Motor;
use crate::error::{Error, Result};
use crate::models::lagrange::LagrangeTerms;
use crate::models::{split, State};
use crate::sequence::EulerSequence;
use crate::vehicle::{RigidBody, Vehicle};

/// Time step of the attitude feed-forward differences, s.
pub const FEEDFORWARD_STEP: f64 = 1e-3;

/// Largest number of allocation passes for the gyroscopic fixed point.
pub const GYRO_ITERATIONS: usize = 12;

/// The attitude model inverted for the body torque.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Compensation {
    /// The literature Euler-Lagrange model: `M = J_R a + C eta_dot - M_g`.
    El,
    /// The revised Euler-Lagrange model: `M = W^-T (J_R a + C eta_dot) - M_g` (default).
    #[default]
    Rel,
    /// No Coriolis compensation: `M = J W a`.
    None,
}

impl Compensation {
    /// All three, in the order el, rel, none.
    pub const ALL: [Compensation; 3] = [Self::El, Self::Rel, Self::None];

    /// `"el"`, `"rel"` or `"none"`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::El => "el",
            Self::Rel => "rel",
            Self::None => "none",
        }
    }
}

impl fmt::Display for Compensation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Compensation {
    type Err = Error;
    /// `"el"`, `"rel"` or `"none"` (case-insensitive).
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "el" => Ok(Self::El),
            "rel" => Ok(Self::Rel),
            "none" => Ok(Self::None),
            _ => Err(Error::invalid(
                "compensation",
                "one of 'el', 'rel', 'none'",
                format!("{s:?}"),
            )),
        }
    }
}

/// PID gains, one per axis (x, y, z for the position loop; `eta1, eta2, eta3` for the attitude
/// loop).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pid {
    /// Proportional gains (1/s^2).
    pub kp: Vector3<f64>,
    /// Integral gains (1/s^3).
    pub ki: Vector3<f64>,
    /// Derivative gains (1/s).
    pub kd: Vector3<f64>,
}

impl Pid {
    /// The gains that put the three poles of each axis' error dynamics
    /// `e''' + kd e'' + kp e' + ki e = 0` at `-pole` (rad/s): `kd = 3 pole`, `kp = 3 pole^2`,
    /// `ki = pole^3`.
    pub fn triple_pole(pole: f64) -> Self {
        Self {
            kp: Vector3::repeat(3.0 * pole * pole),
            ki: Vector3::repeat(pole * pole * pole),
            kd: Vector3::repeat(3.0 * pole),
        }
    }

    /// [`Pid::triple_pole`] per axis: the poles of axis `i` at `-poles[i]` (rad/s).
    pub fn triple_poles(poles: &Vector3<f64>) -> Self {
        Self {
            kp: poles.map(|p| 3.0 * p * p),
            ki: poles.map(|p| p * p * p),
            kd: poles.map(|p| 3.0 * p),
        }
    }

    fn validate(&self, name: &str) -> Result<()> {
        for (term, v) in [("kp", self.kp), ("ki", self.ki), ("kd", self.kd)] {
            if let Some(i) = v.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(Error::invalid(
                    format!("gains.{name}.{term}[{i}]"),
                    "a finite gain >= 0",
                    v[i],
                ));
            }
        }
        Ok(())
    }
}

/// The gains of both loops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    /// Outer position loop.
    pub position: Pid,
    /// Inner attitude loop.
    pub attitude: Pid,
}

impl Gains {
    /// Triple-pole gains for both loops (see [`Pid::triple_pole`]).
    pub fn triple_pole(position_pole: f64, attitude_pole: f64) -> Self {
        Self {
            position: Pid::triple_pole(position_pole),
            attitude: Pid::triple_pole(attitude_pole),
        }
    }

    /// Checks that every gain is finite and `>= 0`, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.position.validate("position")?;
        self.attitude.validate("attitude")
    }

    /// The same gains with the attitude `kp`, `ki` and `kd` all multiplied by `scale`.
    pub fn scale_attitude(&self, scale: f64) -> Self {
        let mut g = *self;
        g.attitude.kp *= scale;
        g.attitude.ki *= scale;
        g.attitude.kd *= scale;
        g
    }

    /// The same gains with the attitude `ki` alone multiplied by `scale`.
    pub fn scale_attitude_ki(&self, scale: f64) -> Self {
        let mut g = *self;
        g.attitude.ki *= scale;
        g
    }
}

/// The controller's settings (a plain parameter struct).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerConfig {
    /// The attitude model inverted for the torque (default r-E-L).
    pub compensation: Compensation,
    /// Rotor speed limits (default `[0, 2 u_hover]`, [`SpeedLimits::for_vehicle`]).
    pub speed_limits: SpeedLimits,
    /// Largest tilt of the desired thrust axis from the vertical, rad, in `(0, pi/2)`
    /// (default 0.8).
    pub max_tilt: f64,
    /// Compensate the gyroscopic torque `M_g` in `el` and `rel` (default true).
    pub gyroscopic: bool,
    /// Conditional integration while saturated (default true).
    pub anti_windup: bool,
    /// `Some(eta_h)`: the attitude loop alone (default `None`, the cascade). The position loop
    /// is off: `eta_ref = eta_h` (rad) held, `eta_dot_ref = eta_ddot_ref = 0`, and the thrust
    /// balances the weight along the vertical, `T = m g / (R(eta) e3)_z` (the rotor force's
    /// vertical part is `m g`), so the attitude dynamics are those of the cascade's inner loop
    /// with nothing moving the reference. The reference only sets the recorded position error.
    pub attitude_hold: Option<Vector3<f64>>,
    /// `Some(tau_l)`: the motor lead of the module docs, the time constant (s, `> 0`) with which
    /// the vehicle's first-order motor is made to follow the allocated speeds (default `None`:
    /// the allocated speeds are the command). Needs a vehicle with a first-order motor.
    pub motor_lead: Option<f64>,
}

impl ControllerConfig {
    /// The defaults for `vehicle`.
    pub fn for_vehicle(vehicle: &Vehicle) -> Self {
        Self {
            compensation: Compensation::Rel,
            speed_limits: SpeedLimits::for_vehicle(vehicle),
            max_tilt: 0.8,
            gyroscopic: true,
            anti_windup: true,
            attitude_hold: None,
            motor_lead: None,
        }
    }
}

/// What one trajectory's controller carries from sample to sample.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerState {
    /// `int(e_p)`, m s.
    pub position_integral: Vector3<f64>,
    /// `int(e)`, rad s.
    pub attitude_integral: Vector3<f64>,
    /// The rotor speeds of the last update (held by the plant until the next), rad/s.
    pub u: Vec<f64>,
    /// `Omega_r` of the last update (the gyroscopic fixed point's start), rad/s.
    pub spin: f64,
    /// The last desired attitude (picks the Euler-angle branch of the next one), rad.
    pub eta_hint: Vector3<f64>,
    /// With the motor lead: the observer's motor speeds `u_hat` at the next update, rad/s
    /// (empty without it).
    pub motor: Vec<f64>,
}

/// Everything one update computed (for records and diagnostics).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlOutput {
    /// The reference at the update time.
    pub reference: RefSample,
    /// Desired attitude, rad.
    pub eta_ref: Vector3<f64>,
    /// Attitude-rate feed-forward, rad/s.
    pub eta_dot_ref: Vector3<f64>,
    /// Attitude-acceleration feed-forward, rad/s^2.
    pub eta_ddot_ref: Vector3<f64>,
    /// Commanded `eta_ddot`, rad/s^2.
    pub eta_ddot_cmd: Vector3<f64>,
    /// `e = wrap(eta_ref - eta)`, rad (each component in `(-pi, pi]`).
    pub attitude_error: Vector3<f64>,
    /// `e_p = p_ref - p`, m.
    pub position_error: Vector3<f64>,
    /// Commanded thrust, N.
    pub thrust: f64,
    /// Total body torque the compensation asks for (`M + M_g`), N m.
    pub torque: Vector3<f64>,
    /// Rotor moment handed to the allocation, N m.
    pub rotor_torque: Vector3<f64>,
    /// Number of rotors clipped to the speed limits.
    pub saturated: usize,
    /// The desired thrust axis was tilted back to `max_tilt`.
    pub tilt_limited: bool,
}

/// Wraps each component to `(-pi, pi]`.
#[inline]
pub fn wrap_angles(x: &Vector3<f64>) -> Vector3<f64> {
    x.map(|a| {
        let w = a - std::f64::consts::TAU * (a / std::f64::consts::TAU).round();
        if w <= -std::f64::consts::PI {
            w + std::f64::consts::TAU
        } else {
            w
        }
    })
}

/// The Euler angles `eta` of sequence `seq` of the rotation `r` (`R(eta) = r`), choosing of the
/// two solutions (and their `2 pi` copies) the one nearest `hint`.
///
/// For `R = R_a(alpha) R_b(beta) R_c(gamma)`, `eta = (gamma, beta, alpha)`, with `eps = +1` for a
/// cyclic and `-1` for an anticyclic axis order: Tait-Bryan `beta = asin(eps R_ac)`,
/// `alpha = atan2(-eps R_bc, R_cc)`, `gamma = atan2(-eps R_ab, R_aa)`; proper Euler (`c = a`,
/// `d` the third axis) `beta = acos(R_aa)`, `alpha = atan2(R_ba, -eps R_da)`,
/// `gamma = atan2(R_ab, eps R_ad)`. At the singularity only one combination of `alpha` and
/// `gamma` is defined; the formulas then return one valid set.
///
/// ```
/// use approx::assert_relative_eq;
/// use fastrotor_dynamics::control::euler_angles;
/// use fastrotor_dynamics::EulerSequence;
/// use nalgebra::Vector3;
/// let eta = Vector3::new(0.3, -0.2, 2.9);
/// for seq in EulerSequence::ALL {
///     let back = euler_angles(seq, &seq.rotation(&eta), &eta);
///     assert_relative_eq!(back, eta, epsilon = 1e-12);
/// }
/// ```
pub fn euler_angles(seq: EulerSequence, r: &Matrix3<f64>, hint: &Vector3<f64>) -> Vector3<f64> {
    let [a, b, c] = seq.axes();
    let eps = if (b + 3 - a) % 3 == 1 { 1.0 } else { -1.0 };
    let (alpha, beta, gamma, alt_beta) = if a != c {
        let beta = (eps * r[(a, c)]).clamp(-1.0, 1.0).asin();
        let alpha = (-eps * r[(b, c)]).atan2(r[(c, c)]);
        let gamma = (-eps * r[(a, b)]).atan2(r[(a, a)]);
        (alpha, beta, gamma, std::f64::consts::PI - beta)
    } else {
        let d = 3 - a - b;
        let beta = r[(a, a)].clamp(-1.0, 1.0).acos();
        let alpha = r[(b, a)].atan2(-eps * r[(d, a)]);
        let gamma = r[(a, b)].atan2(eps * r[(a, d)]);
        (alpha, beta, gamma, -beta)
    };
    let near =
        |x: f64, h: f64| x + std::f64::consts::TAU * ((h - x) / std::f64::consts::TAU).round();
    let pick = |g: f64, bb: f64, al: f64| {
        Vector3::new(near(g, hint[0]), near(bb, hint[1]), near(al, hint[2]))
    };
    let one = pick(gamma, beta, alpha);
    let two = pick(
        gamma + std::f64::consts::PI,
        alt_beta,
        alpha + std::f64::consts::PI,
    );
    if (one - hint).norm_squared() <= (two - hint).norm_squared() {
        one
    } else {
        two
    }
}

/// The desired thrust axis of the force `f` (world frame), tilted back to `max_tilt` (rad) from
/// the vertical if needed; `true` when it was. A vanishing or downward-vertical force gives `e3`.
#[inline]
pub fn thrust_axis(f: &Vector3<f64>, max_tilt: f64) -> (Vector3<f64>, bool) {
    let norm = f.norm();
    if norm.is_nan() || norm <= 0.0 || !norm.is_finite() {
        return (Vector3::z(), true);
    }
    let z = f / norm;
    if z.z >= max_tilt.cos() {
        return (z, false);
    }
    let h = (z.x * z.x + z.y * z.y).sqrt();
    if h.is_nan() || h <= 0.0 {
        return (Vector3::z(), true);
    }
    let (s, c) = max_tilt.sin_cos();
    (Vector3::new(s * z.x / h, s * z.y / h, c), true)
}

/// The rotation with third column `z_d` (unit) whose body x axis lies in the vertical plane of
/// heading `yaw`: `x_d = y_c x z_d / |y_c x z_d|`, `y_c = (-sin yaw, cos yaw, 0)`,
/// `y_d = z_d x x_d`. For `zyx` its angles are `(phi_d, theta_d, yaw)`.
#[inline]
pub fn desired_rotation(z_d: &Vector3<f64>, yaw: f64) -> Matrix3<f64> {
    let (s, c) = yaw.sin_cos();
    let y_c = Vector3::new(-s, c, 0.0);
    let x = y_c.cross(z_d);
    let x_d = x / x.norm();
    let y_d = z_d.cross(&x_d);
    Matrix3::from_columns(&[x_d, y_d, *z_d])
}

/// The desired attitude (Euler angles of `seq`, branch nearest `hint`) for the rotor force `f`
/// (world, N) and heading `yaw` (rad), and whether the tilt limit `max_tilt` (rad) was hit.
///
/// ```
/// use approx::assert_relative_eq;
/// use fastrotor_dynamics::control::desired_attitude;
/// use fastrotor_dynamics::EulerSequence;
/// use nalgebra::Vector3;
/// let f = Vector3::new(1.0, -2.0, 11.0);
/// let (eta, limited) = desired_attitude(EulerSequence::Zyx, &f, 0.4, 0.8, &Vector3::zeros());
/// assert!(!limited);
/// assert_relative_eq!(eta[2], 0.4, epsilon = 1e-14); // the yaw is the reference's
/// let r = EulerSequence::Zyx.rotation(&eta);
/// assert_relative_eq!(r.column(2).into_owned(), f.normalize(), epsilon = 1e-14);
/// ```
#[inline]
pub fn desired_attitude(
    seq: EulerSequence,
    f: &Vector3<f64>,
    yaw: f64,
    max_tilt: f64,
    hint: &Vector3<f64>,
) -> (Vector3<f64>, bool) {
    let (z_d, limited) = thrust_axis(f, max_tilt);
    let r_d = desired_rotation(&z_d, yaw);
    (euler_angles(seq, &r_d, hint), limited)
}

/// The total body torque `M + M_g` (N m) that `compensation` commands for `eta_ddot_cmd` at the
/// state of `terms` (module docs); the gyroscopic part is removed by the caller.
///
/// ```
/// use approx::assert_relative_eq;
/// use fastrotor_dynamics::control::{attitude_torque, Compensation};
/// use fastrotor_dynamics::models::lagrange::LagrangeTerms;
/// use fastrotor_dynamics::EulerSequence;
/// use nalgebra::{Matrix3, Vector3};
/// let j = Matrix3::from_diagonal(&Vector3::new(0.0131, 0.0131, 0.0234));
/// let (eta, eta_dot, a) = (Vector3::new(0.3, -0.4, 1.0), Vector3::new(0.5, -0.7, 1.2), Vector3::new(2.0, -1.0, 0.5));
/// let t = LagrangeTerms::new(EulerSequence::Zyx, &j, &eta, &eta_dot);
/// // r-E-L inverted is the Newton-Euler inversion J (W a + W_dot eta_dot) + omega x J omega.
/// let ne = j * (t.w_mat * a + t.w_dot_eta_dot) + t.omega.cross(&(j * t.omega));
/// assert_relative_eq!(attitude_torque(Compensation::Rel, &j, &t, &a), ne, epsilon = 1e-15);
/// ```
#[inline]
pub fn attitude_torque(
    compensation: Compensation,
    inertia: &Matrix3<f64>,
    terms: &LagrangeTerms,
    eta_ddot_cmd: &Vector3<f64>,
) -> Vector3<f64> {
    match compensation {
        Compensation::El => terms.j_r * eta_ddot_cmd + terms.c_eta_dot,
        Compensation::Rel => {
            let tau = terms.j_r * eta_ddot_cmd + terms.c_eta_dot;
            terms
                .w_mat
                .transpose()
                .lu()
                .solve(&tau)
                .unwrap_or_else(|| Vector3::repeat(f64::NAN))
        }
        Compensation::None => inertia * (terms.w_mat * eta_ddot_cmd),
    }
}

/// The controller of one vehicle: parameters, allocation and settings, shared by every
/// trajectory (its per-trajectory state is a [`ControllerState`]).
#[derive(Clone, Debug)]
pub struct Controller {
    body: RigidBody,
    sequence: EulerSequence,
    allocator: Allocator,
    config: ControllerConfig,
    motor: Motor,
}

impl Controller {
    /// The controller of `vehicle` for Euler sequence `sequence`, validated.
    pub fn new(
        vehicle: &Vehicle,
        sequence: EulerSequence,
        config: ControllerConfig,
    ) -> Result<Self> {
        let body = vehicle.body()?;
        let allocator = Allocator::new(vehicle, config.speed_limits)?;
        let half_pi = std::f64::consts::FRAC_PI_2;
        if !(config.max_tilt > 0.0 && config.max_tilt < half_pi) {
            return Err(Error::invalid(
                "max_tilt",
                "an angle in (0, pi/2) (rad)",
                config.max_tilt,
            ));
        }
        if let Some(eta_h) = config.attitude_hold {
            let tilt = sequence.rotation(&eta_h)[(2, 2)].clamp(-1.0, 1.0).acos();
            if !(eta_h.iter().all(|x| x.is_finite()) && tilt < config.max_tilt) {
                return Err(Error::invalid(
                    "attitude_hold",
                    format!(
                        "finite angles (rad) tilting the body less than max_tilt = {} rad",
                        config.max_tilt
                    ),
                    format!("{:?} (tilt {tilt} rad)", eta_h.as_slice()),
                ));
            }
        }
        if let Some(lead) = config.motor_lead {
            if vehicle.motor.is_ideal() {
                return Err(Error::invalid(
                    "motor_lead",
                    "None for a vehicle without a first-order motor (the lead inverts its time constant)",
                    lead,
                ));
            }
            if !(lead.is_finite() && lead > 0.0) {
                return Err(Error::invalid(
                    "motor_lead",
                    "a finite time constant > 0 (s)",
                    lead,
                ));
            }
        }
        Ok(Self {
            body,
            sequence,
            allocator,
            config,
            motor: vehicle.motor,
        })
    }

    /// The settings.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The Euler sequence of the measured and desired angles.
    pub fn sequence(&self) -> EulerSequence {
        self.sequence
    }

    /// The allocation.
    pub fn allocator(&self) -> &Allocator {
        &self.allocator
    }

    /// The rigid-body parameters the inversion uses.
    pub fn body(&self) -> &RigidBody {
        &self.body
    }

    /// A fresh state for a trajectory starting at `q0`: zero integrators, rotors at the speed
    /// that balances gravity (clipped to the limits), branch hint `eta(q0)`.
    pub fn start(&self, q0: &State) -> ControllerState {
        let n = self.allocator.n_rotors();
        let mut u = vec![0.0; n];
        let weight = self.body.mass * self.body.gravity;
        self.allocator.allocate(weight, &Vector3::zeros(), &mut u);
        let motor = match self.config.motor_lead {
            Some(_) => u
                .iter()
                .map(|x| x.clamp(self.motor.speed_min, self.motor.speed_max))
                .collect(),
            None => Vec::new(),
        };
        ControllerState {
            position_integral: Vector3::zeros(),
            attitude_integral: Vector3::zeros(),
            spin: self.allocator.spin_sum(&u),
            u,
            eta_hint: Vector3::new(q0[3], q0[4], q0[5]),
            motor,
        }
    }

    /// The state on `reference` at time `t`: its position and velocity, the attitude its
    /// acceleration and yaw demand, `eta_ff`, and that attitude's rate `eta_dot_ff` (the
    /// feed-forward of the module docs; the branch of `zyx`-like angles nearest `(0, 0, yaw)`).
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use fastrotor_dynamics::control::{Controller, ControllerConfig, Helix, Reference, YawMode};
    /// use fastrotor_dynamics::{EulerSequence, Vehicle};
    /// use nalgebra::Vector3;
    /// let v = Vehicle::paper();
    /// let ctl = Controller::new(&v, EulerSequence::Zyx, ControllerConfig::for_vehicle(&v)).unwrap();
    /// let helix = Helix { start: Vector3::zeros(), radius: 2.0, rate: 1.2, climb: 0.0, yaw: YawMode::Tangent };
    /// let q = ctl.reference_state(&helix, 0.0);
    /// assert_relative_eq!(q[11], 1.2, epsilon = 1e-9); // yaw rate of the tangent yaw
    /// ```
    pub fn reference_state<R: Reference + ?Sized>(&self, reference: &R, t: f64) -> State {
        let r = reference.sample(t);
        let [eta, eta_dot, _] = self.feedforward(&r, &Vector3::new(0.0, 0.0, r.yaw));
        crate::models::join(&r.p, &eta, &r.v, &eta_dot)
    }

    /// The desired attitude of the reference alone and its first two derivatives (module docs).
    pub fn feedforward(&self, r: &RefSample, hint: &Vector3<f64>) -> [Vector3<f64>; 3] {
        let m = self.body.mass;
        let mut f = r.a * m;
        f.z += m * self.body.gravity;
        let phi = |f: &Vector3<f64>, yaw: f64, hint: &Vector3<f64>| {
            desired_attitude(self.sequence, f, yaw, self.config.max_tilt, hint).0
        };
        let eta0 = phi(&f, r.yaw, hint);
        let still = r.jerk == Vector3::zeros()
            && r.snap == Vector3::zeros()
            && r.yaw_rate == 0.0
            && r.yaw_acc == 0.0;
        if still {
            return [eta0, Vector3::zeros(), Vector3::zeros()];
        }
        let h = FEEDFORWARD_STEP;
        let side = |sign: f64| {
            let fs = f + r.jerk * (m * sign * h) + r.snap * (m * 0.5 * h * h);
            let ys = r.yaw + sign * h * r.yaw_rate + 0.5 * h * h * r.yaw_acc;
            phi(&fs, ys, &eta0)
        };
        let (plus, minus) = (side(1.0), side(-1.0));
        [
            eta0,
            (plus - minus) / (2.0 * h),
            (plus - eta0 * 2.0 + minus) / (h * h),
        ]
    }

    /// The motor lead of the module docs: turns the allocated speeds in `state.u` into the
    /// commands, steps the observer `state.motor` over the period, returns the number of
    /// commands clipped to the speed limits.
    fn lead(&self, state: &mut ControllerState, period: f64, lead: f64) -> usize {
        let m = &self.motor;
        let a = (-period / m.time_constant).exp();
        let gain = -(-period / lead).exp_m1() / -(-period / m.time_constant).exp_m1();
        let lim = self.config.speed_limits;
        let mut clipped = 0;
        for (u, hat) in state.u.iter_mut().zip(state.motor.iter_mut()) {
            let c = *hat + gain * (*u - *hat);
            let held = c.clamp(lim.min, lim.max);
            if held != c {
                clipped += 1;
            }
            *u = held;
            let target = held.clamp(m.speed_min, m.speed_max);
            *hat = target + (*hat - target) * a;
        }
        clipped
    }

    /// One control update at time `t` (s) from the measured state `q` (canonical), with control
    /// period `period` (s, the integrators' step). Writes the rotor speeds into `state.u` and
    /// returns what was computed. Allocates nothing.
    pub fn update<R: Reference + ?Sized>(
        &self,
        state: &mut ControllerState,
        t: f64,
        period: f64,
        q: &State,
        reference: &R,
        gains: &Gains,
    ) -> ControlOutput {
        let [p, eta, p_dot, eta_dot] = split(q);
        let body = &self.body;
        let cfg = &self.config;
        let r = reference.sample(t);

        // Outer loop: desired acceleration, rotor force, thrust and attitude (or the held
        // attitude with the position loop off).
        let e_p = r.p - p;
        let (f, eta_ref, tilt_limited, eta_dot_ref, eta_ddot_ref) = match cfg.attitude_hold {
            None => {
                let gp = &gains.position;
                let e_v = r.v - p_dot;
                let a_des = r.a
                    + gp.kp.component_mul(&e_p)
                    + gp.ki.component_mul(&state.position_integral)
                    + gp.kd.component_mul(&e_v);
                let mut f = a_des * body.mass;
                f.z += body.mass * body.gravity;
                let (eta_ref, limited) =
                    desired_attitude(self.sequence, &f, r.yaw, cfg.max_tilt, &state.eta_hint);
                let [_, ff_dot, ff_ddot] = self.feedforward(&r, &eta_ref);
                (f, eta_ref, limited, ff_dot, ff_ddot)
            }
            Some(eta_h) => {
                // T = f . R e3 = m g / (R e3)_z: f = T R e3 has vertical part m g.
                let z = self.sequence.rotation(&eta).column(2).into_owned();
                let weight = body.mass * body.gravity;
                let f = z * (weight / z.z.max(1e-3));
                (f, eta_h, false, Vector3::zeros(), Vector3::zeros())
            }
        };

        // Inner loop.
        let ga = &gains.attitude;
        let e = wrap_angles(&(eta_ref - eta));
        let e_dot = eta_dot_ref - eta_dot;
        let eta_ddot_cmd = eta_ddot_ref
            + ga.kp.component_mul(&e)
            + ga.ki.component_mul(&state.attitude_integral)
            + ga.kd.component_mul(&e_dot);
        let terms = LagrangeTerms::new(self.sequence, &body.inertia, &eta, &eta_dot);
        let torque = attitude_torque(cfg.compensation, &body.inertia, &terms, &eta_ddot_cmd);
        let thrust = f.dot(&terms.rotation.column(2)).max(0.0);

        // Allocation, with the gyroscopic torque M_g = -Jr (omega x e3) Omega_r removed at the
        // fixed point of Omega_r.
        let gyro = cfg.gyroscopic && cfg.compensation != Compensation::None;
        let omega = terms.omega;
        let m_g = |spin: f64| {
            let jr = body.rotor_inertia * spin;
            Vector3::new(-jr * omega.y, jr * omega.x, 0.0)
        };
        let mut spin = state.spin;
        let mut rotor_torque = torque;
        let mut saturated = 0;
        for _ in 0..(if gyro { GYRO_ITERATIONS } else { 1 }) {
            rotor_torque = if gyro { torque - m_g(spin) } else { torque };
            saturated = self.allocator.allocate(thrust, &rotor_torque, &mut state.u);
            let new_spin = self.allocator.spin_sum(&state.u);
            let converged = (new_spin - spin).abs() <= 1e-13 * (1.0 + new_spin.abs());
            spin = new_spin;
            if converged || !gyro {
                break;
            }
        }
        state.spin = spin;
        if let Some(lead) = cfg.motor_lead {
            saturated = saturated.max(self.lead(state, period, lead));
        }

        // Integrators (conditional integration while saturated).
        let hold = cfg.anti_windup && saturated > 0;
        if !hold && e.iter().all(|x| x.is_finite()) {
            state.attitude_integral += e * period;
        }
        if cfg.attitude_hold.is_none()
            && !(hold || (cfg.anti_windup && tilt_limited))
            && e_p.iter().all(|x| x.is_finite())
        {
            state.position_integral += e_p * period;
        }
        if eta_ref.iter().all(|x| x.is_finite()) {
            state.eta_hint = eta_ref;
        }

        ControlOutput {
            reference: r,
            eta_ref,
            eta_dot_ref,
            eta_ddot_ref,
            eta_ddot_cmd,
            attitude_error: e,
            position_error: e_p,
            thrust,
            torque,
            rotor_torque,
            saturated,
            tilt_limited,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn euler_angles_round_trip_every_sequence_and_branch() {
        let etas = [
            Vector3::new(0.3, -0.2, 2.9),
            Vector3::new(-2.5, 1.2, -0.4),
            Vector3::new(1.0, 2.0, 3.0),
            Vector3::new(0.1, -2.8, 7.0),
        ];
        for seq in EulerSequence::ALL {
            for eta in etas {
                let r = seq.rotation(&eta);
                // Far from the truth, the result is still a valid set of angles of r.
                let any = euler_angles(seq, &r, &Vector3::zeros());
                assert_relative_eq!(seq.rotation(&any), r, epsilon = 1e-12);
                // Near it, it is the truth (whichever branch eta is on).
                let back = euler_angles(seq, &r, &(eta + Vector3::repeat(0.05)));
                assert_relative_eq!(back, eta, epsilon = 1e-11);
            }
        }
    }

    #[test]
    fn desired_attitude_inverts_the_thrust_direction() {
        let f = Vector3::new(-3.0, 2.0, 10.0);
        for seq in EulerSequence::ALL {
            let hint = Vector3::new(0.1, 0.4, 0.2);
            let (eta, limited) = desired_attitude(seq, &f, 0.7, 1.2, &hint);
            assert!(!limited);
            let r = seq.rotation(&eta);
            assert_relative_eq!(r.column(2).into_owned(), f.normalize(), epsilon = 1e-13);
            // The body x axis has heading 0.7 (lies in that vertical plane).
            let x = r.column(0);
            assert_relative_eq!(x.y.atan2(x.x), 0.7, epsilon = 1e-13);
        }
        let (z, limited) = thrust_axis(&Vector3::new(10.0, 0.0, 1.0), 0.5);
        assert!(limited);
        assert_relative_eq!(z.z, 0.5f64.cos(), epsilon = 1e-15);
    }

    #[test]
    fn wrap_is_into_minus_pi_pi() {
        let w = wrap_angles(&Vector3::new(3.5, -3.5, std::f64::consts::PI));
        assert_relative_eq!(w[0], 3.5 - std::f64::consts::TAU);
        assert_relative_eq!(w[1], -3.5 + std::f64::consts::TAU);
        assert_relative_eq!(w[2], std::f64::consts::PI);
    }

    fn motor_vehicle(tau: f64) -> Vehicle {
        Vehicle {
            motor: Motor {
                time_constant: tau,
                ..Motor::default()
            },
            ..Vehicle::paper()
        }
    }

    #[test]
    fn motor_lead_makes_the_motor_follow_with_the_lead_time_constant() {
        let (tau, lead, period) = (0.03, 0.01, 0.002);
        let v = motor_vehicle(tau);
        let config = ControllerConfig {
            motor_lead: Some(lead),
            ..ControllerConfig::for_vehicle(&v)
        };
        let ctl = Controller::new(&v, EulerSequence::Zyx, config).unwrap();
        let mut state = ctl.start(&State::zeros());
        let mut motor = state.motor.clone(); // the plant's motor, stepped exactly
        let a = (-period / tau).exp();
        let b = (-period / lead).exp();
        let hover = v.hover_speed();
        for k in 0..50 {
            // Allocated speeds that move every sample (a small staircase about hover).
            let want: Vec<f64> = (0..4)
                .map(|i| hover + 20.0 * ((k + i) as f64 * 0.3).sin())
                .collect();
            state.u.copy_from_slice(&want);
            let before = motor.clone();
            assert_eq!(ctl.lead(&mut state, period, lead), 0);
            for i in 0..4 {
                // The plant's motor under the held command, closed form.
                motor[i] = state.u[i] + (motor[i] - state.u[i]) * a;
                // It moved towards the allocated speed as a lag of tau_l would have.
                let lagged = want[i] + (before[i] - want[i]) * b;
                assert_relative_eq!(motor[i], lagged, max_relative = 1e-12);
                // The observer is the plant's motor.
                assert_relative_eq!(state.motor[i], motor[i], max_relative = 1e-12);
            }
        }
        // A lead equal to the motor's own time constant is no lead.
        let mut same = ctl.start(&State::zeros());
        same.u.iter_mut().for_each(|u| *u = hover + 5.0);
        ctl.lead(&mut same, period, tau);
        assert!(same.u.iter().all(|u| (u - hover - 5.0).abs() < 1e-9));
        // A command beyond the speed limits is clipped and counted.
        let mut big = ctl.start(&State::zeros());
        big.u.iter_mut().for_each(|u| *u = 1.9 * hover);
        assert_eq!(ctl.lead(&mut big, period, lead), 4);
        assert!(big.u.iter().all(|u| *u == 2.0 * hover));
    }

    #[test]
    fn motor_lead_needs_a_motor_and_a_positive_time_constant() {
        let ideal = Vehicle::paper();
        let with = |v: &Vehicle, lead: f64| {
            let config = ControllerConfig {
                motor_lead: Some(lead),
                ..ControllerConfig::for_vehicle(v)
            };
            Controller::new(v, EulerSequence::Zyx, config).map(|_| ())
        };
        let e = with(&ideal, 0.01).unwrap_err().to_string();
        assert!(
            e.contains("motor_lead") && e.contains("first-order motor"),
            "{e}"
        );
        for bad in [0.0, -0.01, f64::NAN, f64::INFINITY] {
            let e = with(&motor_vehicle(0.03), bad).unwrap_err().to_string();
            assert!(e.contains("motor_lead"), "{e}");
        }
        assert!(with(&motor_vehicle(0.03), 0.01).is_ok());
    }

    #[test]
    fn compensation_names_parse() {
        for c in Compensation::ALL {
            assert_eq!(c.name().parse::<Compensation>().unwrap(), c);
        }
        assert!("ne".parse::<Compensation>().is_err());
    }
}
