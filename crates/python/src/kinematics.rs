//! Euler-sequence kinematics for Python: `R(eta)`, `W(eta)`, `dW/deta`, the singularity
//! distance and the Coriolis term, vectorized over a leading axis.

use fastrotor_dynamics::models::lagrange::coriolis as core_coriolis;
use fastrotor_dynamics::nalgebra::{Matrix3, Vector3};
use fastrotor_dynamics::{Error, EulerSequence};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArray1,
    PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::errors::{contiguous, CoreError, CoreResult};

fn vectors(a: &PyReadonlyArray2<'_, f64>, name: &str) -> CoreResult<Vec<Vector3<f64>>> {
    if a.shape()[1] != 3 {
        return Err(Error::shape(name, "(..., 3)", format!("{:?}", a.shape())).into());
    }
    let s = contiguous(a, name)?;
    Ok(s.chunks_exact(3).map(Vector3::from_column_slice).collect())
}

fn sequence(s: &str) -> CoreResult<EulerSequence> {
    Ok(s.parse()?)
}

/// Evaluates `per_eta` (returning `K` matrices) at every row of `eta` (M, 3) and returns them
/// row-major with shape `(M, 3, 3)` (`K = 1`) or `(M, K, 3, 3)`.
fn matrices<'py, const K: usize>(
    py: Python<'py>,
    eta: &PyReadonlyArray2<'py, f64>,
    sequence: &str,
    per_eta: impl Fn(EulerSequence, &Vector3<f64>) -> [Matrix3<f64>; K],
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let seq = self::sequence(sequence)?;
    let e = vectors(eta, "eta")?;
    let mut out = Vec::with_capacity(e.len() * K * 9);
    for x in &e {
        for m in per_eta(seq, x) {
            out.extend(m.transpose().iter());
        }
    }
    let shape = if K == 1 {
        vec![e.len(), 3, 3]
    } else {
        vec![e.len(), K, 3, 3]
    };
    out.into_pyarray(py).reshape(shape)
}

/// `R(eta)` for `eta` (M, 3) -> (M, 3, 3).
#[pyfunction]
pub fn rotation_matrix<'py>(
    py: Python<'py>,
    eta: PyReadonlyArray2<'py, f64>,
    sequence: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    matrices(py, &eta, sequence, |seq, x| [seq.rotation(x)])
}

/// `W(eta)` for `eta` (M, 3) -> (M, 3, 3).
#[pyfunction]
pub fn w_matrix<'py>(
    py: Python<'py>,
    eta: PyReadonlyArray2<'py, f64>,
    sequence: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    matrices(py, &eta, sequence, |seq, x| [seq.w_matrix(x)])
}

/// `dW/deta_k` for `eta` (M, 3) -> (M, 3, 3, 3), index `[m, k]` is `dW/deta_{k+1}`.
#[pyfunction]
pub fn w_partials<'py>(
    py: Python<'py>,
    eta: PyReadonlyArray2<'py, f64>,
    sequence: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    matrices(py, &eta, sequence, |seq, x| seq.w_partials(x))
}

/// Distance of the middle angle from its singular value, rad: `eta` (M, 3) -> (M,).
#[pyfunction]
pub fn singularity_distance<'py>(
    py: Python<'py>,
    eta: PyReadonlyArray2<'py, f64>,
    sequence: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let seq = self::sequence(sequence)?;
    let e = vectors(&eta, "eta")?;
    Ok(e.iter()
        .map(|x| seq.singularity_distance(x))
        .collect::<Vec<_>>()
        .into_pyarray(py))
}

/// `C(eta, eta_dot) eta_dot` for inertia `J` (9,) row-major: (M, 3), (M, 3) -> (M, 3).
#[pyfunction]
pub fn coriolis<'py>(
    py: Python<'py>,
    eta: PyReadonlyArray2<'py, f64>,
    eta_dot: PyReadonlyArray2<'py, f64>,
    inertia: PyReadonlyArray1<'py, f64>,
    sequence: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let seq = self::sequence(sequence)?;
    let e = vectors(&eta, "eta")?;
    let ed = vectors(&eta_dot, "eta_dot")?;
    if e.len() != ed.len() {
        return Err(CoreError(Error::shape(
            "eta_dot",
            format!("({}, 3) like eta", e.len()),
            format!("{:?}", eta_dot.shape()),
        ))
        .into());
    }
    let j = crate::vehicle::inertia_matrix(&inertia)?;
    let mut out = Vec::with_capacity(e.len() * 3);
    for (x, xd) in e.iter().zip(&ed) {
        out.extend(core_coriolis(seq, &j, x, xd).iter());
    }
    out.into_pyarray(py).reshape([e.len(), 3])
}
