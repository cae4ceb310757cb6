//! `fastrotor._core` control: closed-loop rollouts on the Rust plants (batched, GIL released),
//! a controller session for external plants (the MuJoCo plant), allocation, references, the
//! torque inversions and the margin search. Conversion only; the controller lives in
//! `fastrotor_dynamics::control`, the public API in `python/fastrotor/control.py`.

use fastrotor_dynamics::control::{
    self as core, ClosedLoop, ClosedLoopConfig, Compensation, Controller, ControllerConfig,
    Criterion, GainScaling, Gains, MarginResult, MarginSearch, Outcome, Pid, RefSample, Reference,
    Session, SpeedLimits, Status, Summary, Trajectory, YawMode,
};
use fastrotor_dynamics::models::lagrange::LagrangeTerms;
use fastrotor_dynamics::nalgebra::Vector3;
use fastrotor_dynamics::{Error, EulerSequence, ModelOptions, State};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{contiguous, CoreError, CoreResult};
use crate::vehicle::VehicleParts;

/// A (M, k) float array with a (M,) companion array.
type ArrayPair<'py, T> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<T>>);

fn contiguous2<'a>(
    a: &'a PyReadonlyArray2<'_, f64>,
    name: &str,
    cols: usize,
) -> CoreResult<&'a [f64]> {
    if a.shape()[1] != cols {
        return Err(Error::shape(name, format!("(N, {cols})"), format!("{:?}", a.shape())).into());
    }
    contiguous(a, name)
}

fn vec3(v: &[f64], name: &str) -> CoreResult<Vector3<f64>> {
    if v.len() != 3 {
        return Err(Error::shape(name, "(3,)", format!("({},)", v.len())).into());
    }
    Ok(Vector3::from_column_slice(v))
}

fn state(q: &PyReadonlyArray1<'_, f64>, name: &str) -> CoreResult<State> {
    let s = contiguous(q, name)?;
    if s.len() != 12 {
        return Err(Error::shape(name, "(12,)", format!("({},)", s.len())).into());
    }
    Ok(State::from_column_slice(s))
}

/// Gains from 18 numbers: position kp, ki, kd, then attitude kp, ki, kd (3 each).
fn gains_of(g: &[f64], name: &str) -> CoreResult<Gains> {
    if g.len() != 18 {
        return Err(
            Error::shape(name, "(2, 3, 3) = 18 values", format!("{} values", g.len())).into(),
        );
    }
    let v = |k: usize| Vector3::from_column_slice(&g[3 * k..3 * k + 3]);
    let gains = Gains {
        position: Pid {
            kp: v(0),
            ki: v(1),
            kd: v(2),
        },
        attitude: Pid {
            kp: v(3),
            ki: v(4),
            kd: v(5),
        },
    };
    gains.validate()?;
    Ok(gains)
}

/// The controller settings, as the Python side sends them.
#[derive(FromPyObject)]
pub struct ControllerArgs {
    #[pyo3(item)]
    compensation: String,
    #[pyo3(item)]
    u_min: f64,
    #[pyo3(item)]
    u_max: f64,
    #[pyo3(item)]
    max_tilt: f64,
    #[pyo3(item)]
    gyroscopic: bool,
    #[pyo3(item)]
    anti_windup: bool,
}

impl ControllerArgs {
    fn build(&self) -> CoreResult<ControllerConfig> {
        Ok(ControllerConfig {
            compensation: self.compensation.parse::<Compensation>()?,
            speed_limits: SpeedLimits::new(self.u_min, self.u_max)?,
            max_tilt: self.max_tilt,
            gyroscopic: self.gyroscopic,
            anti_windup: self.anti_windup,
        })
    }
}

/// The stability criterion, as the Python side sends it.
#[derive(FromPyObject)]
pub struct CriterionArgs {
    #[pyo3(item)]
    max_attitude_error: f64,
    #[pyo3(item)]
    stop_on_violation: bool,
    #[pyo3(item)]
    singularity_tolerance: f64,
    #[pyo3(item)]
    saturation_after_transient: bool,
}

