//! The three multirotor models of docs/design.md section 3, one file each, behind one [`Model`]
//! trait.
//!
//! | model | file | native state | attitude equation |
//! |---|---|---|---|
//! | [`NewtonEuler`] (N-E) | `newton_euler.rs` | `[p, eta, v_body, omega_body]` | `J omega_dot = M - omega x J omega` (paper eq. 2) |
//! | [`EulerLagrange`] (E-L, literature) | `euler_lagrange.rs` | `q = [p, eta, p_dot, eta_dot]` | `M = J_R eta_ddot + C eta_dot` (eq. 4 / 11) |
//! | [`RevisedEulerLagrange`] (r-E-L) | `revised_euler_lagrange.rs` | `q` | `W^T M = J_R eta_ddot + C eta_dot` (eq. 31) |
//! | [`NewtonEulerQuat`] (N-E, quaternion; beyond the paper) | `newton_euler_quat.rs` | `[p, quat, v_body, omega_body]` (13) | as N-E |
//!
//! `M` above is the total body torque: rotor moments, plus the gyroscopic torque
//! `M_g = -Jr (omega x e3) Omega_r` when [`ModelOptions::gyroscopic`] is on, plus the
//! rotor-acceleration reaction `-Jr Omega_r_dot e3` when [`ModelOptions::rotor_acceleration`] is
//! on. Each model is integrated in its own native coordinates; `q` is what goes in and comes out.

mod euler_lagrange;
pub mod lagrange;
mod newton_euler;
pub mod newton_euler_quat;
mod revised_euler_lagrange;

pub use euler_lagrange::EulerLagrange;
pub use newton_euler::NewtonEuler;
pub use newton_euler_quat::{NewtonEulerQuat, QuatState};
pub use revised_euler_lagrange::RevisedEulerLagrange;

use nalgebra::{Matrix3, SVector, Vector3};
use std::fmt;
use std::str::FromStr;

use crate::error::Error;
use crate::lanes::Lane;
use crate::sequence::EulerSequence;
use crate::vehicle::{Drive, RigidBody};

/// A 12-dimensional state: canonical `q = [p, eta, p_dot, eta_dot]`, or a model's native state.
/// `T = f64` (the public type); the exact Jacobians ([`crate::jacobian`]) run the same equations
/// on dual numbers.
pub type State<T = f64> = SVector<T, 12>;

/// The scalar the reference equations are written over: `f64` (every public entry point), or a
/// dual number of forward-mode automatic differentiation ([`crate::jacobian`]). The glue shared
/// with the fast kernels (the mixer, the body torque, the sines and cosines, the stage loop) is
/// written over the crate's [`Lane`] trait, which the dual implements as a one-lane vector, so
/// it stays written once. Generic code calls [`Lane::mul_add`] and [`Lane::sin_cos`] by name
/// (their `f64` versions are the reference's: a product then a sum, the C library's), which
/// keeps the `f64` instantiation bit-identical to the reference.
pub(crate) trait Real: nalgebra::RealField + Copy + Lane {}
impl<T: nalgebra::RealField + Copy + Lane> Real for T {}

/// The equations of a model over any [`Real`] scalar: what [`Model`]'s `f64` methods run, and
/// what [`crate::jacobian`] differentiates.
pub(crate) trait Equations: Model {
    /// [`Model::native_from_q`].
    fn native_from_q_t<T: Real>(&self, q: &State<T>) -> State<T>;
    /// [`Model::q_from_native`].
    fn q_from_native_t<T: Real>(&self, x: &State<T>) -> State<T>;
    /// [`Model::derivative`].
    fn derivative_t<T: Real>(&self, x: &State<T>, drive: &Drive<T>) -> State<T>;
    /// [`Model::q_derivative`].
    fn q_derivative_t<T: Real>(&self, q: &State<T>, drive: &Drive<T>) -> State<T>;
}

/// `x` as a constant of the scalar type `T`.
#[inline(always)]
pub(crate) fn c<T: Lane>(x: f64) -> T {
    T::splat(x)
}

/// Modelling choices shared by the three models.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelOptions {
    /// Euler sequence of `eta` (default `zyx`).
    pub sequence: EulerSequence,
    /// Include the gyroscopic torque `M_g = -Jr (omega x e3) Omega_r` (default on, as the paper).
    pub gyroscopic: bool,
    /// Include the rotor-acceleration reaction torque `-Jr (sum s_i u_dot_i) e3` (default off, as
    /// the paper). Held-sample inputs have `u_dot = 0` within a step.
    pub rotor_acceleration: bool,
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self {
            sequence: EulerSequence::Zyx,
            gyroscopic: true,
            rotor_acceleration: false,
        }
    }
}

