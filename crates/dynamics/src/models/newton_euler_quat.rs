//! Singularity-free Newton-Euler (`"ne-quat"`, docs/design.md section 7): the N-E dynamics of
//! paper eqs. 2-3 with the attitude held as a unit quaternion instead of Euler angles, native
//! state `x = [p (3), quat (4: w, x, y, z), v_body (3), omega_body (3)]`:
//!
//! ```text
//! p_dot     = R(quat) v
//! quat_dot  = 1/2 quat (x) (0, omega)                  (Hamilton product, body rates)
//! v_dot     = (T/m) e3 - omega x v - g R^T e3          (eq. 3, as N-E)
//! omega_dot = J^-1 (M + M_g - omega x J omega)         (eq. 2, as N-E)
//! ```
//!
//! Nothing in it divides by `cos(eta2)` (or `sin(eta2)`): it integrates through the Euler
//! singularity and never reports one.
//!
//! **Renormalized, not integrated on the manifold.** Every stage evaluates `R` of the
//! normalized quaternion (`R(quat / |quat|)`, so the right-hand side is defined off the unit
//! sphere too) and the quaternion is divided by its norm after each full step. The exact
//! solution stays on the unit sphere, so projecting back after a step changes the state by no
//! more than the step's own local error and keeps the order of every scheme of section 4; it
//! costs one square root per step and runs the same Butcher tableaux, unchanged, as the other
//! models (one stepper for all). A Lie-group method (Runge-Kutta-Munthe-Kaas, Crouch-Grossman)
//! would need exponential maps at every stage and scheme-specific coefficients for no gain in
//! accuracy at these orders.
//!
//! **Canonical `q`.** On input, `quat = quat_a(eta3) (x) quat_b(eta2) (x) quat_c(eta1)` (the
//! elementary rotations of `R = R_a(eta3) R_b(eta2) R_c(eta1)`), `v = R^T p_dot`,
//! `omega = W eta_dot`, as N-E; a `q0` exactly at the singularity is fine (only `W`, never its
//! inverse, is needed). On output the angles are the sequence's Euler angles of `R(quat)`
//! *continued along the trajectory*: of the two solutions (and their `2 pi` copies) the one
//! nearest the previous sample's angles (the initial state's for the first step), so `eta2`
//! runs on past `pi/2` (Tait-Bryan) instead of folding back, and no angle jumps by `2 pi`
//! ([`crate::control::euler_angles`]). Within [`SINGULAR_BAND`] rad of the singularity only one
//! combination of `eta1` and `eta3` is defined by `R`: there `eta1` keeps the previous sample's
//! value and `eta3` takes the rest, `R_a(eta3) = R R_c(eta1)^T R_b(eta2)^T`. The rates are
//! `p_dot = R v` and `eta_dot = W(eta)^-1 omega`, which grow like `1 / distance` near the
//! singularity (the Euler-angle rates really do); where `W` is not invertible in floating point
//! (a sample exactly on the singularity) `eta_dot` is the minimum-norm solution of
//! `W eta_dot = omega` (pseudo-inverse). The native state, which the integrator uses, is not
//! affected by any of this.

use nalgebra::{Matrix3, SVector, Vector3, Vector4};

use crate::control::euler_angles;
use crate::lanes::Lane;
use crate::models::{c, join, split, Equations, ModelOptions, NewtonEuler, Real, State};
use crate::scheme::Tableau;
use crate::sequence::Trig;
use crate::vehicle::{Drive, RigidBody};

/// The native state of [`NewtonEulerQuat`]: `[p, quat (w, x, y, z), v_body, omega_body]`
/// (`T = f64` but in [`crate::jacobian`]).
pub type QuatState<T = f64> = SVector<T, 13>;

/// Distance (rad) from the Euler singularity within which the output angles hold `eta1` at the
/// previous sample's value (see the [module docs](self)): the extraction of `eta1` and `eta3`
/// from `R` separately loses about `1e-16 / distance` rad there.
pub const SINGULAR_BAND: f64 = 1e-7;