impl CriterionArgs {
    fn build(&self) -> Criterion {
        Criterion {
            max_attitude_error: self.max_attitude_error,
            stop_on_violation: self.stop_on_violation,
            singularity_tolerance: self.singularity_tolerance,
            saturation_after_transient: self.saturation_after_transient,
        }
    }
}

fn item<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)?.ok_or_else(|| {
        pyo3::exceptions::PyValueError::new_err(format!("reference is missing the key {key:?}"))
    })
}

fn f64_of(d: &Bound<'_, PyDict>, key: &str) -> PyResult<f64> {
    item(d, key)?.extract()
}

fn v3_of(d: &Bound<'_, PyDict>, key: &str) -> PyResult<Vector3<f64>> {
    let v: Vec<f64> = item(d, key)?.extract()?;
    Ok(vec3(&v, key)?)
}

/// A reference from its dict (`kind`: `hover`, `step`, `helix`, `sampled`; see control.py).
fn trajectory(spec: &Bound<'_, PyDict>) -> PyResult<Trajectory> {
    let kind: String = item(spec, "kind")?.extract()?;
    let t = match kind.as_str() {
        "hover" => Trajectory::Hover(core::Hover {
            position: v3_of(spec, "position")?,
            yaw: f64_of(spec, "yaw")?,
        }),
        "step" => Trajectory::Step(core::Step {
            start: v3_of(spec, "start")?,
            end: v3_of(spec, "end")?,
            time: f64_of(spec, "time")?,
            yaw_start: f64_of(spec, "yaw_start")?,
            yaw_end: f64_of(spec, "yaw_end")?,
        }),
        "helix" => {
            let mode: String = item(spec, "yaw_mode")?.extract()?;
            let yaw = match mode.as_str() {
                "held" => YawMode::Held(f64_of(spec, "yaw")?),
                "tangent" => YawMode::Tangent,
                other => {
                    return Err(CoreError(Error::invalid(
                        "yaw",
                        "'held' or 'tangent'",
                        format!("{other:?}"),
                    ))
                    .into())
                }
            };
            Trajectory::Helix(core::Helix {
                start: v3_of(spec, "start")?,
                radius: f64_of(spec, "radius")?,
                rate: f64_of(spec, "rate")?,
                climb: f64_of(spec, "climb")?,
                yaw,
            })
        }
        "sampled" => {
            let arr = |key: &str, cols: usize| -> PyResult<Vec<f64>> {
                let a: PyReadonlyArray2<'_, f64> = item(spec, key)?.extract()?;
                Ok(contiguous2(&a, key, cols)?.to_vec())
            };
            let p = arr("p", 3)?;
            let n = p.len() / 3;
            let fields3: Vec<Vec<f64>> = ["v", "a", "jerk", "snap"]
                .iter()
                .map(|k| arr(k, 3))
                .collect::<PyResult<_>>()?;
            let fields1: Vec<Vec<f64>> = ["yaw", "yaw_rate", "yaw_acc"]
                .iter()
                .map(|k| arr(k, 1))
                .collect::<PyResult<_>>()?;
            for (k, f) in ["v", "a", "jerk", "snap"].iter().zip(&fields3) {
                if f.len() != 3 * n {
                    return Err(CoreError(Error::shape(
                        *k,
                        format!("({n}, 3) like p"),
                        format!("{} values", f.len()),
                    ))
                    .into());
                }
            }
            for (k, f) in ["yaw", "yaw_rate", "yaw_acc"].iter().zip(&fields1) {
                if f.len() != n {
                    return Err(CoreError(Error::shape(
                        *k,
                        format!("({n},) like p"),
                        format!("{} values", f.len()),
                    ))
                    .into());
                }
            }
            let at = |f: &Vec<f64>, i: usize| Vector3::from_column_slice(&f[3 * i..3 * i + 3]);
            let samples = (0..n)
                .map(|i| RefSample {
                    p: at(&p, i),
                    v: at(&fields3[0], i),
                    a: at(&fields3[1], i),
                    jerk: at(&fields3[2], i),
                    snap: at(&fields3[3], i),
                    yaw: fields1[0][i],
                    yaw_rate: fields1[1][i],
                    yaw_acc: fields1[2][i],
                })
                .collect();
            Trajectory::Sampled(
                core::Sampled::new(f64_of(spec, "t0")?, f64_of(spec, "dt")?, samples)
                    .map_err(CoreError)?,
            )
        }
        other => {
            return Err(CoreError(Error::invalid(
                "reference",
                "a Hover, Step, Helix or SampledTrajectory",
                format!("kind {other:?}"),
            ))
            .into())
        }
    };
    t.validate().map_err(CoreError)?;
    Ok(t)
}

