//! The names the compiled module accepts, exported from the core crate's own tables so that
//! Python lists none of its own: `MODELS` (the paper's three), `ALL_MODELS` (with `ne-quat`;
//! `MODEL_ALIASES` covers all), `SCHEMES` (with
//! `SCHEME_ALIASES` and `ORDERS`), `SEQUENCES`, `KERNELS`, `LAYOUTS`, `PRESETS`,
//! `COMPENSATIONS`, `SCALINGS`, `GYROSCOPIC_SUMS`; and the canonical name of a sequence or a gain scaling, for the
//! Python code that needs one outside a constructor (the MuJoCo plant, the MuJoCo margin).

use fastrotor_dynamics::control::{Compensation, GainScaling};
use fastrotor_dynamics::{
    layout, EulerSequence, GyroscopicSum, Kernel, ModelKind, Scheme, Vehicle,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::errors::CoreError;

fn names<'py, const N: usize>(
    py: Python<'py>,
    names: [&'static str; N],
) -> PyResult<Bound<'py, PyTuple>> {
    PyTuple::new(py, names)
}

/// Adds the name tables to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("MODELS", names(py, ModelKind::ALL.map(ModelKind::name))?)?;
    m.add(
        "ALL_MODELS",
        names(py, ModelKind::EVERY.map(ModelKind::name))?,
    )?;
    let aliases = PyDict::new(py);
    for k in ModelKind::EVERY {
        aliases.set_item(k.long_name(), k.name())?;
    }
    m.add("MODEL_ALIASES", aliases)?;
    m.add("SCHEMES", names(py, Scheme::ALL.map(Scheme::name))?)?;
    let (aliases, orders) = (PyDict::new(py), PyDict::new(py));
    for s in Scheme::ALL {
        aliases.set_item(s.alias(), s.name())?;
        orders.set_item(s.name(), s.order())?;
    }
    m.add("SCHEME_ALIASES", aliases)?;
    m.add("ORDERS", orders)?;
    m.add(
        "SEQUENCES",
        names(py, EulerSequence::ALL.map(EulerSequence::name))?,
    )?;
    m.add("KERNELS", names(py, Kernel::ALL.map(Kernel::name))?)?;
    m.add("LAYOUTS", names(py, layout::NAMES)?)?;
    m.add("PRESETS", names(py, Vehicle::PRESETS)?)?;
    m.add(
        "GYROSCOPIC_SUMS",
        names(py, GyroscopicSum::ALL.map(GyroscopicSum::name))?,
    )?;
    m.add(
        "COMPENSATIONS",
        names(py, Compensation::ALL.map(Compensation::name))?,
    )?;
    m.add(
        "SCALINGS",
        names(py, GainScaling::ALL.map(GainScaling::name))?,
    )?;
    m.add_function(wrap_pyfunction!(sequence_name, m)?)?;
    m.add_function(wrap_pyfunction!(scaling_name, m)?)?;
    Ok(())
}

/// The canonical name of the Euler sequence `name` (e.g. `"ZYX"` or `"321"` -> `"zyx"`);
/// `ValueError` naming `sequence` if there is none.
#[pyfunction]
fn sequence_name(name: &str) -> PyResult<&'static str> {
    Ok(name.parse::<EulerSequence>().map_err(CoreError)?.name())
}

/// The canonical name of the gain scaling `name` (`"attitude"` or `"ki"`); `ValueError` naming
/// `scaling` if there is none.
#[pyfunction]
fn scaling_name(name: &str) -> PyResult<&'static str> {
    Ok(name.parse::<GainScaling>().map_err(CoreError)?.name())
}
