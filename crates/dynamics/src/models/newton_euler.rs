//! Newton-Euler (N-E), paper eqs. 2-3, integrated in its native coordinates
//! `x = [p, eta, v_body, omega_body]`:
//!
//! ```text
//! p_dot     = R(eta) v
//! eta_dot   = W(eta)^-1 omega                          (eq. 10)
//! v_dot     = (T/m) e3 - omega x v - g R^T e3          (eq. 3)
//! omega_dot = J^-1 (M + M_g - omega x J omega)         (eq. 2)
//! ```
//!
//! With drag on (DESIGN.md section 7, [`crate::effects`]) the body forces `F_b` and the world
//! force `F_w` join the thrust, `v_dot += (F_b + R^T F_w) / m`, and the drag moment joins `M`.

use nalgebra::{Matrix3, Vector3};

use crate::effects::drag_wrench_t;
use crate::lanes::Lane;
use crate::models::{
    body_torque_t, c, join, split, Equations, Model, ModelKind, ModelOptions, Real, State,
};
use crate::sequence::Trig;
use crate::vehicle::{Drive, RigidBody};

/// The Newton-Euler model.
///
/// ```
/// use fastrotor_dynamics::{Model, ModelOptions, NewtonEuler, State, Vehicle};
/// let veh = Vehicle::paper();
/// let ne = NewtonEuler::new(veh.body().unwrap(), ModelOptions::default());
/// let u = veh.hover_speed();
/// let drive = veh.mixer().unwrap().drive(|_| u);
/// // A level vehicle at hover speed does not accelerate.
/// let xdot = ne.derivative(&State::zeros(), &drive);
/// assert!(xdot.amax() < 1e-12);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonEuler {
    /// Rigid-body parameters.
    pub body: RigidBody,
    /// Modelling options.
    pub options: ModelOptions,
}

impl NewtonEuler {
    /// The model for `body` with `options`.
    pub fn new(body: RigidBody, options: ModelOptions) -> Self {
        Self { body, options }
    }

    /// `v_dot = (T/m) e3 - omega x v - g R^T e3` (eq. 3) and
    /// `omega_dot = J^-1 (M_tot - omega x J omega)` (eq. 2) at attitude `r`, with the drag
    /// forces and moment of docs/design.md section 7 added where the thrust and `M` enter: the
    /// body-frame accelerations, whatever coordinates hold the attitude (shared with
    /// [`crate::models::NewtonEulerQuat`]). `p_dot = R v` is the world velocity.
    #[inline(always)]
    pub fn body_accelerations(
        &self,
        r: &Matrix3<f64>,
        p_dot: &Vector3<f64>,
        v: &Vector3<f64>,
        omega: &Vector3<f64>,
        drive: &Drive,
    ) -> (Vector3<f64>, Vector3<f64>) {
        self.body_accelerations_t(r, p_dot, v, omega, drive)
    }

    /// [`NewtonEuler::body_accelerations`] over any real scalar.
    #[inline(always)]
    pub(crate) fn body_accelerations_t<T: Real>(
        &self,
        r: &Matrix3<T>,
        p_dot: &Vector3<T>,
        v: &Vector3<T>,
        omega: &Vector3<T>,
        drive: &Drive<T>,
    ) -> (Vector3<T>, Vector3<T>) {
        let b = &self.body;
        let mass = c::<T>(b.mass);
        // R^T e3 is the third row of R.
        let r_t_e3 = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        let mut v_dot = -omega.cross(v) - r_t_e3 * c::<T>(b.gravity);
        v_dot.z += drive.thrust / mass;
        let mut m = body_torque_t(b, &self.options, omega, drive);
        if !b.drag.is_zero() {
            let f = drag_wrench_t(&b.drag, drive, r, p_dot, v, omega);
            v_dot += (f.body_force + r.tr_mul(&f.world_force)) / mass;
            m += f.moment;
        }
        let (inertia, inertia_inv) = (b.inertia.map(c::<T>), b.inertia_inv.map(c::<T>));
        let omega_dot = inertia_inv * (m - omega.cross(&(inertia * omega)));
        (v_dot, omega_dot)
    }