/// Which model: the paper's three, or the singularity-free N-E of docs/design.md section 7.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ModelKind {
    /// Newton-Euler, [`NewtonEuler`].
    NewtonEuler,
    /// Literature Euler-Lagrange, [`EulerLagrange`].
    EulerLagrange,
    /// Revised Euler-Lagrange, [`RevisedEulerLagrange`] (default).
    #[default]
    RevisedEulerLagrange,
    /// Newton-Euler with a unit-quaternion attitude, [`NewtonEulerQuat`]: no Euler
    /// singularity (not one of the paper's models, so not in [`ModelKind::ALL`]).
    NewtonEulerQuat,
}

impl ModelKind {
    /// The paper's three, in the order N-E, E-L, r-E-L (the models the paper compares).
    pub const ALL: [ModelKind; 3] = [
        Self::NewtonEuler,
        Self::EulerLagrange,
        Self::RevisedEulerLagrange,
    ];

    /// Every model: [`ModelKind::ALL`], then [`ModelKind::NewtonEulerQuat`].
    pub const EVERY: [ModelKind; 4] = [
        Self::NewtonEuler,
        Self::EulerLagrange,
        Self::RevisedEulerLagrange,
        Self::NewtonEulerQuat,
    ];

    /// Whether its native state holds Euler angles, so that it stops at their singularity
    /// (every model but [`ModelKind::NewtonEulerQuat`]).
    pub const fn has_euler_singularity(self) -> bool {
        !matches!(self, Self::NewtonEulerQuat)
    }

    /// Short name: `"ne"`, `"el"`, `"rel"` or `"ne-quat"`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::NewtonEuler => "ne",
            Self::EulerLagrange => "el",
            Self::RevisedEulerLagrange => "rel",
            Self::NewtonEulerQuat => "ne-quat",
        }
    }

    /// Long name, accepted by `parse` as an alias of [`ModelKind::name`]: `"newton-euler"`,
    /// `"euler-lagrange"`, `"revised-euler-lagrange"` or `"newton-euler-quaternion"`.
    pub const fn long_name(self) -> &'static str {
        match self {
            Self::NewtonEuler => "newton-euler",
            Self::EulerLagrange => "euler-lagrange",
            Self::RevisedEulerLagrange => "revised-euler-lagrange",
            Self::NewtonEulerQuat => "newton-euler-quaternion",
        }
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ModelKind {
    type Err = Error;
    /// `"ne"`, `"el"`, `"rel"`, `"ne-quat"` or `"newton-euler"`, `"euler-lagrange"`,
    /// `"revised-euler-lagrange"`, `"newton-euler-quaternion"` (case-insensitive, `_` or `-`).
    fn from_str(s: &str) -> Result<Self, Error> {
        let key = s.to_ascii_lowercase().replace('_', "-");
        Self::EVERY
            .into_iter()
            .find(|m| key == m.name() || key == m.long_name())
            .ok_or_else(|| {
                Error::invalid(
                    "model",
                    "one of 'ne', 'el', 'rel', 'ne-quat' (or 'newton-euler', 'euler-lagrange', 'revised-euler-lagrange', 'newton-euler-quaternion')",
                    format!("{s:?}"),
                )
            })
    }
}

/// A multirotor model: a right-hand side in native coordinates and the conversions to and
/// from canonical `q`.
pub trait Model: Copy + Send + Sync {
    /// Which model this is.
    const KIND: ModelKind;

    /// The modelling options.
    fn options(&self) -> &ModelOptions;

    /// The rigid-body parameters.
    fn body(&self) -> &RigidBody;

    /// The native state of canonical `q` (the identity for the Euler-Lagrange models).
    fn native_from_q(&self, q: &State) -> State;

    /// Canonical `q` of a native state.
    fn q_from_native(&self, x: &State) -> State;

    /// Time derivative of the native state under `drive`.
    fn derivative(&self, x: &State, drive: &Drive) -> State;

    /// Time derivative of canonical `q` under `drive`, whatever the native coordinates.
    fn q_derivative(&self, q: &State, drive: &Drive) -> State;
}

