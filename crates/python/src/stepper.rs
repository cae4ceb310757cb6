//! `fastrotor._core.Stepper`: the core's stateful batched stepper (see `fastrotor.Stepper`
//! for the public API). One call per step of the whole batch: the speeds are read in place,
//! the GIL is released, the state stays in Rust.
//!
//! Thread safety: the stepper sits behind a mutex, taken with the GIL released, so calls from
//! several Python threads run one after another (never interleaved inside a step); a call
//! whose lock was poisoned by a panic raises instead of using a half-stepped state.

use std::sync::{Mutex, MutexGuard};

use fastrotor_dynamics::stepper::FRAME;
use fastrotor_dynamics::{Error, State, Stepper};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

use crate::convert::{contiguous, states};
use crate::errors::{CoreError, CoreResult};
use crate::vehicle::FleetArgs;

/// Calls of at most this many trajectory-steps (`batch * steps`) keep the GIL.
const INLINE_WORK: usize = 16;

/// Status codes (B,) and stop steps (B,).
type StatusArrays<'py> = (Bound<'py, PyArray1<u8>>, Bound<'py, PyArray1<i64>>);

/// `B` trajectories stepped under caller-chosen held rotor speeds.
#[pyclass(frozen, module = "fastrotor._core", name = "Stepper")]
pub struct PyStepper {
    inner: Mutex<Stepper>,
    batch: usize,
    n_rotors: usize,
    dt: f64,
    kernel: &'static str,
    motor: bool,
}

impl PyStepper {
    pub fn new(stepper: Stepper) -> Self {
        Self {
            batch: stepper.batch(),
            n_rotors: stepper.n_rotors(),
            dt: stepper.config().dt,
            kernel: stepper.kernel().name(),
            motor: stepper.has_motor(),
            inner: Mutex::new(stepper),
        }
    }

    fn lock(&self) -> PyResult<MutexGuard<'_, Stepper>> {
        self.inner.lock().map_err(|_| {
            PyRuntimeError::new_err("Stepper: a previous call panicked; its state is unusable")
        })
    }

    fn check_out<'py, const D: usize>(
        &self,
        out: &Bound<'py, numpy::PyArray<f64, numpy::ndarray::Dim<[usize; D]>>>,
        shape: [usize; D],
    ) -> PyResult<()>
    where
        numpy::ndarray::Dim<[usize; D]>: numpy::ndarray::Dimension,
    {
        if out.shape() != shape {
            return Err(CoreError(Error::shape(
                "out",
                format!("{shape:?}").replace('[', "(").replace(']', ")"),
                format!("{:?}", out.shape()),
            ))
            .into());
        }
        Ok(())
    }
}

fn not_writable() -> CoreError {
    CoreError(Error::invalid(
        "out",
        "a writable C-contiguous float64 array not in use elsewhere",
        "a read-only, borrowed or non-contiguous array",
    ))
}

#[pymethods]
impl PyStepper {
    /// Number of trajectories B.
    #[getter]
    fn batch(&self) -> usize {
        self.batch
    }

    /// Number of rotors (the width of a row of `u`).
    #[getter]
    fn n_rotors(&self) -> usize {
        self.n_rotors
    }

