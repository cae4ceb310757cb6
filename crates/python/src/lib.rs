//! `fastrotor._core`: the thin pyo3 + numpy layer over `fastrotor-dynamics`. It converts,
//! validates and registers; the physics lives in the core crate, the public API in
//! `python/fastrotor`.
//!
//! Python objects cross the boundary as they are: Rust reads their attributes into typed
//! structs (`#[derive(FromPyObject)]`: vehicles, rotors, vehicle batches, gains, criteria,
//! references); settings are pyo3 classes mirroring the core's config structs (`SimConfig`,
//! `ClosedLoopConfig`, `ControllerConfig`, `MarginSearch`), and so are the results (`Outcome`,
//! `Summary`, `Records`, `MarginResult`). The names the module accepts are exported from the
//! core's tables (`names.rs`). One file per exposed concept; errors are mapped in `errors.rs`.
//!
//! | file | what |
//! |---|---|
//! | `names.rs` | `MODELS`, `SCHEMES`, `ORDERS`, `SEQUENCES`, `KERNELS`, `LAYOUTS`, `PRESETS`, ... |
//! | `vehicle.rs` | vehicles and vehicle batches in, presets out, layouts, allocation matrix, hover speed |
//! | `simulator.rs` | `SimConfig`, `Simulator` (rollouts, derivatives) |
//! | `stepper.rs` | `Stepper` (the stateful batched stepper, behind a mutex) |
//! | `envs.rs` | `EnvKernel` (the RL environments' action mapping, observation, reward and flags) |
//! | `jacobian.rs` | exact Jacobians (`linearize`: continuous dynamics or one step), trim (`trim`) |
//! | `cost.rs` | `rollout_cost`: a batch rollout that returns a quadratic cost per trajectory |
//! | `kinematics.rs` | `R`, `W`, `dW/deta`, singularity distance, Coriolis term, Euler angles of a rotation |
//! | `reference.rs` | references in, their samples out |
//! | `controller.rs` | gains, `ControllerConfig`, allocation, torque inversions, desired attitude |
//! | `control.rs` | `ClosedLoopConfig`, `ClosedLoop`, `Outcome`, `Summary`, `Records` |
//! | `session.rs` | `ControlSession` (the controller of a plant stepped from Python) |
//! | `margin.rs` | `MarginSearch`, `MarginResult`, the search over a Python callable |
//! | `convert.rs` | numpy arrays to core values |
//! | `errors.rs` | core errors to Python exceptions |
//! | `interrupt.rs` | Ctrl-C during long calls (a cancellation token and a signal-polling wait) |

mod control;
mod controller;
mod convert;
mod cost;
mod envs;
mod errors;
mod interrupt;
mod jacobian;
mod kinematics;
mod margin;
mod names;
mod reference;
mod session;
mod simulator;
mod stepper;
mod vehicle;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    names::register(m)?;
    m.add_class::<vehicle::PyVehicleParams>()?;
    m.add_function(wrap_pyfunction!(vehicle::preset, m)?)?;
    m.add_function(wrap_pyfunction!(vehicle::validate_vehicle, m)?)?;
    m.add_function(wrap_pyfunction!(vehicle::hover_speed, m)?)?;
    m.add_function(wrap_pyfunction!(vehicle::allocation_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(vehicle::layout, m)?)?;
    m.add_class::<simulator::PySimConfig>()?;
    m.add_class::<simulator::PySimulator>()?;
    m.add_class::<stepper::PyStepper>()?;
    m.add_class::<envs::PyEnvKernel>()?;
    m.add_function(wrap_pyfunction!(jacobian::linearize, m)?)?;
    m.add_function(wrap_pyfunction!(jacobian::trim, m)?)?;
    m.add_function(wrap_pyfunction!(cost::rollout_cost, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::rotation_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::w_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::w_partials, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::singularity_distance, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::coriolis, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::euler_from_rotation, m)?)?;
    m.add_function(wrap_pyfunction!(reference::validate_reference, m)?)?;
    m.add_function(wrap_pyfunction!(reference::reference_sample, m)?)?;
    m.add_class::<controller::PyControllerConfig>()?;
    m.add_function(wrap_pyfunction!(controller::allocate, m)?)?;
    m.add_function(wrap_pyfunction!(controller::attitude_torque, m)?)?;
    m.add_function(wrap_pyfunction!(controller::desired_attitude, m)?)?;
    m.add_function(wrap_pyfunction!(controller::reference_state, m)?)?;
    m.add_class::<control::PyClosedLoopConfig>()?;
    m.add_class::<control::PyClosedLoop>()?;
    m.add_class::<control::PySummary>()?;
    m.add_class::<control::PyRecords>()?;
    m.add_class::<control::PyOutcome>()?;
    m.add_class::<session::PySession>()?;
    m.add_class::<margin::PyMarginSearch>()?;
    m.add_class::<margin::PyMarginResult>()?;
    m.add_function(wrap_pyfunction!(margin::search_margin, m)?)?;
    Ok(())
}
