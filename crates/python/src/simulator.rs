//! `fastrotor._core.Simulator`: batched rollouts and derivatives, configured by a
//! [`PySimConfig`]. Inputs are read in place or copied into owned Rust buffers, then the GIL is
//! released for the integration.
//!
//! Every rollout method takes an optional `vehicles`: per-trajectory vehicle parameters (a
//! `fastrotor.VehicleBatch`, read by attribute), which routes the batch to
//! `Simulator::rollout_batch_vehicles`.

use fastrotor_dynamics::rollout::Kernel;
use fastrotor_dynamics::{
    BatchExtras, Error, HeldSpeeds, InputBatch, ModelOptions, Record, Shared, SimConfig, Simulator,
    Sinusoid, State, Vehicle, Wind,
};
use numpy::{
    IntoPyArray, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::convert::{contiguous, held_batch, states};
use crate::errors::{CoreError, CoreResult};
use crate::interrupt::interruptible;
use crate::vehicle::{FleetArgs, VehicleArgs};

/// The settings of a simulator (the core's `SimConfig`), names parsed to their canonical form.
#[pyclass(frozen, from_py_object, module = "fastrotor._core", name = "SimConfig")]
#[derive(Clone)]
pub struct PySimConfig {
    inner: SimConfig,
}

#[pymethods]
impl PySimConfig {
    /// `record` is `"all"` or `"final"`; `record_every` keeps every k-th sample with `"all"`.
    #[new]
    #[pyo3(signature = (*, model, scheme, dt, sequence, gyroscopic, rotor_acceleration, singularity_tolerance, record_every, record))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        model: &str,
        scheme: &str,
        dt: f64,
        sequence: &str,
        gyroscopic: bool,
        rotor_acceleration: bool,
        singularity_tolerance: f64,
        record_every: usize,
        record: &str,
    ) -> PyResult<Self> {
        let build = || -> CoreResult<SimConfig> {
            let record = match (record, record_every) {
                ("final", _) => Record::Final,
                ("all", 1) => Record::All,
                ("all", k) => Record::Every(k),
                (other, _) => {
                    return Err(
                        Error::invalid("record", "'all' or 'final'", format!("{other:?}")).into(),
                    )
                }
            };
            Ok(SimConfig {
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
            })
        };
        Ok(Self { inner: build()? })
    }

    /// The model's short name: `"ne"`, `"el"` or `"rel"`.
    #[getter]
    fn model(&self) -> &'static str {
        self.inner.model.name()
    }

    /// The scheme's name, `"ode1"` .. `"ode5"`.
    #[getter]
    fn scheme(&self) -> &'static str {
        self.inner.scheme.name()
    }

    /// The scheme's order of accuracy.
    #[getter]
    fn order(&self) -> u32 {
        self.inner.scheme.order()
    }

    /// The Euler sequence's name, e.g. `"zyx"`.
    #[getter]
    fn sequence(&self) -> &'static str {
        self.inner.options.sequence.name()
    }

    /// Step, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt
    }
}

/// A validated vehicle with its settings (see `fastrotor.Simulator` for the public API).
#[pyclass(frozen, module = "fastrotor._core", name = "Simulator")]
pub struct PySimulator {
    pub(crate) inner: Simulator,
}

/// The samples and per-trajectory outcomes of a batch rollout into a fresh buffer.
type Rollout = CoreResult<(Vec<f64>, Vec<fastrotor_dynamics::Result<()>>)>;

/// Failures of a batch as `(trajectory, exception)` pairs.
pub(crate) type Failures = Vec<(usize, Py<PyAny>)>;