/// Splits a state into its four 3-vectors.
#[inline(always)]
pub fn split<T: nalgebra::RealField + Copy>(x: &State<T>) -> [Vector3<T>; 4] {
    [
        x.fixed_rows::<3>(0).into(),
        x.fixed_rows::<3>(3).into(),
        x.fixed_rows::<3>(6).into(),
        x.fixed_rows::<3>(9).into(),
    ]
}

/// Joins four 3-vectors into a state.
#[inline(always)]
pub fn join<T: nalgebra::RealField + Copy>(
    a: &Vector3<T>,
    b: &Vector3<T>,
    c: &Vector3<T>,
    d: &Vector3<T>,
) -> State<T> {
    let mut x = State::zeros();
    x.fixed_rows_mut::<3>(0).copy_from(a);
    x.fixed_rows_mut::<3>(3).copy_from(b);
    x.fixed_rows_mut::<3>(6).copy_from(c);
    x.fixed_rows_mut::<3>(9).copy_from(d);
    x
}

/// The total body torque of docs/design.md section 2 at body rate `omega`:
/// `M + M_g + M_a`, `M_g = -Jr (omega x e3) Omega_r` (if gyroscopic),
/// `M_a = -Jr Omega_r_dot e3` (if rotor_acceleration). The nalgebra face of
/// `body_torque_lanes`, which the fast kernels share.
#[inline(always)]
pub fn body_torque(
    body: &RigidBody,
    options: &ModelOptions,
    omega: &Vector3<f64>,
    drive: &Drive,
) -> Vector3<f64> {
    body_torque_t(body, options, omega, drive)
}

/// [`body_torque`] over any [`Real`] scalar.
#[inline(always)]
pub(crate) fn body_torque_t<T: Real>(
    body: &RigidBody,
    options: &ModelOptions,
    omega: &Vector3<T>,
    drive: &Drive<T>,
) -> Vector3<T> {
    let omega = [omega.x, omega.y, omega.z];
    Vector3::from(body_torque_lanes(
        c::<T>(body.rotor_inertia),
        options,
        &omega,
        drive,
    ))
}

/// [`body_torque`] of one state (`f64`) or of one state per vector lane, `rotor_inertia` being
/// `Jr`: `M` from the drive, then `M_g = -Jr Omega_r (omega_y, -omega_x, 0)` (as
/// `omega x e3 = (omega_y, -omega_x, 0)`) and `M_a = -Jr Omega_r_dot e3` added component by
/// component.
#[inline(always)]
pub(crate) fn body_torque_lanes<L: Lane>(
    rotor_inertia: L,
    options: &ModelOptions,
    omega: &[L; 3],
    drive: &Drive<L>,
) -> [L; 3] {
    let mut m = drive.torque;
    if options.gyroscopic {
        let jr_spin = rotor_inertia * drive.spin;
        m[0] = (-jr_spin).mul_add(omega[1], m[0]);
        m[1] = jr_spin.mul_add(omega[0], m[1]);
    }
    if options.rotor_acceleration {
        m[2] = (-rotor_inertia).mul_add(drive.spin_rate, m[2]);
    }
    m
}

/// World-frame translational acceleration `p_ddot = (T/m) R e3 - g e3` (paper eqs. 5 and 7).
#[inline(always)]
pub fn world_acceleration(body: &RigidBody, r: &Matrix3<f64>, drive: &Drive) -> Vector3<f64> {
    world_acceleration_t(body, r, drive)
}

/// [`world_acceleration`] over any [`Real`] scalar.
#[inline(always)]
pub(crate) fn world_acceleration_t<T: Real>(
    body: &RigidBody,
    r: &Matrix3<T>,
    drive: &Drive<T>,
) -> Vector3<T> {
    let mut a: Vector3<T> = r.column(2) * (drive.thrust / c::<T>(body.mass));
    a.z -= c::<T>(body.gravity);
    a
}

#[cfg(test)]
mod tests {
    use super::ModelKind;

    #[test]
    fn names_and_long_names_parse() {
        for m in ModelKind::EVERY {
            assert_eq!(m.name().parse::<ModelKind>().unwrap(), m);
            assert_eq!(m.long_name().parse::<ModelKind>().unwrap(), m);
            let snake = m.long_name().replace('-', "_").to_uppercase();
            assert_eq!(snake.parse::<ModelKind>().unwrap(), m);
        }
        assert!("lagrange".parse::<ModelKind>().is_err());
    }
}