fn status_dict<'py>(py: Python<'py>, st: &Status) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("status", st.name())?;
    d.set_item("stable", st.is_stable())?;
    d.set_item("time", st.time())?;
    Ok(d)
}

fn summary_dict<'py>(py: Python<'py>, s: &Summary) -> PyResult<Bound<'py, PyDict>> {
    let d = status_dict(py, &s.status)?;
    d.set_item("max_attitude_error", s.max_attitude_error)?;
    d.set_item("position_rmse", s.position_rmse)?;
    d.set_item("attitude_rmse", s.attitude_rmse)?;
    d.set_item("saturated_samples", s.saturated_samples)?;
    d.set_item("control_samples", s.control_samples)?;
    d.set_item("rmse_samples", s.rmse_samples)?;
    Ok(d)
}

fn records_dict<'py>(py: Python<'py>, r: &core::Records) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let rows = r.rows;
    let two = |v: &Vec<f64>, cols: usize| v.clone().into_pyarray(py).reshape([rows, cols]);
    d.set_item("t", r.t.clone().into_pyarray(py))?;
    d.set_item("q", two(&r.q, 12)?)?;
    d.set_item("p_ref", two(&r.p_ref, 3)?)?;
    d.set_item("eta_ref", two(&r.eta_ref, 3)?)?;
    d.set_item("attitude_error", two(&r.attitude_error, 3)?)?;
    d.set_item("u", two(&r.u, r.n_rotors)?)?;
    d.set_item("saturated", r.saturated.clone().into_pyarray(py))?;
    Ok(d)
}

fn outcome_dict<'py>(py: Python<'py>, o: &Outcome) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("summary", summary_dict(py, &o.summary)?)?;
    match &o.records {
        Some(r) => d.set_item("records", records_dict(py, r)?)?,
        None => d.set_item("records", py.None())?,
    }
    Ok(d)
}

/// `MarginSearch` from a dict (`start`, `growth`, `max_scale`, `min_scale`, `rel_tol`, `points`).
#[derive(FromPyObject)]
pub struct SearchArgs {
    #[pyo3(item)]
    start: f64,
    #[pyo3(item)]
    growth: f64,
    #[pyo3(item)]
    max_scale: f64,
    #[pyo3(item)]
    min_scale: f64,
    #[pyo3(item)]
    rel_tol: f64,
    #[pyo3(item)]
    points: usize,
}

impl SearchArgs {
    fn build(&self) -> MarginSearch {
        MarginSearch {
            start: self.start,
            growth: self.growth,
            max_scale: self.max_scale,
            min_scale: self.min_scale,
            rel_tol: self.rel_tol,
            points: self.points,
        }
    }
}

fn margin_dict<'py>(py: Python<'py>, m: &MarginResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("margin", m.margin)?;
    d.set_item("unstable", m.unstable)?;
    d.set_item("evaluations", m.evaluations)?;
    d.set_item("batches", m.batches)?;
    d.set_item("monotone", m.monotone)?;
    Ok(d)
}

/// Closed loops on a Rust plant (see `fastrotor.control.ClosedLoop`).
#[pyclass(frozen, module = "fastrotor._core", name = "ClosedLoop")]
pub struct PyClosedLoop {
    inner: ClosedLoop,
}