pub(crate) fn failures(py: Python<'_>, outcomes: Vec<fastrotor_dynamics::Result<()>>) -> Failures {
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
        let size = batch.saturating_mul(steps);
        let sim = |cancel: Option<fastrotor_dynamics::Cancel>| match cancel {
            None => std::borrow::Cow::Borrowed(&self.inner),
            Some(c) => std::borrow::Cow::Owned(self.inner.clone().with_cancel(c)),
        };
        match out {
            None => {
                let (data, outcomes) = interruptible(py, size, |cancel| -> Rollout {
                    let sim = sim(cancel);
                    Ok(match &fleet {
                        None => sim.rollout_batch(x0, inputs, steps, threads)?,
                        Some(v) => sim.rollout_batch_vehicles(v, x0, inputs, steps, threads)?,
                    })
                })??;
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
                    let mut rw = writable_out(&arr)?;
                    let slice = rw.as_slice_mut().map_err(|_| {
                        CoreError(Error::shape(
                            "out",
                            "a C-contiguous array",
                            "a non-contiguous array",
                        ))
                    })?;
                    interruptible(py, size, |cancel| -> CoreResult<_> {
                        let sim = sim(cancel);
                        Ok(match &fleet {
                            None => sim.rollout_batch_into(x0, inputs, steps, threads, slice)?,
                            Some(v) => sim.rollout_batch_vehicles_into(
                                v, x0, inputs, steps, threads, slice,
                            )?,
                        })
                    })??
                };
                Ok((arr, failures(py, outcomes)))
            }
        }
    }
}

impl PySimulator {
    /// The core simulator (for the other concepts' files: `jacobian.rs`).
    pub(crate) fn core(&self) -> &Simulator {
        &self.inner
    }
}

/// What an effects rollout takes besides its inputs and its output.
struct EffectsRun<'a> {
    x0: &'a [State],
    steps: usize,
    extras: &'a BatchExtras<'a>,
    threads: Option<usize>,
    fleet: Option<&'a [Vehicle]>,
    /// Keep the motor speeds (with first-order motors).
    return_speeds: bool,
}

/// What an effects rollout returns to Python: the samples, the motor speeds (or None), the
/// failures.
type EffectsResult<'py> = PyResult<(
    Bound<'py, PyArray3<f64>>,
    Option<Bound<'py, PyArray3<f64>>>,
    Failures,
)>;

/// The outcome of an effects rollout: the samples (a fresh buffer, or `None` when written into
/// `out`), the motor speeds, one outcome per trajectory.
type EffectsOutcome = CoreResult<(
    Option<Vec<f64>>,
    Option<Vec<f64>>,
    Vec<fastrotor_dynamics::Result<()>>,
)>;

impl PySimulator {
    /// An effects rollout (GIL released) into a fresh array or into `out` (a C-contiguous
    /// float64 (B, samples, 12) array, returned), with the motor speeds if `run` asks.
    fn run_effects<'py, B: InputBatch>(
        &self,
        py: Python<'py>,
        inputs: &B,
        run: &EffectsRun<'_>,
        out: Option<Bound<'py, PyArray3<f64>>>,
    ) -> EffectsResult<'py> {
        let (batch, steps) = (run.x0.len(), run.steps);
        let samples = self.inner.samples(steps).map_err(CoreError)?;
        let n = self.inner.mixer().n_rotors();
        let motor = match run.fleet {
            Some(v) => v.first().is_some_and(|v| !v.motor.is_ideal()),
            None => !self.inner.vehicle().motor.is_ideal(),
        };
        let keep = motor && run.return_speeds;
        let size = batch.saturating_mul(steps);
        let go = |q: &mut [f64], cancel: Option<fastrotor_dynamics::Cancel>| -> CoreResult<_> {
            let sim = match cancel {
                None => std::borrow::Cow::Borrowed(&self.inner),
                Some(c) => std::borrow::Cow::Owned(self.inner.clone().with_cancel(c)),
            };
            let mut speeds = if keep {
                Some(vec![0.0; batch * samples * n])
            } else {
                None
            };
            let outcomes = sim.rollout_batch_with_into(
                run.fleet,
                run.x0,
                inputs,
                steps,
                run.extras,
                run.threads,
                q,
                speeds.as_deref_mut(),
            )?;
            Ok((speeds, outcomes))
        };
        let (arr, speeds, outcomes) = match out {
            None => {
                let (q, speeds, outcomes) = interruptible(py, size, |cancel| -> EffectsOutcome {
                    let mut q = vec![0.0; batch * samples * 12];
                    let (speeds, outcomes) = go(&mut q, cancel)?;
                    Ok((Some(q), speeds, outcomes))
                })??;
                let q = q.expect("a fresh buffer");
                (
                    q.into_pyarray(py).reshape([batch, samples, 12])?,
                    speeds,
                    outcomes,
                )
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
                let (speeds, outcomes) = {
                    let mut rw = writable_out(&arr)?;
                    let slice = rw.as_slice_mut().map_err(|_| {
                        CoreError(Error::shape(
                            "out",
                            "a C-contiguous array",
                            "a non-contiguous array",
                        ))
                    })?;
                    let (_, speeds, outcomes) =
                        interruptible(py, size, |cancel| -> EffectsOutcome {
                            let (speeds, outcomes) = go(slice, cancel)?;
                            Ok((None, speeds, outcomes))
                        })??;
                    (speeds, outcomes)
                };
                (arr, speeds, outcomes)
            }
        };
        let speeds = match speeds {
            Some(u) => Some(u.into_pyarray(py).reshape([batch, samples, n])?),
            None => None,
        };
        Ok((arr, speeds, failures(py, outcomes)))
    }
}

