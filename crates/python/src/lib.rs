//! `fastrotor._core`: the thin pyo3 + numpy layer over `fastrotor-dynamics`. It converts,
//! validates and registers; the physics lives in the core crate, the public API in
//! `python/fastrotor`. One file per exposed concept; errors are mapped in `errors.rs`.

mod control;
mod errors;
mod kinematics;
mod simulator;
mod vehicle;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<simulator::PySimulator>()?;
    m.add_function(wrap_pyfunction!(vehicle::validate_vehicle, m)?)?;
    m.add_function(wrap_pyfunction!(vehicle::allocation_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(vehicle::preset, m)?)?;
    m.add_function(wrap_pyfunction!(vehicle::layout, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::rotation_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::w_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::w_partials, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::singularity_distance, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics::coriolis, m)?)?;
    m.add_class::<control::PyClosedLoop>()?;
    m.add_class::<control::PySession>()?;
    m.add_function(wrap_pyfunction!(control::allocate, m)?)?;
    m.add_function(wrap_pyfunction!(control::attitude_torque, m)?)?;
    m.add_function(wrap_pyfunction!(control::reference_sample, m)?)?;
    m.add_function(wrap_pyfunction!(control::desired_attitude, m)?)?;
    m.add_function(wrap_pyfunction!(control::reference_state, m)?)?;
    m.add_function(wrap_pyfunction!(control::search_margin, m)?)?;
    Ok(())
}