    /// The step, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.dt
    }

    /// The engine: "reference", "avx2" or "avx512" (the lanes of the fast kernels).
    #[getter]
    fn kernel(&self) -> &'static str {
        self.kernel
    }

    /// Advances every running trajectory `steps` steps under `u` (B, n_rotors) rad/s, held;
    /// with `out` (B, 12), also writes the new canonical `q` into it (one call, no allocation).
    #[pyo3(signature = (u, steps=1, out=None))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray2<'py, f64>,
        steps: usize,
        out: Option<Bound<'py, PyArray2<f64>>>,
    ) -> PyResult<()> {
        if u.shape() != [self.batch, self.n_rotors] {
            return Err(CoreError(Error::shape(
                "u",
                format!("({}, {}) (batch, n_rotors)", self.batch, self.n_rotors),
                format!("{:?}", u.shape()),
            ))
            .into());
        }
        let speeds = contiguous(&u, "u")?;
        // A short call keeps the GIL: releasing and retaking it costs more than such a call
        // (benches/stepper.py). Safe with the mutex: a thread holding it has released the GIL
        // and never waits for it before letting the mutex go.
        let short = self.batch.saturating_mul(steps) <= INLINE_WORK;
        match out {
            None => {
                let run =
                    || -> PyResult<()> { Ok(self.lock()?.step(speeds, steps).map_err(CoreError)?) };
                if short {
                    run()
                } else {
                    py.detach(run)
                }
            }
            Some(arr) => {
                self.check_out(&arr, [self.batch, 12])?;
                let mut rw = arr.try_readwrite().map_err(|_| not_writable())?;
                let slice = rw.as_slice_mut().map_err(|_| not_writable())?;
                let mut run = move || -> PyResult<()> {
                    // Stepped and read in one pass over the lanes.
                    let mut s = self.lock()?;
                    Ok(s.step_into(speeds, steps, Some(slice)).map_err(CoreError)?)
                };
                if short {
                    run()
                } else {
                    py.detach(run)
                }
            }
        }
    }

    /// Whether the vehicles have first-order motors (whose speeds `read_rotor_speeds` reads).
    #[getter]
    fn has_motor(&self) -> bool {
        self.motor
    }

    /// Restarts the trajectories where `mask` (B,) is true from `q0` (B, 12) (or (1, 12) for
    /// all of them; only the masked rows are read) at time 0, with
    /// first-order motors from `rotor_speeds0` (B, n_rotors) (None: the next call's commands).
    #[pyo3(signature = (mask, q0, rotor_speeds0=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        mask: PyReadonlyArray1<'py, bool>,
        q0: PyReadonlyArray2<'py, f64>,
        rotor_speeds0: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<()> {
        let mask = contiguous(&mask, "mask")?;
        // One row for every trajectory, or one per trajectory; only the masked rows are read.
        let (n_rows, batch) = (q0.shape()[0], self.batch);
        if q0.shape()[1] != 12 || (n_rows != 1 && n_rows != batch) {
            return Err(CoreError(Error::shape(
                "q0",
                format!("(12,) or ({batch}, 12)"),
                format!("{:?}", q0.shape()),
            ))
            .into());
        }
        let rows = contiguous(&q0, "q0")?;
        let q0_of = |b: usize| {
            let r = if n_rows == 1 { 0 } else { b };
            State::from_column_slice(&rows[r * 12..r * 12 + 12])
        };
        let u0 = rotor_speeds0
            .as_ref()
            .map(|a| contiguous(a, "rotor_speeds0"))
            .transpose()?;
        py.detach(|| -> PyResult<()> {
            Ok(self
                .lock()?
                .reset_each(mask, &q0_of, u0)
                .map_err(CoreError)?)
        })
    }

    /// The motor speeds (B, n_rotors), rad/s, into `out` if given, else a new array (NaN rows
    /// for stopped trajectories and those the next call's commands will start). Only with
    /// first-order motors.
    #[pyo3(signature = (out=None))]
    fn read_rotor_speeds<'py>(
        &self,
        py: Python<'py>,
        out: Option<Bound<'py, PyArray2<f64>>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (batch, n) = (self.batch, self.n_rotors);
        match out {
            None => {
                let mut data = vec![0.0; batch * n];
                self.lock()?
                    .read_rotor_speeds(&mut data)
                    .map_err(CoreError)?;
                Ok(data.into_pyarray(py).reshape([batch, n])?)
            }
            Some(arr) => {
                self.check_out(&arr, [batch, n])?;
                {
                    let mut rw = arr.try_readwrite().map_err(|_| not_writable())?;
                    let slice = rw.as_slice_mut().map_err(|_| not_writable())?;
                    self.lock()?.read_rotor_speeds(slice).map_err(CoreError)?;
                }
                Ok(arr)
            }
        }
    }

    /// Replaces the vehicles of the trajectories where `mask` (B,) is true by those of
    /// `vehicles` (a vehicle batch of B; the unmasked rows are ignored).
    fn set_vehicles<'py>(
        &self,
        py: Python<'py>,
        mask: PyReadonlyArray1<'py, bool>,
        vehicles: FleetArgs<'py>,
    ) -> PyResult<()> {
        let mask = contiguous(&mask, "mask")?;
        let fleet = vehicles.build()?;
        py.detach(|| -> PyResult<()> {
            Ok(self.lock()?.set_vehicles(mask, &fleet).map_err(CoreError)?)
        })
    }

    /// Canonical q (B, 12), into `out` if given (returned), else a new array. NaN rows for
    /// stopped trajectories.
    #[pyo3(signature = (out=None))]
    fn read_q<'py>(
        &self,
        py: Python<'py>,
        out: Option<Bound<'py, PyArray2<f64>>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        match out {
            None => {
                let mut data = vec![0.0; self.batch * 12];
                self.lock()?.read_q(&mut data).map_err(CoreError)?;
                Ok(data.into_pyarray(py).reshape([self.batch, 12])?)
            }
            Some(arr) => {
                self.check_out(&arr, [self.batch, 12])?;
                {
                    let mut rw = arr.try_readwrite().map_err(|_| not_writable())?;
                    let slice = rw.as_slice_mut().map_err(|_| not_writable())?;
                    self.lock()?.read_q(slice).map_err(CoreError)?;
                }
                Ok(arr)
            }
        }
    }

    /// The body frame (B, 18) per trajectory: `[p (3), v_world (3), R body-to-world row-major
    /// (9), omega_body (3)]` from the native state, into `out` if given (returned), else a new
    /// array. NaN rows for stopped trajectories. The GIL is released but for small batches.
    #[pyo3(signature = (out=None))]
    fn read_frame<'py>(
        &self,
        py: Python<'py>,
        out: Option<Bound<'py, PyArray2<f64>>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (batch, short) = (self.batch, self.batch <= INLINE_WORK);
        let read = |slice: &mut [f64]| -> PyResult<()> {
            let mut run =
                || -> PyResult<()> { Ok(self.lock()?.read_frame(slice).map_err(CoreError)?) };
            if short {
                run()
            } else {
                py.detach(run)
            }
        };
        match out {
            None => {
                let mut data = vec![0.0; batch * FRAME];
                read(&mut data)?;
                Ok(data.into_pyarray(py).reshape([batch, FRAME])?)
            }
            Some(arr) => {
                self.check_out(&arr, [batch, FRAME])?;
                {
                    let mut rw = arr.try_readwrite().map_err(|_| not_writable())?;
                    let slice = rw.as_slice_mut().map_err(|_| not_writable())?;
                    read(slice)?;
                }
                Ok(arr)
            }
        }
    }

    /// Time of every trajectory since its reset (B,), s, into `out` if given.
    #[pyo3(signature = (out=None))]
    fn read_time<'py>(
        &self,
        py: Python<'py>,
        out: Option<Bound<'py, PyArray1<f64>>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        match out {
            None => {
                let mut data = vec![0.0; self.batch];
                self.lock()?.read_time(&mut data).map_err(CoreError)?;
                Ok(data.into_pyarray(py))
            }
            Some(arr) => {
                self.check_out(&arr, [self.batch])?;
                {
                    let mut rw = arr.try_readwrite().map_err(|_| not_writable())?;
                    let slice = rw.as_slice_mut().map_err(|_| not_writable())?;
                    self.lock()?.read_time(slice).map_err(CoreError)?;
                }
                Ok(arr)
            }
        }
    }

    /// `(codes, steps)`: per trajectory 0 ok, 1 singular, 2 non-finite (uint8), and the step
    /// it stopped at (int64, -1 while running).
    fn read_status<'py>(&self, py: Python<'py>) -> PyResult<StatusArrays<'py>> {
        let (mut codes, mut steps) = (vec![0u8; self.batch], vec![0i64; self.batch]);
        self.lock()?
            .read_status(&mut codes, &mut steps)
            .map_err(CoreError)?;
        Ok((codes.into_pyarray(py), steps.into_pyarray(py)))
    }
}

