//! The literature Euler-Lagrange model (E-L), paper eqs. 4-5 and 11 — the model the paper
//! corrects. Native coordinates are `q = [p, eta, p_dot, eta_dot]`:
//!
//! ```text
//! p_ddot   = (T/m) R e3 - g e3                          (eq. 5)
//! eta_ddot = J_R^-1 (M + M_g - C eta_dot)               (eq. 4)
//! ```
//!
//! It takes the body torque `M` as if it were the generalized force conjugate to `eta`
//! (eq. 16), which holds only where `W = I`; it is therefore not equivalent to Newton-Euler.

use crate::models::{lagrange, Equations, Model, ModelKind, ModelOptions, Real, State};
use crate::vehicle::{Drive, RigidBody};

/// The literature Euler-Lagrange model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EulerLagrange {
    /// Rigid-body parameters.
    pub body: RigidBody,
    /// Modelling options.
    pub options: ModelOptions,
}

impl EulerLagrange {
    /// The model for `body` with `options`.
    pub fn new(body: RigidBody, options: ModelOptions) -> Self {
        Self { body, options }
    }
}

impl Model for EulerLagrange {
    const KIND: ModelKind = ModelKind::EulerLagrange;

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

impl Equations for EulerLagrange {
    fn native_from_q_t<T: Real>(&self, q: &State<T>) -> State<T> {
        *q
    }

    fn q_from_native_t<T: Real>(&self, x: &State<T>) -> State<T> {
        *x
    }

    /// Generalized torque `tau = M + M_g` (eq. 16).
    #[inline(always)]
    fn derivative_t<T: Real>(&self, x: &State<T>, drive: &Drive<T>) -> State<T> {
        lagrange::derivative_t(&self.body, &self.options, x, drive, |_w, m| *m)
    }

    #[inline(always)]
    fn q_derivative_t<T: Real>(&self, q: &State<T>, drive: &Drive<T>) -> State<T> {
        self.derivative_t(q, drive)
    }
}