/// Newton-Euler with a unit-quaternion attitude (see the [module docs](self)).
///
/// ```
/// use fastrotor_dynamics::{ModelOptions, NewtonEulerQuat, State, Vehicle};
/// use std::f64::consts::FRAC_PI_2;
/// let veh = Vehicle::paper();
/// let model = NewtonEulerQuat::new(veh.body().unwrap(), ModelOptions::default());
/// // Exactly at pitch = 90 deg, pitching up at 1 rad/s: a state N-E cannot even take.
/// let mut q = State::zeros();
/// q[4] = FRAC_PI_2;
/// q[10] = 1.0;
/// let x = model.native_from_q(&q);
/// assert!((x.fixed_rows::<4>(3).norm() - 1.0).abs() < 1e-15);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonEulerQuat {
    /// Rigid-body parameters.
    pub body: RigidBody,
    /// Modelling options (the sequence is that of the canonical `q`).
    pub options: ModelOptions,
}

/// The Hamilton product `a (x) b` of quaternions `(w, x, y, z)`.
#[inline(always)]
fn mul<T: Real>(a: &Vector4<T>, b: &Vector4<T>) -> Vector4<T> {
    Vector4::new(
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    )
}

/// The quaternion of the rotation by `t` about coordinate axis `k`.
#[inline(always)]
fn axis_quat<T: Real>(k: usize, t: T) -> Vector4<T> {
    let (s, cos) = Lane::sin_cos(c::<T>(0.5) * t);
    let mut out = Vector4::new(cos, T::zero(), T::zero(), T::zero());
    out[k + 1] = s;
    out
}

/// `R(quat / |quat|)`, body to world, for any non-zero `quat = (w, x, y, z)`.
#[inline(always)]
pub fn rotation(quat: &Vector4<f64>) -> Matrix3<f64> {
    rotation_t(quat)
}

/// [`rotation`] over any real scalar.
#[inline(always)]
pub(crate) fn rotation_t<T: Real>(quat: &Vector4<T>) -> Matrix3<T> {
    let [w, x, y, z] = [quat[0], quat[1], quat[2], quat[3]];
    let one = T::one();
    let s = c::<T>(2.0) / quat.norm_squared();
    Matrix3::new(
        one - s * (y * y + z * z),
        s * (x * y - w * z),
        s * (x * z + w * y),
        s * (x * y + w * z),
        one - s * (x * x + z * z),
        s * (y * z - w * x),
        s * (x * z - w * y),
        s * (y * z + w * x),
        one - s * (x * x + y * y),
    )
}

impl NewtonEulerQuat {
    /// The model for `body` with `options`.
    pub fn new(body: RigidBody, options: ModelOptions) -> Self {
        Self { body, options }
    }

    /// The N-E model with the same parameters: the same dynamics in Euler-angle coordinates.
    fn euler(&self) -> NewtonEuler {
        NewtonEuler::new(self.body, self.options)
    }

    /// The native state of canonical `q`: `quat` of `R(eta)`, `v = R^T p_dot`,
    /// `omega = W eta_dot` (eqs. 6, 9).
    pub fn native_from_q(&self, q: &State) -> QuatState {
        self.native_from_q_t(q)
    }

