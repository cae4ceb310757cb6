//! Vehicles across the boundary. Rust reads the attributes of the Python objects
//! (`fastrotor.Vehicle` and its `Rotor`s, `fastrotor.VehicleBatch`) and validates them with
//! `Vehicle::validate`, the one check of a vehicle; presets go the other way as
//! [`PyVehicleParams`]. Also here: layouts, the allocation matrix and the hover speed.

use fastrotor_dynamics::nalgebra::{Matrix3, Vector3};
use fastrotor_dynamics::{layout as layouts, Drag, Error, GyroscopicSum, Motor, Rotor, Vehicle};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::convert::contiguous;
use crate::errors::{CoreError, CoreResult};

/// A rotor, read from the attributes of a `fastrotor.Rotor`.
#[derive(FromPyObject)]
pub struct RotorArgs {
    /// Hub position in the body frame, m.
    position: [f64; 3],
    /// `+1` or `-1`.
    spin: f64,
}

/// A first-order motor, read from the attributes of a `fastrotor.Motor`.
#[derive(FromPyObject)]
pub struct MotorArgs {
    /// s
    time_constant: f64,
    /// rad/s
    speed_min: f64,
    /// rad/s
    speed_max: f64,
}

/// Drag coefficients, read from the attributes of a `fastrotor.Drag`.
#[derive(FromPyObject)]
pub struct DragArgs {
    /// N s/m
    linear: [f64; 3],
    /// N s^2/m^2
    parasitic: [f64; 3],
    /// (k_d, k_z), N s^2/m
    rotor: [f64; 2],
}

impl MotorArgs {
    fn build(&self) -> Motor {
        Motor {
            time_constant: self.time_constant,
            speed_min: self.speed_min,
            speed_max: self.speed_max,
        }
    }
}

impl DragArgs {
    fn build(&self) -> Drag {
        Drag {
            linear: self.linear,
            parasitic: self.parasitic,
            rotor: self.rotor,
        }
    }
}

/// A vehicle, read from the attributes of a `fastrotor.Vehicle` (SI units as there).
#[derive(FromPyObject)]
pub struct VehicleArgs<'py> {
    mass: f64,
    /// (3, 3)
    inertia: PyReadonlyArray2<'py, f64>,
    rotors: Vec<RotorArgs>,
    k_thrust: f64,
    k_drag: f64,
    rotor_inertia: f64,
    gravity: f64,
    motor: MotorArgs,
    drag: DragArgs,
    /// `"signed"` or `"unsigned"`.
    gyroscopic_sum: String,
}

impl VehicleArgs<'_> {
    /// The validated core vehicle.
    pub fn build(&self) -> CoreResult<Vehicle> {
        let v = Vehicle {
            mass: self.mass,
            inertia: inertia_matrix(&self.inertia)?,
            rotors: self
                .rotors
                .iter()
                .map(|r| Rotor::new(Vector3::from(r.position), r.spin))
                .collect(),
            k_thrust: self.k_thrust,
            k_drag: self.k_drag,
            rotor_inertia: self.rotor_inertia,
            gravity: self.gravity,
            motor: self.motor.build(),
            drag: self.drag.build(),
            gyroscopic_sum: self.gyroscopic_sum.parse().map_err(CoreError)?,
        };
        v.validate()?;
        Ok(v)
    }
}

/// A (3, 3) inertia matrix, not yet validated.
pub fn inertia_matrix(a: &PyReadonlyArray2<'_, f64>) -> CoreResult<Matrix3<f64>> {
    if a.shape() != [3, 3] {
        return Err(Error::shape("inertia", "(3, 3)", format!("{:?}", a.shape())).into());
    }
    Ok(Matrix3::from_row_slice(contiguous(a, "inertia")?))
}

/// A validated symmetric positive-definite (3, 3) inertia matrix.
pub fn valid_inertia(a: &PyReadonlyArray2<'_, f64>) -> CoreResult<Matrix3<f64>> {
    let j = inertia_matrix(a)?;
    fastrotor_dynamics::vehicle::validate_inertia(&j)?;
    Ok(j)
}

