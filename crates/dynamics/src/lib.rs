//! # fastrotor-dynamics
//!
//! Multirotor rigid-body dynamics in three formulations — Newton-Euler (N-E), the literature
//! Euler-Lagrange model (E-L) and the revised Euler-Lagrange model (r-E-L) of Martini et al.,
//! "Correction to the Euler Lagrange Multirotor Model with Euler Angles Generalized
//! Coordinates" (J. Intell. Robot. Syst. 110, 2024; arXiv 2310.09306) — for any of the twelve
//! Euler sequences and any rotor layout, with fixed-step Runge-Kutta schemes `ode1`..`ode5` and
//! batched rollouts.
//!
//! ```
//! use fastrotor_dynamics::{ModelKind, Scheme, SimConfig, Simulator, Sinusoid, State, Vehicle};
//!
//! // The paper's scenario (docs/design.md section 5), 10 s at 10 ms under ode3.
//! let cfg = |model| SimConfig { model, scheme: Scheme::Ode3, dt: 0.01, ..SimConfig::default() };
//! let run = |model| {
//!     let sim = Simulator::new(Vehicle::paper(), cfg(model)).unwrap();
//!     sim.rollout(&State::zeros(), &Sinusoid::paper(), 1000).unwrap()
//! };
//! let (ne, el, rel) = (run(ModelKind::NewtonEuler), run(ModelKind::EulerLagrange), run(ModelKind::RevisedEulerLagrange));
//! let err = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
//! // r-E-L equals N-E up to the integration error; the literature E-L does not.
//! assert!(err(&rel, &ne) < 1e-6);
//! assert!(err(&el, &ne) > 1e3 * err(&rel, &ne));
//! ```
//!
//! Conventions (frames, angles, rotors, the exact equations) are those of the project's
//! docs/design.md: world z up, body x forward / y left / z up, `R(eta) = R_a(eta3) R_b(eta2) R_c(eta1)`
//! for the sequence `abc`, `omega = W(eta) eta_dot`, canonical state
//! `q = [p, eta, p_dot, eta_dot]`. See [`sequence`], [`vehicle`], [`models`], [`scheme`],
//! [`rollout`].

#![warn(missing_docs)]

pub mod cancel;
pub mod control;
pub mod effects;
pub mod envs;
pub mod error;
pub mod input;
pub mod jacobian;
mod lanes;
pub mod models;
pub mod rollout;
pub mod scheme;
pub mod sequence;
pub mod stepper;
pub mod trim;
pub mod vehicle;

pub use nalgebra;

pub use cancel::Cancel;
pub use effects::{Drag, DragWrench, Motor, Wind};
pub use error::{Error, Result};
pub use input::{HeldBatch, HeldSpeeds, InputBatch, RotorInput, Shared, Sinusoid};
pub use models::{
    EulerLagrange, Model, ModelKind, ModelOptions, NewtonEuler, NewtonEulerQuat, QuatState,
    RevisedEulerLagrange, State,
};
pub use rollout::{BatchExtras, Extras, Kernel, Record, SimConfig, Simulator};
pub use scheme::{Scheme, Tableau};
pub use sequence::EulerSequence;
pub use stepper::Stepper;
pub use vehicle::{layout, Drive, GyroscopicSum, Mixer, RigidBody, Rotor, Vehicle};

// The unit tests share the integration tests' helpers, which name the crate by its name.
#[cfg(test)]
extern crate self as fastrotor_dynamics;
#[cfg(test)]
#[path = "../tests/common/mod.rs"]
mod test_common;

#[cfg(test)]
mod send_sync {
    fn assert_send_sync<T: Send + Sync>() {}
    #[test]
    fn public_types_are_send_and_sync() {
        assert_send_sync::<super::Simulator>();
        assert_send_sync::<super::Vehicle>();
        assert_send_sync::<super::Error>();
        assert_send_sync::<super::Sinusoid>();
    }
}