    #[inline(always)]
    pub(crate) fn w_inv<T: Real>(w: &Matrix3<T>) -> Matrix3<T> {
        w.try_inverse()
            .unwrap_or_else(|| Matrix3::repeat(<T as Lane>::splat(f64::NAN)))
    }
}

impl Model for NewtonEuler {
    const KIND: ModelKind = ModelKind::NewtonEuler;

    fn options(&self) -> &ModelOptions {
        &self.options
    }

    fn body(&self) -> &RigidBody {
        &self.body
    }

    /// `v = R^T p_dot`, `omega = W eta_dot` (eqs. 6, 9).
    fn native_from_q(&self, q: &State) -> State {
        self.native_from_q_t(q)
    }

    /// `p_dot = R v`, `eta_dot = W^-1 omega` (eq. 10).
    fn q_from_native(&self, x: &State) -> State {
        self.q_from_native_t(x)
    }

    #[inline]
    fn derivative(&self, x: &State, drive: &Drive) -> State {
        self.derivative_t(x, drive)
    }

    /// By the chain rule: `p_ddot = R (v_dot + omega x v)`,
    /// `eta_ddot = W^-1 (omega_dot - W_dot eta_dot)`.
    fn q_derivative(&self, q: &State, drive: &Drive) -> State {
        self.q_derivative_t(q, drive)
    }
}

impl Equations for NewtonEuler {
    #[inline(always)]
    fn native_from_q_t<T: Real>(&self, q: &State<T>) -> State<T> {
        let [p, eta, p_dot, eta_dot] = split(q);
        let trig = Trig::of([eta[0], eta[1], eta[2]]);
        let seq = self.options.sequence;
        let v = seq.rotation_trig(&trig).tr_mul(&p_dot);
        let omega = seq.w_matrix_trig(&trig) * eta_dot;
        join(&p, &eta, &v, &omega)
    }

    #[inline(always)]
    fn q_from_native_t<T: Real>(&self, x: &State<T>) -> State<T> {
        let [p, eta, v, omega] = split(x);
        let trig = Trig::of([eta[0], eta[1], eta[2]]);
        let seq = self.options.sequence;
        let p_dot = seq.rotation_trig(&trig) * v;
        let eta_dot = Self::w_inv(&seq.w_matrix_trig(&trig)) * omega;
        join(&p, &eta, &p_dot, &eta_dot)
    }

    #[inline(always)]
    fn derivative_t<T: Real>(&self, x: &State<T>, drive: &Drive<T>) -> State<T> {
        let [_, eta, v, omega] = split(x);
        let seq = self.options.sequence;
        let trig = Trig::of([eta[0], eta[1], eta[2]]);
        let r = seq.rotation_trig(&trig);
        let p_dot = r * v;
        let eta_dot = Self::w_inv(&seq.w_matrix_trig(&trig)) * omega;
        let (v_dot, omega_dot) = self.body_accelerations_t(&r, &p_dot, &v, &omega, drive);
        join(&p_dot, &eta_dot, &v_dot, &omega_dot)
    }

    #[inline(always)]
    fn q_derivative_t<T: Real>(&self, q: &State<T>, drive: &Drive<T>) -> State<T> {
        let x = self.native_from_q_t(q);
        let xd = self.derivative_t(&x, drive);
        let [_, eta, v, omega] = split(&x);
        let [p_dot, eta_dot, v_dot, omega_dot] = split(&xd);
        let seq = self.options.sequence;
        let trig = Trig::of([eta[0], eta[1], eta[2]]);
        let r = seq.rotation_trig(&trig);
        let [d1, d2, _] = seq.w_partials_trig(&trig);
        let w_dot_eta_dot = (d1 * eta_dot) * eta_dot[0] + (d2 * eta_dot) * eta_dot[1];
        let p_ddot = r * (v_dot + omega.cross(&v));
        let eta_ddot = Self::w_inv(&seq.w_matrix_trig(&trig)) * (omega_dot - w_dot_eta_dot);
        join(&p_dot, &eta_dot, &p_ddot, &eta_ddot)
    }
}