/// One vehicle per trajectory, read from the attributes of a `fastrotor.VehicleBatch`: arrays
/// with a leading batch axis B (n rotors).
#[derive(FromPyObject)]
pub struct FleetArgs<'py> {
    /// (B,)
    mass: PyReadonlyArray1<'py, f64>,
    /// (B, 3, 3)
    inertia: PyReadonlyArray3<'py, f64>,
    /// (B, n, 3)
    positions: PyReadonlyArray3<'py, f64>,
    /// (B, n)
    spins: PyReadonlyArray2<'py, f64>,
    /// (B,)
    k_thrust: PyReadonlyArray1<'py, f64>,
    /// (B,)
    k_drag: PyReadonlyArray1<'py, f64>,
    /// (B,)
    rotor_inertia: PyReadonlyArray1<'py, f64>,
    /// (B,)
    gravity: PyReadonlyArray1<'py, f64>,
    /// `"signed"` or `"unsigned"`, for the whole batch.
    gyroscopic_sum: String,
    /// (B,) first-order motor time constants, s (0: ideal)
    motor_time_constant: PyReadonlyArray1<'py, f64>,
    /// (B,) rad/s
    motor_speed_min: PyReadonlyArray1<'py, f64>,
    /// (B,) rad/s
    motor_speed_max: PyReadonlyArray1<'py, f64>,
    /// (B, 3) N s/m
    drag_linear: PyReadonlyArray2<'py, f64>,
    /// (B, 3) N s^2/m^2
    drag_parasitic: PyReadonlyArray2<'py, f64>,
    /// (B, 2) (k_d, k_z), N s^2/m
    drag_rotor: PyReadonlyArray2<'py, f64>,
}

impl FleetArgs<'_> {
    /// One vehicle per trajectory (validated by the rollout, which names `vehicles[b].field`).
    pub fn build(&self) -> CoreResult<Vec<Vehicle>> {
        let batch = self.mass.len();
        let n = self.spins.shape()[1];
        let scalars = [
            &self.k_thrust,
            &self.k_drag,
            &self.rotor_inertia,
            &self.gravity,
            &self.motor_time_constant,
            &self.motor_speed_min,
            &self.motor_speed_max,
        ];
        let shape_ok = self.inertia.shape() == [batch, 3, 3]
            && self.positions.shape() == [batch, n, 3]
            && self.spins.shape()[0] == batch
            && scalars.iter().all(|a| a.len() == batch)
            && self.drag_linear.shape() == [batch, 3]
            && self.drag_parasitic.shape() == [batch, 3]
            && self.drag_rotor.shape() == [batch, 2];
        if !shape_ok {
            return Err(Error::shape(
                "vehicles",
                format!("arrays of batch {batch}: inertia (B, 3, 3), positions (B, n, 3), spins (B, n), drag_linear and drag_parasitic (B, 3), drag_rotor (B, 2), the others (B,)"),
                format!(
                    "inertia {:?}, positions {:?}, spins {:?}",
                    self.inertia.shape(),
                    self.positions.shape(),
                    self.spins.shape()
                ),
            )
            .into());
        }
        let mass = contiguous(&self.mass, "mass")?;
        let inertia = contiguous(&self.inertia, "inertia")?;
        let pos = contiguous(&self.positions, "positions")?;
        let spins = contiguous(&self.spins, "spins")?;
        let k = contiguous(&self.k_thrust, "k_thrust")?;
        let b = contiguous(&self.k_drag, "k_drag")?;
        let jr = contiguous(&self.rotor_inertia, "rotor_inertia")?;
        let g = contiguous(&self.gravity, "gravity")?;
        let gyroscopic_sum: GyroscopicSum = self.gyroscopic_sum.parse().map_err(CoreError)?;
        let tau = contiguous(&self.motor_time_constant, "motor_time_constant")?;
        let u_min = contiguous(&self.motor_speed_min, "motor_speed_min")?;
        let u_max = contiguous(&self.motor_speed_max, "motor_speed_max")?;
        let linear = contiguous(&self.drag_linear, "drag_linear")?;
        let parasitic = contiguous(&self.drag_parasitic, "drag_parasitic")?;
        let rotor = contiguous(&self.drag_rotor, "drag_rotor")?;
        Ok((0..batch)
            .map(|i| Vehicle {
                mass: mass[i],
                inertia: Matrix3::from_row_slice(&inertia[9 * i..9 * i + 9]),
                rotors: (0..n)
                    .map(|r| {
                        let p = &pos[3 * (i * n + r)..3 * (i * n + r) + 3];
                        Rotor::new(Vector3::from_column_slice(p), spins[i * n + r])
                    })
                    .collect(),
                k_thrust: k[i],
                k_drag: b[i],
                rotor_inertia: jr[i],
                gravity: g[i],
                motor: Motor {
                    time_constant: tau[i],
                    speed_min: u_min[i],
                    speed_max: u_max[i],
                },
                drag: Drag {
                    linear: [linear[3 * i], linear[3 * i + 1], linear[3 * i + 2]],
                    parasitic: [parasitic[3 * i], parasitic[3 * i + 1], parasitic[3 * i + 2]],
                    rotor: [rotor[2 * i], rotor[2 * i + 1]],
                },
                gyroscopic_sum,
            })
            .collect())
    }
}

