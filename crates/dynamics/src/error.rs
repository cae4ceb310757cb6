//! The crate's error type.

/// Everything that can go wrong in this crate.
///
/// Input problems are reported before any work starts ([`Error::InvalidParameter`],
/// [`Error::Shape`]); problems found while integrating name the trajectory (its index in the
/// batch, 0 for a single rollout), the step (the index of the first bad sample) and its time.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter has a value outside its domain.
    #[error("invalid {name}: expected {expected}, got {got}")]
    InvalidParameter {
        /// The parameter, as the public API names it (`mass`, `rotors[2].position`, ...).
        name: String,
        /// What was expected, in words.
        expected: String,
        /// What was received.
        got: String,
    },
    /// An array has the wrong length or shape.
    #[error("invalid shape of {name}: expected {expected}, got {got}")]
    Shape {
        /// The argument, as the public API names it.
        name: String,
        /// The expected shape.
        expected: String,
        /// The received shape.
        got: String,
    },
    /// The state became non-finite (NaN or infinite).
    #[error("trajectory {trajectory}: non-finite state at step {step} (t = {time} s)")]
    NonFinite {
        /// Index of the trajectory in its batch.
        trajectory: usize,
        /// Index of the first non-finite sample.
        step: usize,
        /// Time of that sample, s.
        time: f64,
    },
    /// The middle Euler angle reached (or crossed) its singular value, where `W(eta)` is not
    /// invertible.
    #[error(
        "trajectory {trajectory}: Euler-angle singularity at step {step} (t = {time} s): \
         middle angle eta2 = {angle} rad is {distance:.3e} rad from its singular value"
    )]
    Singularity {
        /// Index of the trajectory in its batch.
        trajectory: usize,
        /// Index of the first singular sample.
        step: usize,
        /// Time of that sample, s.
        time: f64,
        /// The middle angle `eta2`, rad.
        angle: f64,
        /// Its distance from the nearest singular value, rad (0 when it was crossed).
        distance: f64,
    },
}

impl Error {
    /// Shorthand for [`Error::InvalidParameter`].
    pub fn invalid(
        name: impl Into<String>,
        expected: impl Into<String>,
        got: impl ToString,
    ) -> Self {
        Self::InvalidParameter {
            name: name.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }

    /// Shorthand for [`Error::Shape`].
    pub fn shape(name: impl Into<String>, expected: impl Into<String>, got: impl ToString) -> Self {
        Self::Shape {
            name: name.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