#[pymethods]
impl PySimulator {
    #[new]
    #[pyo3(signature = (vehicle, config, kernel))]
    fn new(vehicle: VehicleArgs<'_>, config: PySimConfig, kernel: &str) -> PyResult<Self> {
        let build = || -> CoreResult<Simulator> {
            let kernel: Kernel = kernel.parse()?;
            Ok(Simulator::new(vehicle.build()?, config.inner)?.with_kernel(kernel)?)
        };
        Ok(Self { inner: build()? })
    }

    /// The settings.
    #[getter]
    fn config(&self) -> PySimConfig {
        PySimConfig {
            inner: *self.inner.config(),
        }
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
        vehicles: Option<FleetArgs<'py>>,
        out: Option<Bound<'py, PyArray3<f64>>>,
    ) -> PyResult<(Bound<'py, PyArray3<f64>>, Failures)> {
        let x0 = states(&q0, "q0")?;
        let fleet = vehicles.map(|v| v.build()).transpose()?;
        let steps = u.shape()[1];
        // Read in place (the GIL is released while it is: the borrow keeps the array alive
        // and, through numpy's borrow flags, `out` from overlapping it).
        let inputs = held_batch(&u, "u")?;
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
        vehicles: Option<FleetArgs<'py>>,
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
        vehicles: Option<FleetArgs<'py>>,
        out: Option<Bound<'py, PyArray3<f64>>>,
    ) -> PyResult<(Bound<'py, PyArray3<f64>>, Failures)> {
        let x0 = states(&q0, "q0")?;
        let fleet = vehicles.map(|v| v.build()).transpose()?;
        let input = Sinusoid::new(offset, amplitude, omega, phase).map_err(CoreError)?;
        self.run(py, &x0, &Shared(input), steps, threads, fleet, out)
    }