/// A stepper of `sim` from `q0` (B, 12), optionally one vehicle per trajectory, the motor
/// speeds at `t = 0` `rotor_speeds0` (B, n_rotors) and a constant wind per trajectory `wind`
/// (B, 3).
pub fn make(
    sim: &fastrotor_dynamics::Simulator,
    q0: &PyReadonlyArray2<'_, f64>,
    fleet: Option<Vec<fastrotor_dynamics::Vehicle>>,
    rotor_speeds0: Option<&PyReadonlyArray2<'_, f64>>,
    wind: Option<&PyReadonlyArray2<'_, f64>>,
) -> CoreResult<PyStepper> {
    let x0: Vec<State> = states(q0, "q0")?;
    let u0 = rotor_speeds0
        .map(|a| contiguous(a, "rotor_speeds0"))
        .transpose()?;
    let winds: Vec<[f64; 3]> = match wind {
        None => Vec::new(),
        Some(w) => {
            if w.shape()[1] != 3 {
                return Err(Error::shape(
                    "wind",
                    format!("(3,) or ({}, 3)", x0.len()),
                    format!("{:?}", w.shape()),
                )
                .into());
            }
            contiguous(w, "wind")?
                .chunks_exact(3)
                .map(|r| [r[0], r[1], r[2]])
                .collect()
        }
    };
    Ok(PyStepper::new(sim.stepper_with(
        &x0,
        fleet.as_deref(),
        u0,
        &winds,
    )?))
}
