//! Vehicles cross the boundary as plain numbers and flat arrays (the Python `Vehicle` is a
//! frozen dataclass); this file rebuilds the core `Vehicle` and validates it.

use fastrotor_dynamics::nalgebra::{Matrix3, Vector3};
use fastrotor_dynamics::{Error, Rotor, Vehicle};
use numpy::PyReadonlyArray1;
use pyo3::prelude::*;

use crate::errors::{contiguous, CoreResult};

/// The parts of a vehicle, as the Python side sends them.
#[derive(FromPyObject)]
pub struct VehicleParts<'py> {
    #[pyo3(item)]
    mass: f64,
    #[pyo3(item)]
    inertia: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    positions: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    spins: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    k_thrust: f64,
    #[pyo3(item)]
    k_drag: f64,
    #[pyo3(item)]
    rotor_inertia: f64,
    #[pyo3(item)]
    gravity: f64,
}

impl VehicleParts<'_> {
    /// The validated core vehicle.
    pub fn build(&self) -> CoreResult<Vehicle> {
        let inertia = contiguous(&self.inertia, "inertia")?;
        let positions = contiguous(&self.positions, "positions")?;
        let spins = contiguous(&self.spins, "spins")?;
        if inertia.len() != 9 {
            return Err(
                Error::shape("inertia", "(3, 3)", format!("{} values", inertia.len())).into(),
            );
        }
        if positions.len() != 3 * spins.len() {
            return Err(Error::shape(
                "rotors",
                "one position (3,) per spin",
                format!("{} values for {} spins", positions.len(), spins.len()),
            )
            .into());
        }
        let rotors = spins
            .iter()
            .enumerate()
            .map(|(i, &s)| Rotor::new(Vector3::from_column_slice(&positions[3 * i..3 * i + 3]), s))
            .collect();
        let v = Vehicle {
            mass: self.mass,
            inertia: Matrix3::from_row_slice(inertia),
            rotors,
            k_thrust: self.k_thrust,
            k_drag: self.k_drag,
            rotor_inertia: self.rotor_inertia,
            gravity: self.gravity,
        };
        v.validate()?;
        Ok(v)
    }
}

/// A validated symmetric positive-definite inertia from a flat row-major (9,) array.
pub fn inertia_matrix(a: &PyReadonlyArray1<'_, f64>) -> CoreResult<Matrix3<f64>> {
    let j = contiguous(a, "inertia")?;
    if j.len() != 9 {
        return Err(Error::shape("inertia", "(3, 3)", format!("{} values", j.len())).into());
    }
    let j = Matrix3::from_row_slice(j);
    fastrotor_dynamics::vehicle::validate_inertia(&j)?;
    Ok(j)
}

/// Validates a vehicle (raises `ValueError` naming the first bad field).
#[pyfunction]
pub fn validate_vehicle(parts: VehicleParts<'_>) -> PyResult<()> {
    parts.build()?;
    Ok(())
}

/// The allocation matrix `A` (4, n): `(T, Mx, My, Mz) = A u^2`.
#[pyfunction]
pub fn allocation_matrix<'py>(
    py: Python<'py>,
    parts: VehicleParts<'py>,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let v = parts.build()?;
    let cols = v.mixer().map_err(crate::errors::CoreError)?.matrix();
    let n = cols.len();
    let rows: Vec<Vec<f64>> = (0..4)
        .map(|r| (0..n).map(|i| cols[i][r]).collect())
        .collect();
    Ok(numpy::PyArray2::from_vec2(py, &rows)?)
}

/// The parts of a preset vehicle as a dict (`mass`, `inertia` (9,), `positions` (3n,),
/// `spins` (n,), `k_thrust`, `k_drag`, `rotor_inertia`, `gravity`).
#[pyfunction]
pub fn preset<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let v = Vehicle::preset(name).map_err(crate::errors::CoreError)?;
    let d = pyo3::types::PyDict::new(py);
    d.set_item("mass", v.mass)?;
    d.set_item("inertia", v.inertia.transpose().as_slice().to_vec())?;
    let positions: Vec<f64> = v
        .rotors
        .iter()
        .flat_map(|r| r.position.iter().copied())
        .collect();
    d.set_item("positions", positions)?;
    d.set_item("spins", v.rotors.iter().map(|r| r.spin).collect::<Vec<_>>())?;
    d.set_item("k_thrust", v.k_thrust)?;
    d.set_item("k_drag", v.k_drag)?;
    d.set_item("rotor_inertia", v.rotor_inertia)?;
    d.set_item("gravity", v.gravity)?;
    Ok(d)
}

/// Rotor positions of a layout (`"quad_plus"`, `"quad_x"`, `"hexa_x"`, `"octo_x"`) with arm
/// length `arm` (m) and the given spins, as a list of (x, y, z).
#[pyfunction]
pub fn layout(kind: &str, arm: f64, spins: Vec<f64>) -> PyResult<Vec<(f64, f64, f64)>> {
    use fastrotor_dynamics::layout as l;
    let rotors = match kind {
        "quad_plus" => l::quad_plus(arm, &spins),
        "quad_x" => l::quad_x(arm, &spins),
        "hexa_x" => l::hexa_x(arm, &spins),
        "octo_x" => l::octo_x(arm, &spins),
        other => Err(Error::invalid(
            "layout",
            "one of 'quad_plus', 'quad_x', 'hexa_x', 'octo_x'",
            format!("{other:?}"),
        )),
    }
    .map_err(crate::errors::CoreError)?;
    Ok(rotors
        .iter()
        .map(|r| (r.position.x, r.position.y, r.position.z))
        .collect())
}
