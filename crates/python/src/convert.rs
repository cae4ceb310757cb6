//! numpy arrays to core values: shapes checked, errors naming the argument.

use fastrotor_dynamics::nalgebra::Vector3;
use fastrotor_dynamics::{Error, HeldBatch, State};
use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};

use crate::errors::CoreResult;

/// The data of `a`, or the shape error naming `name` if it is not C-contiguous.
pub fn contiguous<'a, T, D>(
    a: &'a numpy::PyReadonlyArray<'_, T, D>,
    name: &str,
) -> CoreResult<&'a [T]>
where
    T: numpy::Element,
    D: numpy::ndarray::Dimension,
{
    Ok(a.as_slice()
        .map_err(|_| Error::shape(name, "a C-contiguous array", "a non-contiguous array"))?)
}

/// Per-trajectory held speeds `u` `(B, N, n)` in place, their check deferred to the rollout
/// ([`HeldBatch::deferred`]): C-contiguous, or time-major, the `transpose(1, 0, 2)` of a
/// C-contiguous `(N, B, n)` array ([`HeldBatch::time_major`]); any other layout is a shape
/// error (Python copies those into C order first).
pub fn held_batch<'a>(u: &'a PyReadonlyArray3<'_, f64>, name: &str) -> CoreResult<HeldBatch<'a>> {
    let [batch, steps, n] = [u.shape()[0], u.shape()[1], u.shape()[2]];
    if let Ok(data) = u.as_slice() {
        return Ok(HeldBatch::deferred(data, batch, steps, n)?);
    }
    match u.as_array().permuted_axes([1, 0, 2]).to_slice() {
        Some(data) => Ok(HeldBatch::time_major(data, batch, steps, n)?),
        None => Err(Error::shape(
            name,
            "a C-contiguous (B, N, n) array, or the transpose(1, 0, 2) of a C-contiguous (N, B, n) one",
            "another layout",
        )
        .into()),
    }
}

/// The rows of a C-contiguous `(M, cols)` array, flat.
pub fn rows<'a>(
    a: &'a PyReadonlyArray2<'_, f64>,
    name: &str,
    cols: usize,
) -> CoreResult<&'a [f64]> {
    if a.shape()[1] != cols {
        return Err(Error::shape(name, format!("(M, {cols})"), format!("{:?}", a.shape())).into());
    }
    contiguous(a, name)
}

/// The 3-vectors of an `(M, 3)` array.
pub fn vectors(a: &PyReadonlyArray2<'_, f64>, name: &str) -> CoreResult<Vec<Vector3<f64>>> {
    Ok(rows(a, name, 3)?
        .chunks_exact(3)
        .map(Vector3::from_column_slice)
        .collect())
}

/// The canonical states of an `(M, 12)` array.
pub fn states(q: &PyReadonlyArray2<'_, f64>, name: &str) -> CoreResult<Vec<State>> {
    if q.shape()[1] != 12 {
        return Err(Error::shape(name, "(..., 12)", format!("{:?}", q.shape())).into());
    }
    Ok(contiguous(q, name)?
        .chunks_exact(12)
        .map(State::from_column_slice)
        .collect())
}

/// One canonical state from a `(12,)` array.
pub fn state(q: &PyReadonlyArray1<'_, f64>, name: &str) -> CoreResult<State> {
    let s = contiguous(q, name)?;
    if s.len() != 12 {
        return Err(Error::shape(name, "(12,)", format!("({},)", s.len())).into());
    }
    Ok(State::from_column_slice(s))
}

/// One 3-vector from a `(3,)` array.
pub fn vector(a: &PyReadonlyArray1<'_, f64>, name: &str) -> CoreResult<Vector3<f64>> {
    let s = contiguous(a, name)?;
    if s.len() != 3 {
        return Err(Error::shape(name, "(3,)", format!("({},)", s.len())).into());
    }
    Ok(Vector3::from_column_slice(s))
}
