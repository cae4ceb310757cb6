//! The controller across the boundary: gains (read from `fastrotor.control.Gains` and its
//! `PID`s), the controller settings ([`PyControllerConfig`]), and the controller's pieces as
//! vectorized functions (allocation, the torque inversions, the desired attitude, the state on
//! a reference).

use fastrotor_dynamics::control::{
    self as core, Allocator, Compensation, Controller, ControllerConfig, Gains, Pid, SpeedLimits,
};
use fastrotor_dynamics::models::lagrange::LagrangeTerms;
use fastrotor_dynamics::nalgebra::Vector3;
use fastrotor_dynamics::{Error, EulerSequence, Vehicle};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::convert::{contiguous, rows, vector};
use crate::errors::{CoreError, CoreResult};
use crate::reference::ReferenceArgs;
use crate::vehicle::{valid_inertia, VehicleArgs};

/// A (M, k) float array with a (M,) companion array.
type ArrayPair<'py, T> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<T>>);

/// The gains of one loop, read from a `fastrotor.control.PID`: (3,) each.
#[derive(FromPyObject)]
pub struct PidArgs {
    kp: [f64; 3],
    ki: [f64; 3],
    kd: [f64; 3],
}

/// The gains of both loops, read from a `fastrotor.control.Gains`.
#[derive(FromPyObject)]
pub struct GainsArgs {
    position: PidArgs,
    attitude: PidArgs,
}

impl PidArgs {
    fn pid(&self) -> Pid {
        Pid {
            kp: self.kp.into(),
            ki: self.ki.into(),
            kd: self.kd.into(),
        }
    }
}

impl GainsArgs {
    /// The validated core gains.
    pub fn build(&self) -> CoreResult<Gains> {
        let gains = Gains {
            position: self.position.pid(),
            attitude: self.attitude.pid(),
        };
        gains.validate()?;
        Ok(gains)
    }
}

/// The controller's settings (the core's `ControllerConfig`) for one vehicle.
#[pyclass(
    frozen,
    from_py_object,
    module = "fastrotor._core",
    name = "ControllerConfig"
)]
#[derive(Clone)]
pub struct PyControllerConfig {
    pub(crate) inner: ControllerConfig,
}

#[pymethods]
impl PyControllerConfig {
    /// `speed_limits` `(u_min, u_max)` rad/s, default `(0, 2 u_hover)` of `vehicle`;
    /// `attitude_hold` `(eta1, eta2, eta3)` rad: the attitude loop alone, holding it (the core's
    /// `ControllerConfig::attitude_hold`; checked when the closed loop is built); `motor_lead`
    /// s: the lead on the command for the vehicle's first-order motor (the core's
    /// `ControllerConfig::motor_lead`; checked against the vehicle when the closed loop is built).
    #[new]
    #[pyo3(signature = (vehicle, *, compensation, speed_limits, max_tilt, gyroscopic, anti_windup, attitude_hold=None, motor_lead=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        vehicle: VehicleArgs<'_>,
        compensation: &str,
        speed_limits: Option<(f64, f64)>,
        max_tilt: f64,
        gyroscopic: bool,
        anti_windup: bool,
        attitude_hold: Option<[f64; 3]>,
        motor_lead: Option<f64>,
    ) -> PyResult<Self> {
        let build = || -> CoreResult<ControllerConfig> {
            let v = vehicle.build()?;
            Ok(ControllerConfig {
                compensation: compensation.parse()?,
                speed_limits: speed_limits_of(&v, speed_limits)?,
                max_tilt,
                gyroscopic,
                anti_windup,
                attitude_hold: attitude_hold.map(Vector3::from),
                motor_lead,
            })
        };
        Ok(Self { inner: build()? })
    }

    /// `"el"`, `"rel"` or `"none"`.
    #[getter]
    fn compensation(&self) -> &'static str {
        self.inner.compensation.name()
    }

    /// `(u_min, u_max)`, rad/s.
    #[getter]
    fn speed_limits(&self) -> (f64, f64) {
        (self.inner.speed_limits.min, self.inner.speed_limits.max)
    }

    /// The held attitude (rad) of the attitude loop alone, or `None` (the cascade).
    #[getter]
    fn attitude_hold(&self) -> Option<[f64; 3]> {
        self.inner.attitude_hold.map(|e| [e.x, e.y, e.z])
    }

    /// The motor lead's time constant (s), or `None` (the allocated speeds are the command).
    #[getter]
    fn motor_lead(&self) -> Option<f64> {
        self.inner.motor_lead
    }
}

/// `limits`, checked, or the vehicle's default `(0, 2 u_hover)`.
fn speed_limits_of(v: &Vehicle, limits: Option<(f64, f64)>) -> CoreResult<SpeedLimits> {
    Ok(match limits {
        Some((min, max)) => SpeedLimits::new(min, max)?,
        None => SpeedLimits::for_vehicle(v),
    })
}

