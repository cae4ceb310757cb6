//! `fastrotor._core.Simulator`: batched rollouts and derivatives. Inputs are copied into owned
//! Rust buffers, then the GIL is released for the integration.
//!
//! Every rollout method takes an optional `vehicles`: per-trajectory vehicle parameters as
//! arrays with a leading batch axis (see `fastrotor.VehicleBatch`), which routes the batch to
//! `Simulator::rollout_batch_vehicles`.

use fastrotor_dynamics::nalgebra::{Matrix3, Vector3};
use fastrotor_dynamics::rollout::Kernel;
use fastrotor_dynamics::{
    Error, HeldBatch, HeldSpeeds, InputBatch, ModelOptions, Record, Rotor, Shared, SimConfig,
    Simulator, Sinusoid, State, Vehicle,
};
use numpy::{
    IntoPyArray, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::errors::{contiguous, CoreError, CoreResult};
use crate::vehicle::VehicleParts;

/// A validated vehicle with its settings (see `fastrotor.Simulator` for the public API).
#[pyclass(frozen, module = "fastrotor._core", name = "Simulator")]
pub struct PySimulator {
    inner: Simulator,
}

fn states(q: &PyReadonlyArray2<'_, f64>, name: &str) -> CoreResult<Vec<State>> {
    let shape = q.shape();
    if shape[1] != 12 {
        return Err(Error::shape(name, "(..., 12)", format!("{shape:?}")).into());
    }
    let data = contiguous(q, name)?;
    Ok(data
        .chunks_exact(12)
        .map(State::from_column_slice)
        .collect())
}

/// Per-trajectory vehicles as arrays with a leading batch axis B (n rotors).
#[derive(FromPyObject)]
pub struct FleetParts<'py> {
    #[pyo3(item)]
    mass: PyReadonlyArray1<'py, f64>,
    /// (B, 3, 3)
    #[pyo3(item)]
    inertia: PyReadonlyArray3<'py, f64>,
    /// (B, n, 3)
    #[pyo3(item)]
    positions: PyReadonlyArray3<'py, f64>,
    /// (B, n)
    #[pyo3(item)]
    spins: PyReadonlyArray2<'py, f64>,
    #[pyo3(item)]
    k_thrust: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    k_drag: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    rotor_inertia: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    gravity: PyReadonlyArray1<'py, f64>,
}

impl FleetParts<'_> {
    /// One (not yet validated) vehicle per trajectory.
    fn build(&self) -> CoreResult<Vec<Vehicle>> {
        let batch = self.mass.len();
        let n = self.spins.shape()[1];
        let shape_ok = self.inertia.shape() == [batch, 3, 3]
            && self.positions.shape() == [batch, n, 3]
            && self.spins.shape()[0] == batch
            && [
                &self.k_thrust,
                &self.k_drag,
                &self.rotor_inertia,
                &self.gravity,
            ]
            .iter()
            .all(|a| a.len() == batch);
        if !shape_ok {
            return Err(Error::shape(
                "vehicles",
                format!("arrays of batch {batch}: inertia (B, 3, 3), positions (B, n, 3), spins (B, n), the others (B,)"),
                format!(
                    "inertia {:?}, positions {:?}, spins {:?}",
                    self.inertia.shape(),
                    self.positions.shape(),
                    self.spins.shape()
                ),
            )
            .into());
        }
        let (mass, inertia) = (
            contiguous(&self.mass, "mass")?,
            contiguous(&self.inertia, "inertia")?,
        );
        let (pos, spins) = (
            contiguous(&self.positions, "positions")?,
            contiguous(&self.spins, "spins")?,
        );
        let (k, b) = (
            contiguous(&self.k_thrust, "k_thrust")?,
            contiguous(&self.k_drag, "k_drag")?,
        );
        let (jr, g) = (
            contiguous(&self.rotor_inertia, "rotor_inertia")?,
            contiguous(&self.gravity, "gravity")?,
        );
        Ok((0..batch)
            .map(|i| Vehicle {
                mass: mass[i],
                inertia: Matrix3::from_row_slice(&inertia[9 * i..9 * i + 9]),
                rotors: (0..n)
                    .map(|r| {
                        let p = &pos[3 * (i * n + r)..3 * (i * n + r) + 3];
                        Rotor::new(Vector3::new(p[0], p[1], p[2]), spins[i * n + r])
                    })
                    .collect(),
                k_thrust: k[i],
                k_drag: b[i],
                rotor_inertia: jr[i],
                gravity: g[i],
            })
            .collect())
    }
}

/// The outcome of a batch rollout into a fresh buffer.
type Outcome = CoreResult<(Vec<f64>, Vec<fastrotor_dynamics::Result<()>>)>;

/// Failures of a batch as `(trajectory, exception)` pairs.
type Failures = Vec<(usize, Py<PyAny>)>;

