//! The integration tests of the public API, one module per subject, in one test binary.
//!
//! One binary rather than one per file: each binary instantiates the crate's generic model and
//! scheme code again and links on its own, and that dominated CI's Rust test build. The thread-pool
//! test stays a binary of its own (`thread_pools.rs`), since it counts the process's threads and
//! the other tests run beside it in threads of their own. Cargo.toml lists both (`autotests = false`).

mod common;

mod control;
mod deferred_speeds;
mod effects;
mod equivalence;
mod gyroscopic_sum;
mod jacobian;
mod ne_quat;
mod proptest_api;
mod simd_kernels;
mod stepper;
mod zero_steps;
