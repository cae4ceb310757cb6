//! `fastrotor._core.Simulator`: batched rollouts and derivatives. Inputs are copied into owned
//! Rust buffers, then the GIL is released for the integration.

use fastrotor_dynamics::{
    Error, HeldBatch, ModelOptions, Record, Shared, SimConfig, Simulator, Sinusoid, State,
};
use numpy::{
    IntoPyArray, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::errors::{CoreError, CoreResult};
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
    let data = q
        .as_slice()
        .map_err(|_| Error::shape(name, "a C-contiguous array", "a non-contiguous array"))?;
    Ok(data
        .chunks_exact(12)
        .map(State::from_column_slice)
        .collect())
}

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
    fn finish<'py>(
        &self,
        py: Python<'py>,
        result: CoreResult<(Vec<f64>, Vec<fastrotor_dynamics::Result<()>>)>,
        batch: usize,
        steps: usize,
    ) -> PyResult<(Bound<'py, PyArray3<f64>>, Failures)> {
        let (out, outcomes) = result?;
        let samples = self.inner.samples(steps).map_err(CoreError)?;
        let arr = out.into_pyarray(py).reshape([batch, samples, 12])?;
        Ok((arr, failures(py, outcomes)))
    }
}

#[pymethods]
impl PySimulator {
    #[new]
    #[pyo3(signature = (vehicle, model, scheme, dt, sequence, gyroscopic, rotor_acceleration, singularity_tolerance, record_every, record_final))]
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
            Ok(Simulator::new(vehicle.build()?, config)?)
        };
        Ok(Self { inner: build()? })
    }

    /// Number of samples a rollout of `steps` steps returns.
    fn samples(&self, steps: usize) -> PyResult<usize> {
        Ok(self.inner.samples(steps).map_err(CoreError)?)
    }

    /// Rollout with held inputs: `q0` (B, 12), `u` (B, N, n_rotors) -> ((B, S, 12), failures).
    #[pyo3(signature = (q0, u, threads=None))]
    fn rollout_held<'py>(
        &self,
        py: Python<'py>,
        q0: PyReadonlyArray2<'py, f64>,
        u: PyReadonlyArray3<'py, f64>,
        threads: Option<usize>,
    ) -> PyResult<(Bound<'py, PyArray3<f64>>, Failures)> {
        let x0 = states(&q0, "q0")?;
        let [batch, steps, n] = [u.shape()[0], u.shape()[1], u.shape()[2]];
        let speeds = u
            .as_slice()
            .map_err(|_| {
                CoreError(Error::shape(
                    "u",
                    "a C-contiguous array",
                    "a non-contiguous array",
                ))
            })?
            .to_vec();
        let result = py.detach(|| -> CoreResult<_> {
            let inputs = HeldBatch::new(&speeds, batch, steps, n)?;
            Ok(self.inner.rollout_batch(&x0, &inputs, steps, threads)?)
        });
        self.finish(py, result, x0.len(), steps)
    }

    /// Rollout with a sinusoid shared by the batch: `q0` (B, 12) -> ((B, S, 12), failures).
    #[pyo3(signature = (q0, offset, amplitude, omega, phase, steps, threads=None))]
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
    ) -> PyResult<(Bound<'py, PyArray3<f64>>, Failures)> {
        let x0 = states(&q0, "q0")?;
        let input = Sinusoid::new(offset, amplitude, omega, phase).map_err(CoreError)?;
        let result = py.detach(|| -> CoreResult<_> {
            Ok(self
                .inner
                .rollout_batch(&x0, &Shared(input), steps, threads)?)
        });
        self.finish(py, result, x0.len(), steps)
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
        let contiguous = |name: &'static str| {
            move |_| {
                CoreError(Error::shape(
                    name,
                    "a C-contiguous array",
                    "a non-contiguous array",
                ))
            }
        };
        let speeds = u.as_slice().map_err(contiguous("u"))?;
        let rates = match &u_dot {
            Some(a) => Some(a.as_slice().map_err(contiguous("u_dot"))?),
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