    /// [`NewtonEulerQuat::native_from_q`] over any real scalar.
    #[inline(always)]
    pub(crate) fn native_from_q_t<T: Real>(&self, q: &State<T>) -> QuatState<T> {
        let [p, eta, v, omega] = split(&self.euler().native_from_q_t(q));
        let [a, b, c] = self.options.sequence.axes();
        let quat = mul(
            &mul(&axis_quat(a, eta[2]), &axis_quat(b, eta[1])),
            &axis_quat(c, eta[0]),
        );
        let mut x = QuatState::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&p);
        x.fixed_rows_mut::<4>(3).copy_from(&quat);
        x.fixed_rows_mut::<3>(7).copy_from(&v);
        x.fixed_rows_mut::<3>(10).copy_from(&omega);
        x
    }

    /// Canonical `q` of the native state `x`, its angles continued from `hint` (the previous
    /// sample's `eta`; see the [module docs](self)).
    pub fn q_from_native(&self, x: &QuatState, hint: &Vector3<f64>) -> State {
        let seq = self.options.sequence;
        let p: Vector3<f64> = x.fixed_rows::<3>(0).into();
        let quat: Vector4<f64> = x.fixed_rows::<4>(3).into();
        let v: Vector3<f64> = x.fixed_rows::<3>(7).into();
        let omega: Vector3<f64> = x.fixed_rows::<3>(10).into();
        let r = rotation(&quat);
        let mut eta = euler_angles(seq, &r, hint);
        if seq.singularity_distance(&eta) <= SINGULAR_BAND {
            // Only a combination of eta1 and eta3 is defined: keep eta1, solve
            // R_a(eta3) = R R_c(eta1)^T R_b(eta2)^T for eta3 (nearest the hint).
            let [a, b, c] = seq.axes();
            eta[0] = hint[0];
            let m = r
                * Matrix3::from(nalgebra::Rotation3::from_axis_angle(&axis(c), -eta[0]))
                * Matrix3::from(nalgebra::Rotation3::from_axis_angle(&axis(b), -eta[1]));
            let (j, k) = ((a + 1) % 3, (a + 2) % 3);
            let e3 = m[(k, j)].atan2(m[(j, j)]);
            eta[2] = e3 + std::f64::consts::TAU * ((hint[2] - e3) / std::f64::consts::TAU).round();
        }
        let trig = Trig::new(&eta);
        let w = seq.w_matrix_trig(&trig);
        let eta_dot = match w.try_inverse() {
            Some(w_inv) => w_inv * omega,
            None => w
                .pseudo_inverse(f64::EPSILON)
                .map(|w_pinv| w_pinv * omega)
                .unwrap_or_else(|_| Vector3::repeat(f64::NAN)),
        };
        join(&p, &eta, &(r * v), &eta_dot)
    }

    /// Time derivative of the native state under `drive` (module docs; `v_dot` and
    /// `omega_dot` are N-E's, the same code).
    #[inline]
    pub fn derivative(&self, x: &QuatState, drive: &Drive) -> QuatState {
        self.derivative_t(x, drive)
    }

    /// [`NewtonEulerQuat::derivative`] over any real scalar.
    #[inline(always)]
    pub(crate) fn derivative_t<T: Real>(&self, x: &QuatState<T>, drive: &Drive<T>) -> QuatState<T> {
        let quat: Vector4<T> = x.fixed_rows::<4>(3).into();
        let v: Vector3<T> = x.fixed_rows::<3>(7).into();
        let omega: Vector3<T> = x.fixed_rows::<3>(10).into();
        let r = rotation_t(&quat);
        let p_dot = r * v;
        let (v_dot, omega_dot) = self
            .euler()
            .body_accelerations_t(&r, &p_dot, &v, &omega, drive);
        let quat_dot =
            mul(&quat, &Vector4::new(T::zero(), omega.x, omega.y, omega.z)) * c::<T>(0.5);
        let mut xd = QuatState::zeros();
        xd.fixed_rows_mut::<3>(0).copy_from(&p_dot);
        xd.fixed_rows_mut::<4>(3).copy_from(&quat_dot);
        xd.fixed_rows_mut::<3>(7).copy_from(&v_dot);
        xd.fixed_rows_mut::<3>(10).copy_from(&omega_dot);
        xd
    }

    /// Time derivative of canonical `q` under `drive`: the same dynamics as N-E, so N-E's
    /// chain rule (NaN in `eta_ddot` exactly at the singularity, where it is undefined).
    pub fn q_derivative(&self, q: &State, drive: &Drive) -> State {
        self.euler().q_derivative_t(q, drive)
    }

    /// One step of `tab` from `(t, x)` under `drive_at(stage time)`, then the quaternion
    /// renormalized (module docs).
    #[inline(always)]
    pub fn step(
        &self,
        tab: &Tableau,
        t: f64,
        h: f64,
        x: &QuatState,
        drive_at: impl FnMut(f64) -> Drive,
    ) -> QuatState {
        self.step_t(tab, t, h, x, drive_at)
    }

    /// [`NewtonEulerQuat::step`] over any real scalar.
    #[inline(always)]
    pub(crate) fn step_t<T: Real>(
        &self,
        tab: &Tableau,
        t: f64,
        h: f64,
        x: &QuatState<T>,
        mut drive_at: impl FnMut(f64) -> Drive<T>,
    ) -> QuatState<T> {
        let mut next = tab.step_t(t, h, x, |ts, xs| self.derivative_t(xs, &drive_at(ts)));
        let norm = next.fixed_rows::<4>(3).norm();
        next.fixed_rows_mut::<4>(3).unscale_mut(norm);
        next
    }

    /// The rigid-body parameters.
    pub fn body(&self) -> &RigidBody {
        &self.body
    }
}

