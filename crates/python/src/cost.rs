//! `fastrotor._core.rollout_cost`: a batch rollout that returns one quadratic tracking cost
//! per trajectory (`fastrotor_dynamics::rollout::QuadraticCost`), nothing stored; see
//! `fastrotor.QuadraticCost` and `Simulator.rollout(..., cost=)` for the public API.

use fastrotor_dynamics::rollout::{QuadraticCost, Weights};
use fastrotor_dynamics::{Error, HeldSpeeds, Shared, Sinusoid};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::convert::{contiguous, held_batch, states};
use crate::errors::CoreError;
use crate::interrupt::interruptible;
use crate::simulator::{failures, Failures, PySimulator};
use crate::vehicle::FleetArgs;

/// What a cost rollout returns in the core: costs, final states, outcomes.
type CoreCosts =
    fastrotor_dynamics::Result<(Vec<f64>, Vec<f64>, Vec<fastrotor_dynamics::Result<()>>)>;

/// A cost rollout on a simulator (with or without a cancellation token).
type CostFn<'a> = dyn Fn(&fastrotor_dynamics::Simulator) -> CoreCosts + Sync + 'a;

/// Costs (B,), final states (B, 12) and failures.
type CostRollout<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Failures,
);

fn square(a: &PyReadonlyArray2<'_, f64>, name: &str) -> PyResult<Weights> {
    let [r, c] = [a.shape()[0], a.shape()[1]];
    if r != c {
        return Err(CoreError(Error::shape(
            name,
            "a square (n, n) array",
            format!("({r}, {c})"),
        ))
        .into());
    }
    Ok(Weights::new(name, r, contiguous(a, name)?.to_vec()).map_err(CoreError)?)
}

/// A cost rollout of `sim` from `q0` (B, 12) under exactly one of `u_held` (B, N, n),
/// `u_shared` (N, n) or `u_sine` (offset, amplitude, omega, phase; with `steps`):
/// `q` (12, 12), `q_final` (12, 12), `r` (n, n), `reference` (1 or N + 1, 12), `u_ref` (n,).
#[pyfunction]
#[pyo3(signature = (sim, q0, q, q_final, r, reference, u_ref, u_held=None, u_shared=None, u_sine=None, steps=None, threads=None, vehicles=None))]
#[allow(clippy::too_many_arguments)]
pub fn rollout_cost<'py>(
    py: Python<'py>,
    sim: PyRef<'py, PySimulator>,
    q0: PyReadonlyArray2<'py, f64>,
    q: PyReadonlyArray2<'py, f64>,
    q_final: PyReadonlyArray2<'py, f64>,
    r: PyReadonlyArray2<'py, f64>,
    reference: PyReadonlyArray2<'py, f64>,
    u_ref: PyReadonlyArray1<'py, f64>,
    u_held: Option<PyReadonlyArray3<'py, f64>>,
    u_shared: Option<PyReadonlyArray2<'py, f64>>,
    u_sine: Option<[Vec<f64>; 4]>,
    steps: Option<usize>,
    threads: Option<usize>,
    vehicles: Option<FleetArgs<'py>>,
) -> PyResult<CostRollout<'py>> {
    let x0 = states(&q0, "q0")?;
    let batch = x0.len();
    if reference.shape()[1] != 12 {
        return Err(CoreError(Error::shape(
            "reference",
            "(12,) or (N + 1, 12)",
            format!("{:?}", reference.shape()),
        ))
        .into());
    }
    let cost = QuadraticCost::new(
        square(&q, "Q")?,
        square(&q_final, "Q_final")?,
        square(&r, "R")?,
        contiguous(&reference, "reference")?.to_vec(),
        contiguous(&u_ref, "u_ref")?.to_vec(),
    )
    .map_err(CoreError)?;
    let fleet = vehicles.map(|v| v.build()).transpose()?;
    let inner = &sim.inner;
    let n = inner.mixer().n_rotors();
    let run = |steps: usize, go: &CostFn<'_>| -> PyResult<CostRollout<'py>> {
        let (costs, last, outcomes) =
            interruptible(py, batch.saturating_mul(steps), |cancel| match cancel {
                None => go(inner),
                Some(c) => go(&inner.clone().with_cancel(c)),
            })?
            .map_err(CoreError)?;
        Ok((
            costs.into_pyarray(py),
            last.into_pyarray(py).reshape([batch, 12])?,
            failures(py, outcomes),
        ))
    };
    let fleet = fleet.as_deref();
    match (u_held, u_shared, u_sine) {
        (Some(u), None, None) => {
            let steps = u.shape()[1];
            let inputs = held_batch(&u, "u")?;
            run(steps, &|s| {
                s.rollout_batch_cost(&x0, &inputs, steps, &cost, threads, fleet)
            })
        }
        (None, Some(u), None) => {
            let steps = u.shape()[0];
            let input = HeldSpeeds::new(contiguous(&u, "u")?, u.shape()[1]).map_err(CoreError)?;
            let inputs = Shared(input);
            run(steps, &|s| {
                s.rollout_batch_cost(&x0, &inputs, steps, &cost, threads, fleet)
            })
        }
        (None, None, Some([offset, amplitude, omega, phase])) => {
            let steps = steps.ok_or_else(|| {
                CoreError(Error::invalid(
                    "steps",
                    "an integer >= 0 with a sinusoid",
                    "None",
                ))
            })?;
            let input = Sinusoid::new(offset, amplitude, omega, phase).map_err(CoreError)?;
            let inputs = Shared(input);
            run(steps, &|s| {
                s.rollout_batch_cost(&x0, &inputs, steps, &cost, threads, fleet)
            })
        }
        _ => Err(CoreError(Error::invalid(
            "u",
            format!("exactly one input: held (B, N, {n}), shared (N, {n}) or a sinusoid"),
            "none or several",
        ))
        .into()),
    }
}