/// The parameters of a core vehicle, for Python to build a `fastrotor.Vehicle` from (see
/// `Vehicle.preset`).
#[pyclass(frozen, module = "fastrotor._core", name = "VehicleParams")]
pub struct PyVehicleParams {
    inner: Vehicle,
}

#[pymethods]
impl PyVehicleParams {
    /// kg.
    #[getter]
    fn mass(&self) -> f64 {
        self.inner.mass
    }

    /// (3, 3), kg m^2.
    #[getter]
    fn inertia<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows = self.inner.inertia.transpose().as_slice().to_vec();
        rows.into_pyarray(py).reshape([3, 3])
    }

    /// Rotor positions (n, 3), m.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rotors = &self.inner.rotors;
        let flat: Vec<f64> = rotors
            .iter()
            .flat_map(|r| r.position.iter().copied())
            .collect();
        flat.into_pyarray(py).reshape([rotors.len(), 3])
    }

    /// Rotor spins (n,), +1 or -1.
    #[getter]
    fn spins<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let spins: Vec<f64> = self.inner.rotors.iter().map(|r| r.spin).collect();
        spins.into_pyarray(py)
    }

    /// N s^2.
    #[getter]
    fn k_thrust(&self) -> f64 {
        self.inner.k_thrust
    }

    /// N m s^2.
    #[getter]
    fn k_drag(&self) -> f64 {
        self.inner.k_drag
    }

    /// kg m^2.
    #[getter]
    fn rotor_inertia(&self) -> f64 {
        self.inner.rotor_inertia
    }

    /// m/s^2.
    #[getter]
    fn gravity(&self) -> f64 {
        self.inner.gravity
    }

    /// The motor: (time_constant s, speed_min rad/s, speed_max rad/s).
    #[getter]
    fn motor(&self) -> (f64, f64, f64) {
        let m = self.inner.motor;
        (m.time_constant, m.speed_min, m.speed_max)
    }

    /// The drag: (linear (3,) N s/m, parasitic (3,) N s^2/m^2, rotor (k_d, k_z) N s^2/m).
    #[getter]
    fn drag(&self) -> ([f64; 3], [f64; 3], [f64; 2]) {
        let d = self.inner.drag;
        (d.linear, d.parasitic, d.rotor)
    }

    /// The gyroscopic torque's rotor-speed sum, `"signed"` or `"unsigned"`.
    #[getter]
    fn gyroscopic_sum(&self) -> &'static str {
        self.inner.gyroscopic_sum.name()
    }
}

/// The parameters of the preset `name` (one of `PRESETS`).
#[pyfunction]
pub fn preset(name: &str) -> PyResult<PyVehicleParams> {
    let inner = Vehicle::preset(name).map_err(CoreError)?;
    Ok(PyVehicleParams { inner })
}

/// Validates a vehicle (`ValueError` naming the first bad field).
#[pyfunction]
pub fn validate_vehicle(vehicle: VehicleArgs<'_>) -> PyResult<()> {
    vehicle.build()?;
    Ok(())
}

/// The speed (rad/s) at which equal rotor speeds balance gravity, `sqrt(m g / (n k))`.
#[pyfunction]
pub fn hover_speed(vehicle: VehicleArgs<'_>) -> PyResult<f64> {
    Ok(vehicle.build()?.hover_speed())
}

/// The allocation matrix `A` (4, n): `(T, Mx, My, Mz) = A u^2`.
#[pyfunction]
pub fn allocation_matrix<'py>(
    py: Python<'py>,
    vehicle: VehicleArgs<'py>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let cols = vehicle.build()?.mixer().map_err(CoreError)?.matrix();
    let n = cols.len();
    let rows: Vec<f64> = (0..4)
        .flat_map(|r| cols.iter().map(move |c| c[r]))
        .collect();
    rows.into_pyarray(py).reshape([4, n])
}

/// A rotor position (x, y, z), m.
type Position = (f64, f64, f64);

/// The rotors of layout `kind` (one of `LAYOUTS`) with arm length `arm` (m) and `spins`
/// (default alternating `+1, -1, ...`): their positions (x, y, z) and spins.
#[pyfunction]
#[pyo3(signature = (kind, arm, spins=None))]
pub fn layout(
    kind: &str,
    arm: f64,
    spins: Option<Vec<f64>>,
) -> PyResult<(Vec<Position>, Vec<f64>)> {
    let rotors = layouts::by_name(kind, arm, spins.as_deref()).map_err(CoreError)?;
    Ok(rotors
        .iter()
        .map(|r| ((r.position.x, r.position.y, r.position.z), r.spin))
        .unzip())
}