#[pymethods]
impl PyClosedLoop {
    #[new]
    #[pyo3(signature = (vehicle, plant, scheme, dt, sequence, gyroscopic, control_every, transient, controller, criterion))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        vehicle: VehicleParts<'_>,
        plant: &str,
        scheme: &str,
        dt: f64,
        sequence: &str,
        gyroscopic: bool,
        control_every: usize,
        transient: f64,
        controller: ControllerArgs,
        criterion: CriterionArgs,
    ) -> PyResult<Self> {
        let build = || -> CoreResult<ClosedLoop> {
            let config = ClosedLoopConfig {
                plant: plant.parse()?,
                scheme: scheme.parse()?,
                dt,
                options: ModelOptions {
                    sequence: sequence.parse()?,
                    gyroscopic,
                    rotor_acceleration: false,
                },
                control_every,
                transient,
                criterion: criterion.build(),
            };
            Ok(ClosedLoop::new(
                &vehicle.build()?,
                config,
                controller.build()?,
            )?)
        };
        Ok(Self { inner: build()? })
    }

    /// The control period, s.
    #[getter]
    fn period(&self) -> f64 {
        self.inner.config().period()
    }

    /// One trajectory: `q0` (12,), `gains` (18,) -> {"summary", "records"}.
    #[pyo3(signature = (q0, reference, gains, steps, record_every=None))]
    fn run<'py>(
        &self,
        py: Python<'py>,
        q0: PyReadonlyArray1<'py, f64>,
        reference: &Bound<'py, PyDict>,
        gains: PyReadonlyArray1<'py, f64>,
        steps: usize,
        record_every: Option<usize>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let x0 = state(&q0, "q0")?;
        let reference = trajectory(reference)?;
        let g = gains_of(contiguous(&gains, "gains")?, "gains")?;
        let out = py
            .detach(|| self.inner.run(&x0, &reference, &g, steps, record_every))
            .map_err(CoreError)?;
        outcome_dict(py, &out)
    }

    /// A batch, one gain set per trajectory: `gains` (B, 18) -> list of {"summary", "records"}.
    #[pyo3(signature = (q0, reference, gains, steps, record_every=None, threads=None))]
    #[allow(clippy::too_many_arguments)]
    fn run_batch<'py>(
        &self,
        py: Python<'py>,
        q0: PyReadonlyArray1<'py, f64>,
        reference: &Bound<'py, PyDict>,
        gains: PyReadonlyArray2<'py, f64>,
        steps: usize,
        record_every: Option<usize>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyList>> {
        let x0 = state(&q0, "q0")?;
        let reference = trajectory(reference)?;
        let flat = contiguous2(&gains, "gains", 18)?;
        let gs: Vec<Gains> = flat
            .chunks_exact(18)
            .enumerate()
            .map(|(b, g)| gains_of(g, &format!("gains[{b}]")))
            .collect::<CoreResult<_>>()?;
        let outs = py
            .detach(|| {
                self.inner
                    .run_batch(&x0, &reference, &gs, steps, record_every, threads)
            })
            .map_err(CoreError)?;
        let list = PyList::empty(py);
        for o in &outs {
            list.append(outcome_dict(py, o)?)?;
        }
        Ok(list)
    }

    /// The stability margin of `scaling` (`"attitude"` or `"ki"`) about `gains` (18,).
    #[pyo3(signature = (q0, reference, gains, scaling, steps, search, threads=None))]
    #[allow(clippy::too_many_arguments)]
    fn margin<'py>(
        &self,
        py: Python<'py>,
        q0: PyReadonlyArray1<'py, f64>,
        reference: &Bound<'py, PyDict>,
        gains: PyReadonlyArray1<'py, f64>,
        scaling: &str,
        steps: usize,
        search: SearchArgs,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let x0 = state(&q0, "q0")?;
        let reference = trajectory(reference)?;
        let g = gains_of(contiguous(&gains, "gains")?, "gains")?;
        let sc: GainScaling = scaling.parse().map_err(CoreError)?;
        let search = search.build();
        let m = py
            .detach(|| {
                self.inner
                    .stability_margin(&x0, &reference, &g, sc, steps, &search, threads)
            })
            .map_err(CoreError)?;
        margin_dict(py, &m)
    }
}