/// Rotor speeds for thrust `thrust` (M,) and rotor moments `torque` (M, 3), within
/// `speed_limits` (default `(0, 2 u_hover)`): -> (speeds (M, n), saturated rotors (M,)).
#[pyfunction]
pub fn allocate<'py>(
    py: Python<'py>,
    vehicle: VehicleArgs<'py>,
    speed_limits: Option<(f64, f64)>,
    thrust: PyReadonlyArray1<'py, f64>,
    torque: PyReadonlyArray2<'py, f64>,
) -> PyResult<ArrayPair<'py, f64>> {
    let v = vehicle.build()?;
    let alloc = Allocator::new(&v, speed_limits_of(&v, speed_limits)?).map_err(CoreError)?;
    let t = contiguous(&thrust, "thrust")?;
    let m = rows(&torque, "torque", 3)?;
    if m.len() != 3 * t.len() {
        return Err(CoreError(Error::shape(
            "torque",
            format!("({}, 3) like thrust", t.len()),
            format!("{:?}", torque.shape()),
        ))
        .into());
    }
    let n = alloc.n_rotors();
    let mut u = vec![0.0; t.len() * n];
    let mut sat = Vec::with_capacity(t.len());
    for (i, ti) in t.iter().enumerate() {
        let mi = Vector3::from_column_slice(&m[3 * i..3 * i + 3]);
        sat.push(alloc.allocate(*ti, &mi, &mut u[i * n..(i + 1) * n]) as f64);
    }
    Ok((
        u.into_pyarray(py).reshape([t.len(), n])?,
        sat.into_pyarray(py),
    ))
}

/// The total body torque each compensation commands: `eta`, `eta_dot`, `eta_ddot_cmd` (M, 3),
/// inertia (3, 3) -> (M, 3).
#[pyfunction]
pub fn attitude_torque<'py>(
    py: Python<'py>,
    compensation: &str,
    inertia: PyReadonlyArray2<'py, f64>,
    eta: PyReadonlyArray2<'py, f64>,
    eta_dot: PyReadonlyArray2<'py, f64>,
    eta_ddot_cmd: PyReadonlyArray2<'py, f64>,
    sequence: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let comp: Compensation = compensation.parse().map_err(CoreError)?;
    let seq: EulerSequence = sequence.parse().map_err(CoreError)?;
    let j = valid_inertia(&inertia)?;
    let e = rows(&eta, "eta", 3)?;
    let ed = rows(&eta_dot, "eta_dot", 3)?;
    let a = rows(&eta_ddot_cmd, "eta_ddot_cmd", 3)?;
    if ed.len() != e.len() || a.len() != e.len() {
        return Err(CoreError(Error::shape(
            "eta_dot",
            "the shape of eta",
            format!("{:?}", eta_dot.shape()),
        ))
        .into());
    }
    let mut out = Vec::with_capacity(e.len());
    for i in 0..e.len() / 3 {
        let v = |s: &[f64]| Vector3::from_column_slice(&s[3 * i..3 * i + 3]);
        let terms = LagrangeTerms::new(seq, &j, &v(e), &v(ed));
        out.extend(core::attitude_torque(comp, &j, &terms, &v(a)).iter());
    }
    out.into_pyarray(py).reshape([e.len() / 3, 3])
}

/// Desired attitudes for rotor forces `force` (M, 3) and headings `yaw` (M,), the branch
/// nearest `hint` (3,) -> (eta (M, 3), tilt limited (M,)).
#[pyfunction]
pub fn desired_attitude<'py>(
    py: Python<'py>,
    force: PyReadonlyArray2<'py, f64>,
    yaw: PyReadonlyArray1<'py, f64>,
    max_tilt: f64,
    hint: PyReadonlyArray1<'py, f64>,
    sequence: &str,
) -> PyResult<ArrayPair<'py, bool>> {
    let seq: EulerSequence = sequence.parse().map_err(CoreError)?;
    let f = rows(&force, "force", 3)?;
    let y = contiguous(&yaw, "yaw")?;
    let h = vector(&hint, "hint")?;
    if f.len() != 3 * y.len() {
        return Err(CoreError(Error::shape(
            "yaw",
            format!("({},) like force", f.len() / 3),
            format!("({},)", y.len()),
        ))
        .into());
    }
    let mut eta = Vec::with_capacity(f.len());
    let mut lim = Vec::with_capacity(y.len());
    for (i, yi) in y.iter().enumerate() {
        let fi = Vector3::from_column_slice(&f[3 * i..3 * i + 3]);
        let (e, l) = core::desired_attitude(seq, &fi, *yi, max_tilt, &h);
        eta.extend(e.iter());
        lim.push(l);
    }
    Ok((
        eta.into_pyarray(py).reshape([y.len(), 3])?,
        lim.into_pyarray(py),
    ))
}

/// The state on `reference` at time `t` (s): position, velocity, the attitude its acceleration
/// and yaw demand and that attitude's rate -> (12,).
#[pyfunction]
pub fn reference_state<'py>(
    py: Python<'py>,
    vehicle: VehicleArgs<'py>,
    sequence: &str,
    max_tilt: f64,
    reference: ReferenceArgs<'py>,
    t: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let build = || -> CoreResult<_> {
        let v = vehicle.build()?;
        let config = ControllerConfig {
            max_tilt,
            ..ControllerConfig::for_vehicle(&v)
        };
        let ctl = Controller::new(&v, sequence.parse()?, config)?;
        let r = reference.build()?;
        Ok(ctl.reference_state(&r, t))
    };
    Ok(build()?.as_slice().to_vec().into_pyarray(py))
}