    /// A stateful stepper from `q0` (B, 12), optionally one vehicle per trajectory, the motor
    /// speeds at `t = 0` (B, n_rotors) and a constant wind per trajectory (B, 3).
    #[pyo3(signature = (q0, vehicles=None, rotor_speeds0=None, wind=None))]
    fn stepper<'py>(
        &self,
        q0: PyReadonlyArray2<'py, f64>,
        vehicles: Option<FleetArgs<'py>>,
        rotor_speeds0: Option<PyReadonlyArray2<'py, f64>>,
        wind: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<crate::stepper::PyStepper> {
        let fleet = vehicles.map(|v| v.build()).transpose()?;
        Ok(crate::stepper::make(
            &self.inner,
            &q0,
            fleet,
            rotor_speeds0.as_ref(),
            wind.as_ref(),
        )?)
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
    /// Rollout with the effects of DESIGN.md section 7 (motors, drag, wind) on the simulator's
    /// kernel (GIL released): `q0` (B, 12); the command one of `u_held` (B, N, n), `u_shared`
    /// (N, n) or `u_sine` (offset, amplitude, omega, phase); `rotor_speeds0` (B, n) or None;
    /// the wind one of `wind_held` (B, W, 3) with W = 1 (constant) or N (held over each step),
    /// `wind_sine` (offset, amplitude, omega, phase) of 3 each, or neither (calm); `vehicles`
    /// one per trajectory; `out` a C-contiguous float64 (B, S, 12) array to write into;
    /// `return_speeds`: keep the motor speeds. Returns ((B, S, 12), motor speeds (B, S, n) or
    /// None, failures).
    #[pyo3(signature = (q0, steps, u_held=None, u_shared=None, u_sine=None, rotor_speeds0=None, wind_held=None, wind_sine=None, threads=None, vehicles=None, out=None, return_speeds=true))]
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    fn rollout_effects<'py>(
        &self,
        py: Python<'py>,
        q0: PyReadonlyArray2<'py, f64>,
        steps: usize,
        u_held: Option<PyReadonlyArray3<'py, f64>>,
        u_shared: Option<PyReadonlyArray2<'py, f64>>,
        u_sine: Option<Vec<Vec<f64>>>,
        rotor_speeds0: Option<PyReadonlyArray2<'py, f64>>,
        wind_held: Option<PyReadonlyArray3<'py, f64>>,
        wind_sine: Option<[[f64; 3]; 4]>,
        threads: Option<usize>,
        vehicles: Option<FleetArgs<'py>>,
        out: Option<Bound<'py, PyArray3<f64>>>,
        return_speeds: bool,
    ) -> PyResult<(
        Bound<'py, PyArray3<f64>>,
        Option<Bound<'py, PyArray3<f64>>>,
        Failures,
    )> {
        let x0 = states(&q0, "q0")?;
        let batch = x0.len();
        let sim = &self.inner;
        let n = sim.mixer().n_rotors();
        let fleet = vehicles.map(|v| v.build()).transpose()?;
        let u0 = match &rotor_speeds0 {
            Some(a) => {
                if a.shape() != [batch, n] {
                    return Err(CoreError(Error::shape(
                        "rotor_speeds0",
                        format!("({batch}, {n})"),
                        format!("{:?}", a.shape()),
                    ))
                    .into());
                }
                Some(contiguous(a, "rotor_speeds0")?)
            }
            None => None,
        };
        let winds: Vec<Wind<'_>> = match (&wind_held, wind_sine) {
            (Some(w), _) => {
                let sh = w.shape();
                if sh[0] != batch || sh[2] != 3 || !(sh[1] == 1 || sh[1] == steps) {
                    return Err(CoreError(Error::shape(
                        "wind",
                        format!("(3,), ({steps}, 3) or ({batch}, {steps}, 3)"),
                        format!("{:?}", sh),
                    ))
                    .into());
                }
                let w = contiguous(w, "wind")?;
                (0..batch)
                    .map(|b| {
                        if sh[1] == 1 {
                            Wind::Constant([w[3 * b], w[3 * b + 1], w[3 * b + 2]])
                        } else {
                            Wind::Held(&w[b * steps * 3..(b + 1) * steps * 3])
                        }
                    })
                    .collect()
            }
            (None, Some([offset, amplitude, omega, phase])) => vec![Wind::Sinusoid {
                offset,
                amplitude,
                omega,
                phase,
            }],
            (None, None) => Vec::new(),
        };
        let extras = BatchExtras {
            rotor_speeds0: u0,
            winds: &winds,
        };
        let effects = EffectsRun {
            x0: &x0,
            steps,
            extras: &extras,
            threads,
            fleet: fleet.as_deref(),
            return_speeds,
        };
        match (&u_held, &u_shared, u_sine) {
            (Some(u), _, _) => {
                let inputs = held_batch(u, "u")?;
                self.run_effects(py, &inputs, &effects, out)
            }
            (None, Some(u), _) => {
                let input =
                    HeldSpeeds::new(contiguous(u, "u")?, u.shape()[1]).map_err(CoreError)?;
                self.run_effects(py, &Shared(input), &effects, out)
            }
            (None, None, Some(v)) if v.len() == 4 => {
                let [offset, amplitude, omega, phase]: [Vec<f64>; 4] =
                    v.try_into().expect("four arrays");
                let input = Sinusoid::new(offset, amplitude, omega, phase).map_err(CoreError)?;
                self.run_effects(py, &Shared(input), &effects, out)
            }
            (None, None, Some(_)) => {
                Err(CoreError(Error::shape("u", "a sinusoid of 4 arrays", "another")).into())
            }
            _ => Err(CoreError(Error::invalid("u", "rotor commands", "None")).into()),
        }
    }

    /// Derivatives with the effects of DESIGN.md section 7: `q` (M, 12), commands `u` (M, n),
    /// motor speeds `rotor_speeds` (M, n) or None, `u_dot` (M, n) or None, `wind` (M, 3) or
    /// None. Returns (q_dot (M, 12), motor u_dot (M, n) or None).
    #[pyo3(signature = (q, u, rotor_speeds=None, u_dot=None, wind=None))]
    #[allow(clippy::type_complexity)]
    fn derivative_effects<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray2<'py, f64>,
        u: PyReadonlyArray2<'py, f64>,
        rotor_speeds: Option<PyReadonlyArray2<'py, f64>>,
        u_dot: Option<PyReadonlyArray2<'py, f64>>,
        wind: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Option<Bound<'py, PyArray2<f64>>>)> {
        let x = states(&q, "q")?;
        let m = x.len();
        let n = self.inner.mixer().n_rotors();
        let read = |a: &Option<PyReadonlyArray2<'py, f64>>,
                    name: &str,
                    cols: usize|
         -> PyResult<Option<Vec<f64>>> {
            match a {
                None => Ok(None),
                Some(a) if a.shape() == [m, cols] => Ok(Some(contiguous(a, name)?.to_vec())),
                Some(a) => Err(CoreError(Error::shape(
                    name,
                    format!("({m}, {cols})"),
                    format!("{:?}", a.shape()),
                ))
                .into()),
            }
        };
        let cmd = read(&Some(u), "u", n)?.unwrap_or_default();
        let speeds = read(&rotor_speeds, "rotor_speeds", n)?;
        let rates = read(&u_dot, "u_dot", n)?;
        let wind = read(&wind, "wind", 3)?;
        let mut out = Vec::with_capacity(m * 12);
        let mut motor_rates = Vec::new();
        for i in 0..m {
            let row = |v: &Option<Vec<f64>>| v.as_ref().map(|v| v[i * n..(i + 1) * n].to_vec());
            let w = wind
                .as_ref()
                .map_or([0.0; 3], |w| [w[3 * i], w[3 * i + 1], w[3 * i + 2]]);
            let (d, r) = self
                .inner
                .derivative_with(
                    &x[i],
                    &cmd[i * n..(i + 1) * n],
                    row(&speeds).as_deref(),
                    row(&rates).as_deref(),
                    w,
                )
                .map_err(CoreError)?;
            out.extend_from_slice(d.as_slice());
            if let Some(r) = r {
                motor_rates.extend(r);
            }
        }
        let q_dot = out.into_pyarray(py).reshape([m, 12])?;
        let u_dot = if self.inner.vehicle().motor.is_ideal() {
            None
        } else {
            Some(motor_rates.into_pyarray(py).reshape([m, n])?)
        };
        Ok((q_dot, u_dot))
    }
}

/// `out` borrowed for writing (a read-only or already borrowed array: an error naming `out`).
fn writable_out<'py>(
    arr: &Bound<'py, numpy::PyArray3<f64>>,
) -> PyResult<numpy::PyReadwriteArray3<'py, f64>> {
    arr.try_readwrite().map_err(|_| {
        CoreError(Error::invalid(
            "out",
            "a writable array not in use elsewhere",
            "a read-only or borrowed array",
        ))
        .into()
    })
}