fn failures(py: Python<'_>, outcomes: Vec<fastrotor_dynamics::Result<()>>) -> Failures {
    outcomes
        .into_iter()
        .enumerate()
        .filter_map(|(b, r)| {
            r.err()
                .map(|e| (b, PyErr::from(CoreError(e)).into_value(py).into_any()))
        })
        .collect()
}

impl PySimulator {
    /// A batch rollout, with the simulator's vehicle or with `fleet` (GIL released).
    /// A batch rollout (GIL released), with the simulator's vehicle or with `fleet`, into a
    /// fresh array or into `out` (a C-contiguous float64 (B, samples, 12) array, returned).
    #[allow(clippy::too_many_arguments)]
    fn run<'py, B: InputBatch>(
        &self,
        py: Python<'py>,
        x0: &[State],
        inputs: &B,
        steps: usize,
        threads: Option<usize>,
        fleet: Option<Vec<Vehicle>>,
        out: Option<Bound<'py, PyArray3<f64>>>,
    ) -> PyResult<(Bound<'py, PyArray3<f64>>, Failures)> {
        let batch = x0.len();
        let samples = self.inner.samples(steps).map_err(CoreError)?;
        let sim = &self.inner;
        match out {
            None => {
                let (data, outcomes) = py.detach(|| -> Outcome {
                    Ok(match &fleet {
                        None => sim.rollout_batch(x0, inputs, steps, threads)?,
                        Some(v) => sim.rollout_batch_vehicles(v, x0, inputs, steps, threads)?,
                    })
                })?;
                let arr = data.into_pyarray(py).reshape([batch, samples, 12])?;
                Ok((arr, failures(py, outcomes)))
            }
            Some(arr) => {
                if arr.shape() != [batch, samples, 12] {
                    return Err(CoreError(Error::shape(
                        "out",
                        format!("({batch}, {samples}, 12)"),
                        format!("{:?}", arr.shape()),
                    ))
                    .into());
                }
                let outcomes = {
                    let mut rw = arr.try_readwrite().map_err(|_| {
                        CoreError(Error::invalid(
                            "out",
                            "a writable array not in use elsewhere",
                            "a read-only or borrowed array",
                        ))
                    })?;
                    let slice = rw.as_slice_mut().map_err(|_| {
                        CoreError(Error::shape(
                            "out",
                            "a C-contiguous array",
                            "a non-contiguous array",
                        ))
                    })?;
                    py.detach(|| -> CoreResult<_> {
                        Ok(match &fleet {
                            None => sim.rollout_batch_into(x0, inputs, steps, threads, slice)?,
                            Some(v) => sim.rollout_batch_vehicles_into(
                                v, x0, inputs, steps, threads, slice,
                            )?,
                        })
                    })?
                };
                Ok((arr, failures(py, outcomes)))
            }
        }
    }
}

