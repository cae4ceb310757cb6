//! `fastrotor._core.linearize`: the exact Jacobians of the core's `jacobian.rs` (continuous
//! dynamics or one step of the scheme), batched, GIL released. `fastrotor.Simulator.jacobian`
//! and `.step_jacobian` are the public faces.

use fastrotor_dynamics::jacobian::{jacobians, state_dim, Map};
use fastrotor_dynamics::Error;
use numpy::{IntoPyArray, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::convert::rows;
use crate::errors::{CoreError, CoreResult};
use crate::simulator::PySimulator;

/// `(value (M, nz), A (M, nz, nz), B (M, nz, n))` of `map` (`"continuous"` or `"step"`) at
/// `q` (M, 12), command `u` (M, n), `rotor_speeds` (M, n) (first-order motor only) and `wind`
/// (M, 3) or (1, 3); `nz` is 12, or `12 + n` with a first-order motor.
#[pyfunction]
#[pyo3(signature = (sim, map, q, u, rotor_speeds=None, wind=None))]
#[allow(clippy::type_complexity)]
pub fn linearize<'py>(
    py: Python<'py>,
    sim: PyRef<'py, PySimulator>,
    map: &str,
    q: PyReadonlyArray2<'py, f64>,
    u: PyReadonlyArray2<'py, f64>,
    rotor_speeds: Option<PyReadonlyArray2<'py, f64>>,
    wind: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray3<f64>>,
)> {
    let core = sim.core();
    let map = match map {
        "continuous" => Map::Continuous,
        "step" => Map::Step,
        other => {
            return Err(CoreError(Error::invalid(
                "map",
                "'continuous' or 'step'",
                format!("{other:?}"),
            ))
            .into())
        }
    };
    let n = core.mixer().n_rotors();
    let nz = state_dim(core);
    let q = rows(&q, "q", 12)?;
    let batch = q.len() / 12;
    let u = rows(&u, "u", n)?;
    let speeds = match &rotor_speeds {
        Some(a) => Some(rows(a, "rotor_speeds", n)?),
        None => None,
    };
    let wind = match &wind {
        Some(a) => Some(rows(a, "wind", 3)?),
        None => None,
    };
    let (mut value, mut a, mut b) = (
        vec![0.0; batch * nz],
        vec![0.0; batch * nz * nz],
        vec![0.0; batch * nz * n],
    );
    py.detach(|| -> CoreResult<()> {
        Ok(jacobians(
            core, map, q, u, speeds, wind, &mut value, &mut a, &mut b,
        )?)
    })?;
    Ok((
        value.into_pyarray(py).reshape([batch, nz])?,
        a.into_pyarray(py).reshape([batch, nz, nz])?,
        b.into_pyarray(py).reshape([batch, nz, n])?,
    ))
}

/// The trim of `sim`'s model at world `velocity` (m/s) and `yaw_rate` (rad/s) in a constant
/// `wind`: `(q (12,), rotor_speeds (n,), iterations, residual)` (core `trim.rs`).
#[pyfunction]
#[pyo3(signature = (sim, velocity, yaw_rate, wind))]
#[allow(clippy::type_complexity)]
pub fn trim<'py>(
    py: Python<'py>,
    sim: PyRef<'py, PySimulator>,
    velocity: [f64; 3],
    yaw_rate: f64,
    wind: [f64; 3],
) -> PyResult<(
    Bound<'py, numpy::PyArray1<f64>>,
    Bound<'py, numpy::PyArray1<f64>>,
    usize,
    f64,
)> {
    let core = sim.core();
    let t = py.detach(|| -> CoreResult<_> {
        Ok(fastrotor_dynamics::trim::trim(
            core, velocity, yaw_rate, wind,
        )?)
    })?;
    Ok((
        t.q.as_slice().to_vec().into_pyarray(py),
        t.rotor_speeds.into_pyarray(py),
        t.iterations,
        t.residual,
    ))
}