#[inline(always)]
fn axis(k: usize) -> nalgebra::Unit<Vector3<f64>> {
    let mut e = Vector3::zeros();
    e[k] = 1.0;
    nalgebra::Unit::new_unchecked(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::Model;
    use crate::sequence::EulerSequence;
    use crate::vehicle::Vehicle;
    use approx::assert_relative_eq;

    fn model(seq: EulerSequence) -> NewtonEulerQuat {
        let options = ModelOptions {
            sequence: seq,
            ..ModelOptions::default()
        };
        NewtonEulerQuat::new(Vehicle::paper().body().unwrap(), options)
    }

    #[test]
    fn quaternion_rotation_is_the_sequence_rotation() {
        let q = State::from_fn(|i, _| 0.1 * (i as f64 + 1.0) * if i % 2 == 0 { 1.0 } else { -1.0 });
        for seq in EulerSequence::ALL {
            let m = model(seq);
            let x = m.native_from_q(&q);
            let eta: Vector3<f64> = q.fixed_rows::<3>(3).into();
            let quat: Vector4<f64> = x.fixed_rows::<4>(3).into();
            assert_relative_eq!(rotation(&quat), seq.rotation(&eta), epsilon = 1e-14);
            // Round trip at a regular state: the same q.
            let back = m.q_from_native(&x, &eta);
            assert_relative_eq!(back, q, epsilon = 1e-12);
        }
    }

    #[test]
    fn native_derivative_is_ne_in_other_coordinates() {
        // At a regular state: p_dot, v_dot, omega_dot are N-E's; quat_dot is the derivative of
        // quat(eta(t)) along eta_dot = W^-1 omega.
        let veh = Vehicle::paper();
        let drive = veh.mixer().unwrap().drive(|i| 470.0 + 3.0 * i as f64);
        let q = State::from_fn(|i, _| 0.05 * (i as f64 + 1.0).sin());
        for seq in EulerSequence::ALL {
            let m = model(seq);
            let ne = m.euler();
            let xd = m.derivative(&m.native_from_q(&q), &drive);
            let nd = ne.derivative(&ne.native_from_q(&q), &drive);
            assert_relative_eq!(
                xd.fixed_rows::<3>(0).into_owned(),
                nd.fixed_rows::<3>(0).into_owned(),
                epsilon = 1e-13
            );
            assert_relative_eq!(
                xd.fixed_rows::<6>(7).into_owned(),
                nd.fixed_rows::<6>(6).into_owned(),
                epsilon = 1e-12
            );
            let h = 1e-6;
            let eta_dot = ne
                .q_from_native(&ne.native_from_q(&q))
                .fixed_rows::<3>(9)
                .into_owned();
            let mut qp = q;
            let mut qm = q;
            for i in 0..3 {
                qp[3 + i] += h * eta_dot[i];
                qm[3 + i] -= h * eta_dot[i];
            }
            let fd = (m.native_from_q(&qp).fixed_rows::<4>(3)
                - m.native_from_q(&qm).fixed_rows::<4>(3))
                / (2.0 * h);
            assert_relative_eq!(xd.fixed_rows::<4>(3).into_owned(), fd, epsilon = 1e-8);
        }
    }

    #[test]
    fn at_the_singularity_eta1_is_held_and_r_is_kept() {
        for seq in EulerSequence::ALL {
            let m = model(seq);
            let singular = if seq.is_proper() {
                0.0
            } else {
                std::f64::consts::FRAC_PI_2
            };
            let mut q = State::zeros();
            q[3] = 0.3;
            q[4] = singular;
            q[5] = -0.7;
            q[9] = 0.2;
            q[10] = 1.0;
            let x = m.native_from_q(&q);
            let hint = Vector3::new(0.25, singular, -0.6);
            let back = m.q_from_native(&x, &hint);
            assert_eq!(back[3], 0.25, "{seq}: eta1 held at the hint");
            let eta: Vector3<f64> = back.fixed_rows::<3>(3).into();
            assert_relative_eq!(
                seq.rotation(&eta),
                rotation(&x.fixed_rows::<4>(3).into()),
                epsilon = 1e-12
            );
            assert!(back.iter().all(|v| v.is_finite()), "{seq}: {back}");
        }
    }
}
