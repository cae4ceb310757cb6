//! The revised Euler-Lagrange model (r-E-L), the paper's correction (eqs. 15 and 31). Native
//! coordinates are `q = [p, eta, p_dot, eta_dot]`:
//!
//! ```text
//! p_ddot   = (T/m) R e3 - g e3                          (eq. 5)
//! eta_ddot = J_R^-1 (W^T (M + M_g) - C eta_dot)         (eq. 31: W^T M = J_R eta_ddot + C eta_dot)
//! ```
//!
//! The generalized force conjugate to `eta` is `W^T M` (eq. 15), which makes the model
//! mathematically identical to Newton-Euler (the paper's proof, eqs. 27-30).

use crate::models::{lagrange, Equations, Model, ModelKind, ModelOptions, Real, State};
use crate::vehicle::{Drive, RigidBody};

/// The revised Euler-Lagrange model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RevisedEulerLagrange {
    /// Rigid-body parameters.
    pub body: RigidBody,
    /// Modelling options.
    pub options: ModelOptions,
}

impl RevisedEulerLagrange {
    /// The model for `body` with `options`.
    pub fn new(body: RigidBody, options: ModelOptions) -> Self {
        Self { body, options }
    }
}

impl Model for RevisedEulerLagrange {
    const KIND: ModelKind = ModelKind::RevisedEulerLagrange;

    fn options(&self) -> &ModelOptions {
        &self.options
    }

    fn body(&self) -> &RigidBody {
        &self.body
    }

    fn native_from_q(&self, q: &State) -> State {
        self.native_from_q_t(q)
    }

    fn q_from_native(&self, x: &State) -> State {
        self.q_from_native_t(x)
    }

    #[inline]
    fn derivative(&self, x: &State, drive: &Drive) -> State {
        self.derivative_t(x, drive)
    }

    fn q_derivative(&self, q: &State, drive: &Drive) -> State {
        self.q_derivative_t(q, drive)
    }
}

impl Equations for RevisedEulerLagrange {
    fn native_from_q_t<T: Real>(&self, q: &State<T>) -> State<T> {
        *q
    }

    fn q_from_native_t<T: Real>(&self, x: &State<T>) -> State<T> {
        *x
    }

    /// Generalized torque `tau = W^T (M + M_g)` (eq. 15).
    #[inline(always)]
    fn derivative_t<T: Real>(&self, x: &State<T>, drive: &Drive<T>) -> State<T> {
        lagrange::derivative_t(&self.body, &self.options, x, drive, |w, m| w.tr_mul(m))
    }

    #[inline(always)]
    fn q_derivative_t<T: Real>(&self, q: &State<T>, drive: &Drive<T>) -> State<T> {
        self.derivative_t(q, drive)
    }
}