/// The controller side of one closed-loop trajectory on an external plant
/// (see `fastrotor.control.ControlSession`).
#[pyclass(module = "fastrotor._core", name = "ControlSession")]
pub struct PySession {
    controller: Controller,
    reference: Trajectory,
    session: Session,
}

#[pymethods]
impl PySession {
    #[new]
    #[pyo3(signature = (vehicle, sequence, controller, criterion, reference, gains, q0, period, transient, record_every, record_rows))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        vehicle: VehicleParts<'_>,
        sequence: &str,
        controller: ControllerArgs,
        criterion: CriterionArgs,
        reference: &Bound<'_, PyDict>,
        gains: PyReadonlyArray1<'_, f64>,
        q0: PyReadonlyArray1<'_, f64>,
        period: f64,
        transient: f64,
        record_every: usize,
        record_rows: usize,
    ) -> PyResult<Self> {
        let reference = trajectory(reference)?;
        let x0 = state(&q0, "q0")?;
        let g = gains_of(contiguous(&gains, "gains")?, "gains")?;
        let seq: EulerSequence = sequence.parse().map_err(CoreError)?;
        let controller =
            Controller::new(&vehicle.build()?, seq, controller.build()?).map_err(CoreError)?;
        let session = Session::new(
            &controller,
            g,
            &x0,
            period,
            transient,
            criterion.build(),
            (record_every, record_rows),
        )
        .map_err(CoreError)?;
        Ok(Self {
            controller,
            reference,
            session,
        })
    }

    /// One update from the plant state `q` (12,): the rotor speeds (n,) to hold, rad/s.
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        q: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = state(&q, "q")?;
        let u = self.session.update(&self.controller, &self.reference, &x);
        Ok(u.to_vec().into_pyarray(py))
    }

    /// Marks the trajectory non-finite at `time` (s), e.g. when the plant failed.
    fn fail_non_finite(&mut self, time: f64) {
        self.session.fail_non_finite(time);
    }

    /// Time of the next update, s.
    #[getter]
    fn time(&self) -> f64 {
        self.session.time()
    }

    /// True once the trajectory must stop.
    #[getter]
    fn stopped(&self) -> bool {
        self.session.stopped()
    }

    /// {"summary", "records"} so far.
    fn outcome<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("summary", summary_dict(py, &self.session.summary())?)?;
        match self.session.records() {
            Some(r) => d.set_item("records", records_dict(py, r)?)?,
            None => d.set_item("records", py.None())?,
        }
        Ok(d)
    }
}

/// Rotor speeds for thrust `thrust` (M,) and rotor moments `torque` (M, 3):
/// -> (speeds (M, n), saturated rotors (M,)).
#[pyfunction]
pub fn allocate<'py>(
    py: Python<'py>,
    vehicle: VehicleParts<'py>,
    u_min: f64,
    u_max: f64,
    thrust: PyReadonlyArray1<'py, f64>,
    torque: PyReadonlyArray2<'py, f64>,
) -> PyResult<ArrayPair<'py, f64>> {
    let v = vehicle.build()?;
    let alloc = core::Allocator::new(&v, SpeedLimits::new(u_min, u_max).map_err(CoreError)?)
        .map_err(CoreError)?;
    let t = contiguous(&thrust, "thrust")?;
    let m = contiguous2(&torque, "torque", 3)?;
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
/// inertia (9,) row-major -> (M, 3).
#[pyfunction]
pub fn attitude_torque<'py>(
    py: Python<'py>,
    compensation: &str,
    inertia: PyReadonlyArray1<'py, f64>,
    eta: PyReadonlyArray2<'py, f64>,
    eta_dot: PyReadonlyArray2<'py, f64>,
    eta_ddot_cmd: PyReadonlyArray2<'py, f64>,
    sequence: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let comp: Compensation = compensation.parse().map_err(CoreError)?;
    let seq: EulerSequence = sequence.parse().map_err(CoreError)?;
    let j = crate::vehicle::inertia_matrix(&inertia)?;
    let e = contiguous2(&eta, "eta", 3)?;
    let ed = contiguous2(&eta_dot, "eta_dot", 3)?;
    let a = contiguous2(&eta_ddot_cmd, "eta_ddot_cmd", 3)?;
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

