//! What the two Euler-Lagrange models share: the rotated inertia `J_R = W^T J W` and the
//! Coriolis/centrifugal term `C(eta, eta_dot) eta_dot` of the Lagrangian
//! `L = 1/2 omega^T J omega`, `omega = W(eta) eta_dot` (paper eqs. 11-13, docs/design.md section 3):
//!
//! ```text
//! C eta_dot            = J_R_dot eta_dot - 1/2 grad_eta(eta_dot^T J_R eta_dot)
//! J_R_dot eta_dot      = W_dot^T J omega + W^T J W_dot eta_dot,   W_dot = sum_k dW/d eta_k eta_dot_k
//! 1/2 grad_eta(...)_k  = (dW/d eta_k eta_dot)^T J omega
//! ```

use nalgebra::{Matrix3, Vector3};

use crate::effects::drag_wrench_t;
use crate::lanes::Lane;
use crate::models::{
    body_torque_t, c, join, split, world_acceleration_t, ModelOptions, Real, State,
};
use crate::sequence::{EulerSequence, Trig};
use crate::vehicle::{Drive, RigidBody};

/// The Lagrangian quantities at `(eta, eta_dot)` (`T = f64` but in [`crate::jacobian`]).
#[derive(Clone, Copy, Debug)]
pub struct LagrangeTerms<T: nalgebra::Scalar = f64> {
    /// `R(eta)`, body to world.
    pub rotation: Matrix3<T>,
    /// `W(eta)`.
    pub w_mat: Matrix3<T>,
    /// `omega = W eta_dot`, body rates.
    pub omega: Vector3<T>,
    /// `J_R = W^T J W`.
    pub j_r: Matrix3<T>,
    /// `C(eta, eta_dot) eta_dot`.
    pub c_eta_dot: Vector3<T>,
    /// `W_dot eta_dot`.
    pub w_dot_eta_dot: Vector3<T>,
}

impl LagrangeTerms {
    /// Evaluates every term at `(eta, eta_dot)` for inertia `j`.
    #[inline]
    pub fn new(
        seq: EulerSequence,
        j: &Matrix3<f64>,
        eta: &Vector3<f64>,
        eta_dot: &Vector3<f64>,
    ) -> Self {
        Self::of(seq, j, eta, eta_dot)
    }

    /// Solves `J_R x = rhs` (Cholesky; NaN where `J_R` is singular).
    #[inline]
    pub fn solve(&self, rhs: &Vector3<f64>) -> Vector3<f64> {
        self.solve_t(rhs)
    }
}

// The bounds sit on the (crate-private) methods: `Real` is private to the crate.
impl<T: nalgebra::Scalar> LagrangeTerms<T> {
    /// [`LagrangeTerms::new`] over any real scalar.
    #[inline(always)]
    pub(crate) fn of(
        seq: EulerSequence,
        j: &Matrix3<f64>,
        eta: &Vector3<T>,
        eta_dot: &Vector3<T>,
    ) -> Self
    where
        T: Real,
    {
        let j = j.map(c::<T>);
        let trig = Trig::of([eta[0], eta[1], eta[2]]);
        let rotation = seq.rotation_trig(&trig);
        let w_mat = seq.w_matrix_trig(&trig);
        // dW/d eta3 = 0: W depends on eta1 and eta2 only.
        let [d1, d2, _] = seq.w_partials_trig(&trig);
        let omega = w_mat * eta_dot;
        let h = j * omega;
        let a1 = d1 * eta_dot;
        let a2 = d2 * eta_dot;
        let w_dot_eta_dot = a1 * eta_dot[0] + a2 * eta_dot[1];
        let w_dot_t_h = d1.tr_mul(&h) * eta_dot[0] + d2.tr_mul(&h) * eta_dot[1];
        let half_grad = Vector3::new(a1.dot(&h), a2.dot(&h), T::zero());
        let jw = j * w_mat;
        let c_eta_dot = w_dot_t_h + jw.tr_mul(&w_dot_eta_dot) - half_grad;
        let j_r = w_mat.tr_mul(&jw);
        Self {
            rotation,
            w_mat,
            omega,
            j_r,
            c_eta_dot,
            w_dot_eta_dot,
        }
    }

    /// [`LagrangeTerms::solve`] over any real scalar.
    #[inline(always)]
    pub(crate) fn solve_t(&self, rhs: &Vector3<T>) -> Vector3<T>
    where
        T: Real,
    {
        match self.j_r.cholesky() {
            Some(ch) => ch.solve(rhs),
            None => Vector3::repeat(<T as Lane>::splat(f64::NAN)),
        }
    }
}

/// `C(eta, eta_dot) eta_dot` on its own, for tests and controllers.
///
/// ```
/// use fastrotor_dynamics::{models::lagrange::coriolis, EulerSequence};
/// use nalgebra::{Matrix3, Vector3};
/// // At rest there is no Coriolis term.
/// let c = coriolis(EulerSequence::Zyx, &Matrix3::identity(), &Vector3::new(0.1, 0.2, 0.3), &Vector3::zeros());
/// assert_eq!(c, Vector3::zeros());
/// ```
pub fn coriolis(
    seq: EulerSequence,
    j: &Matrix3<f64>,
    eta: &Vector3<f64>,
    eta_dot: &Vector3<f64>,
) -> Vector3<f64> {
    LagrangeTerms::new(seq, j, eta, eta_dot).c_eta_dot
}

/// The right-hand side shared by both Euler-Lagrange models, in `q`:
/// `p_ddot = (T/m) R e3 - g e3`, `eta_ddot = J_R^-1 (tau - C eta_dot)`, where the model supplies
/// the generalized torque `tau = generalized(W, M_total)`.
#[inline(always)]
pub fn derivative(
    body: &RigidBody,
    options: &ModelOptions,
    q: &State,
    drive: &Drive,
    generalized: impl Fn(&Matrix3<f64>, &Vector3<f64>) -> Vector3<f64>,
) -> State {
    derivative_t(body, options, q, drive, generalized)
}

/// [`derivative`] over any real scalar.
#[inline(always)]
pub(crate) fn derivative_t<T: Real>(
    body: &RigidBody,
    options: &ModelOptions,
    q: &State<T>,
    drive: &Drive<T>,
    generalized: impl Fn(&Matrix3<T>, &Vector3<T>) -> Vector3<T>,
) -> State<T> {
    let [_, eta, p_dot, eta_dot] = split(q);
    let t = LagrangeTerms::of(options.sequence, &body.inertia, &eta, &eta_dot);
    let mut m = body_torque_t(body, options, &t.omega, drive);
    let mut p_ddot = world_acceleration_t(body, &t.rotation, drive);
    if !body.drag.is_zero() {
        // DESIGN.md section 7: R (body forces) + world force join T R e3; the moment joins M.
        let v = t.rotation.tr_mul(&p_dot);
        let f = drag_wrench_t(&body.drag, drive, &t.rotation, &p_dot, &v, &t.omega);
        p_ddot += (t.rotation * f.body_force + f.world_force) / c::<T>(body.mass);
        m += f.moment;
    }
    let tau = generalized(&t.w_mat, &m);
    let eta_ddot = t.solve_t(&(tau - t.c_eta_dot));
    join(&p_dot, &eta_dot, &p_ddot, &eta_ddot)
}