#[pymethods]
impl PySimulator {
    #[new]
    #[pyo3(signature = (vehicle, model, scheme, dt, sequence, gyroscopic, rotor_acceleration, singularity_tolerance, record_every, record_final, kernel="auto"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        vehicle: VehicleParts<'_>,
        model: &str,
        scheme: &str,
        dt: f64,
        sequence: &str,
        gyroscopic: bool,
        rotor_acceleration: bool,
        singularity_tolerance: f64,
        record_every: usize,
        record_final: bool,
        kernel: &str,
    ) -> PyResult<Self> {
        let build = || -> CoreResult<Simulator> {
            let record = match (record_final, record_every) {
                (true, _) => Record::Final,
                (false, 1) => Record::All,
                (false, k) => Record::Every(k),
            };
            let config = SimConfig {
                model: model.parse()?,
                scheme: scheme.parse()?,
                dt,
                options: ModelOptions {
                    sequence: sequence.parse()?,
                    gyroscopic,
                    rotor_acceleration,
                },
                singularity_tolerance,
                record,
            };
            let kernel: Kernel = kernel.parse()?;
            Ok(Simulator::new(vehicle.build()?, config)?.with_kernel(kernel)?)
        };
        Ok(Self { inner: build()? })
    }

    /// The engine rollouts run on: `"avx512"`, `"avx2"` or `"reference"`.
    #[getter]
    fn kernel(&self) -> &'static str {
        self.inner.kernel().name()
    }

    /// Number of samples a rollout of `steps` steps returns.
    fn samples(&self, steps: usize) -> PyResult<usize> {
        Ok(self.inner.samples(steps).map_err(CoreError)?)
    }

    /// Rollout with held inputs: `q0` (B, 12), `u` (B, N, n_rotors) -> ((B, S, 12), failures).
    #[pyo3(signature = (q0, u, threads=None, vehicles=None, out=None))]
    fn rollout_held<'py>(
        &self,
        py: Python<'py>,
        q0: PyReadonlyArray2<'py, f64>,
        u: PyReadonlyArray3<'py, f64>,
        threads: Option<usize>,
        vehicles: Option<FleetParts<'py>>,
        out: Option<Bound<'py, PyArray3<f64>>>,
    ) -> PyResult<(Bound<'py, PyArray3<f64>>, Failures)> {
        let x0 = states(&q0, "q0")?;
        let fleet = vehicles.map(|v| v.build()).transpose()?;
        let [batch, steps, n] = [u.shape()[0], u.shape()[1], u.shape()[2]];
        // Read in place (the GIL is released while it is: the borrow keeps the array alive
        // and, through numpy's borrow flags, `out` from overlapping it).
        let speeds = contiguous(&u, "u")?;
        let inputs = HeldBatch::new(speeds, batch, steps, n).map_err(CoreError)?;
        self.run(py, &x0, &inputs, steps, threads, fleet, out)
    }

    /// Rollout with held inputs shared by the batch: `q0` (B, 12), `u` (N, n_rotors) ->
    /// ((B, S, 12), failures). `u` is not copied per trajectory.
    #[pyo3(signature = (q0, u, threads=None, vehicles=None, out=None))]
    fn rollout_held_shared<'py>(
        &self,
        py: Python<'py>,
        q0: PyReadonlyArray2<'py, f64>,
        u: PyReadonlyArray2<'py, f64>,
        threads: Option<usize>,
        vehicles: Option<FleetParts<'py>>,
        out: Option<Bound<'py, PyArray3<f64>>>,
    ) -> PyResult<(Bound<'py, PyArray3<f64>>, Failures)> {
        let x0 = states(&q0, "q0")?;
        let fleet = vehicles.map(|v| v.build()).transpose()?;
        let [steps, n] = [u.shape()[0], u.shape()[1]];
        let speeds = contiguous(&u, "u")?;
        // Bad speeds are named as in the batched form, `u[0, step, rotor]` (as before the
        // shared input stopped being copied per trajectory).
        let input = HeldSpeeds::new(speeds, n).map_err(|e| match e {
            Error::InvalidParameter {
                name,
                expected,
                got,
            } => CoreError(Error::InvalidParameter {
                name: name.replacen("u[", "u[0, ", 1),
                expected,
                got,
            }),
            e => CoreError(e),
        })?;
        self.run(py, &x0, &Shared(input), steps, threads, fleet, out)
    }

    /// Rollout with a sinusoid shared by the batch: `q0` (B, 12) -> ((B, S, 12), failures).
    #[pyo3(signature = (q0, offset, amplitude, omega, phase, steps, threads=None, vehicles=None, out=None))]
    #[allow(clippy::too_many_arguments)]
    fn rollout_sinusoid<'py>(
        &self,
        py: Python<'py>,
        q0: PyReadonlyArray2<'py, f64>,
        offset: Vec<f64>,
        amplitude: Vec<f64>,
        omega: Vec<f64>,
        phase: Vec<f64>,
        steps: usize,
        threads: Option<usize>,
        vehicles: Option<FleetParts<'py>>,
        out: Option<Bound<'py, PyArray3<f64>>>,
    ) -> PyResult<(Bound<'py, PyArray3<f64>>, Failures)> {
        let x0 = states(&q0, "q0")?;
        let fleet = vehicles.map(|v| v.build()).transpose()?;
        let input = Sinusoid::new(offset, amplitude, omega, phase).map_err(CoreError)?;
        self.run(py, &x0, &Shared(input), steps, threads, fleet, out)
    }

    /// Time derivative of canonical q: `q` (M, 12), `u` (M, n_rotors), `u_dot` (M, n_rotors).
    #[pyo3(signature = (q, u, u_dot=None))]
    fn derivative<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray2<'py, f64>,
        u: PyReadonlyArray2<'py, f64>,
        u_dot: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let x = states(&q, "q")?;
        let n = u.shape()[1];
        let speeds = contiguous(&u, "u")?;
        let rates = match &u_dot {
            Some(a) => Some(contiguous(a, "u_dot")?),
            None => None,
        };
        if speeds.len() != x.len() * n || rates.is_some_and(|r| r.len() != speeds.len()) {
            return Err(CoreError(Error::shape(
                "u",
                format!("({}, n_rotors)", x.len()),
                format!("{:?}", u.shape()),
            ))
            .into());
        }
        let mut out = Vec::with_capacity(x.len() * 12);
        for (i, qi) in x.iter().enumerate() {
            let ud = rates.map(|r| &r[i * n..(i + 1) * n]);
            let d = self
                .inner
                .derivative(qi, &speeds[i * n..(i + 1) * n], ud)
                .map_err(CoreError)?;
            out.extend_from_slice(d.as_slice());
        }
        out.into_pyarray(py).reshape([x.len(), 12])
    }
}