/// Samples of a reference at times `t` (M,): dict of p, v, a, jerk, snap (M, 3) and yaw,
/// yaw_rate, yaw_acc (M,).
#[pyfunction]
pub fn reference_sample<'py>(
    py: Python<'py>,
    reference: &Bound<'py, PyDict>,
    t: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let r = trajectory(reference)?;
    let ts = contiguous(&t, "t")?;
    let s: Vec<RefSample> = ts.iter().map(|&ti| r.sample(ti)).collect();
    let m = s.len();
    let d = PyDict::new(py);
    let three = |f: fn(&RefSample) -> Vector3<f64>| {
        s.iter()
            .flat_map(|x| f(x).iter().copied().collect::<Vec<_>>())
            .collect::<Vec<f64>>()
    };
    d.set_item("p", three(|x| x.p).into_pyarray(py).reshape([m, 3])?)?;
    d.set_item("v", three(|x| x.v).into_pyarray(py).reshape([m, 3])?)?;
    d.set_item("a", three(|x| x.a).into_pyarray(py).reshape([m, 3])?)?;
    d.set_item("jerk", three(|x| x.jerk).into_pyarray(py).reshape([m, 3])?)?;
    d.set_item("snap", three(|x| x.snap).into_pyarray(py).reshape([m, 3])?)?;
    d.set_item(
        "yaw",
        s.iter().map(|x| x.yaw).collect::<Vec<_>>().into_pyarray(py),
    )?;
    d.set_item(
        "yaw_rate",
        s.iter()
            .map(|x| x.yaw_rate)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    d.set_item(
        "yaw_acc",
        s.iter()
            .map(|x| x.yaw_acc)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    Ok(d)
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
    let f = contiguous2(&force, "force", 3)?;
    let y = contiguous(&yaw, "yaw")?;
    let h = vec3(contiguous(&hint, "hint")?, "hint")?;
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
        let (e, l) = core::desired_attitude(
            seq,
            &Vector3::from_column_slice(&f[3 * i..3 * i + 3]),
            *yi,
            max_tilt,
            &h,
        );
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
    vehicle: VehicleParts<'py>,
    sequence: &str,
    max_tilt: f64,
    reference: &Bound<'py, PyDict>,
    t: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let v = vehicle.build()?;
    let seq: EulerSequence = sequence.parse().map_err(CoreError)?;
    let config = ControllerConfig {
        max_tilt,
        ..ControllerConfig::for_vehicle(&v)
    };
    let ctl = Controller::new(&v, seq, config).map_err(CoreError)?;
    let r = trajectory(reference)?;
    Ok(ctl
        .reference_state(&r, t)
        .as_slice()
        .to_vec()
        .into_pyarray(py))
}

/// The margin search of `fastrotor_dynamics::control::search_margin` over a Python callable
/// `evaluate(scales: list[float]) -> list[bool]` (stable at each scale).
#[pyfunction]
pub fn search_margin<'py>(
    py: Python<'py>,
    evaluate: Bound<'py, PyAny>,
    search: SearchArgs,
) -> PyResult<Bound<'py, PyDict>> {
    let m = core::search_margin(
        &search.build(),
        |scales: &[f64]| -> Result<Vec<bool>, SearchError> {
            evaluate
                .call1((scales.to_vec(),))
                .and_then(|r| r.extract())
                .map_err(SearchError::Py)
        },
    )?;
    margin_dict(py, &m)
}

/// The margin search's error: a core error or a Python exception raised by `evaluate`.
enum SearchError {
    Core(Error),
    Py(PyErr),
}

impl From<Error> for SearchError {
    fn from(e: Error) -> Self {
        Self::Core(e)
    }
}

impl From<SearchError> for PyErr {
    fn from(e: SearchError) -> Self {
        match e {
            SearchError::Core(e) => CoreError(e).into(),
            SearchError::Py(e) => e,
        }
    }
}
