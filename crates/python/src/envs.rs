//! `fastrotor._core.EnvKernel`: the per-step arithmetic of the reinforcement-learning
//! environments (`fastrotor_dynamics::envs`) over numpy buffers, for `fastrotor.envs`. Two calls
//! per environment step around the stepper's: `actions` (actions to rotor speeds) before it,
//! `evaluate` (observation, reward, flags) after it. Every array is read or written in place
//! (C-contiguous, of the exact dtype and shape: anything else is a `ValueError` naming the
//! argument); the GIL is released for batches of [`INLINE_ROWS`] rows or more.

use fastrotor_dynamics::envs::{
    self as core, ActionMode, EnvSpec, EnvVehicles, StepInputs, StepOutputs, Task,
};
use fastrotor_dynamics::Error;
use numpy::{Element, PyReadonlyArrayDyn, PyReadwriteArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::CoreError;

/// Batches of fewer rows keep the GIL (releasing and retaking it costs more than their work).
const INLINE_ROWS: usize = 64;

/// The batched action mapping, observation, reward and flags of one environment task.
#[pyclass(frozen, module = "fastrotor._core", name = "EnvKernel")]
pub struct PyEnvKernel {
    spec: EnvSpec,
}

/// A numpy dtype's name for messages.
trait Named: Element {
    const NAME: &'static str;
}
impl Named for f64 {
    const NAME: &'static str = "float64";
}
impl Named for f32 {
    const NAME: &'static str = "float32";
}
impl Named for i64 {
    const NAME: &'static str = "int64";
}
impl Named for bool {
    const NAME: &'static str = "bool";
}

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        s => format!("{s:?}").replace('[', "(").replace(']', ")"),
    }
}

/// What `obj` is, for messages: an array's dtype, shape and flags, else its type.
fn describe(obj: &Bound<'_, PyAny>) -> String {
    let attr = |name: &str| {
        obj.getattr(name)
            .and_then(|a| a.str().map(|s| s.to_string()))
            .ok()
    };
    match (attr("dtype"), attr("shape")) {
        (Some(dtype), Some(shape)) => {
            let flag = |f: &str| {
                obj.getattr("flags")
                    .and_then(|fl| fl.getattr(f))
                    .and_then(|v| v.extract::<bool>())
                    .unwrap_or(false)
            };
            format!(
                "dtype {dtype}, shape {shape}, C-contiguous {}, writable {}",
                flag("c_contiguous"),
                flag("writeable")
            )
        }
        _ => obj
            .get_type()
            .name()
            .map_or_else(|_| "an object".to_string(), |n| n.to_string()),
    }
}

fn bad(obj: &Bound<'_, PyAny>, name: &str, expected: String) -> PyErr {
    CoreError(Error::invalid(name, expected, describe(obj))).into()
}

/// `obj` as a C-contiguous array of `T` of shape `shape`, read in place.
fn read<'py, T: Named>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    shape: &[usize],
) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    let expected = || {
        format!(
            "a C-contiguous {} array of shape {}",
            T::NAME,
            shape_text(shape)
        )
    };
    match obj.extract::<PyReadonlyArrayDyn<'py, T>>() {
        Ok(a) if a.shape() == shape && a.is_c_contiguous() => Ok(a),
        _ => Err(bad(obj, name, expected())),
    }
}

/// `obj` as a writable C-contiguous array of `T` of shape `shape`, written in place.
fn write<'py, T: Named>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    shape: &[usize],
) -> PyResult<PyReadwriteArrayDyn<'py, T>> {
    let expected = || {
        format!(
            "a writable C-contiguous {} array of shape {} not in use elsewhere",
            T::NAME,
            shape_text(shape)
        )
    };
    match obj.extract::<PyReadwriteArrayDyn<'py, T>>() {
        Ok(a) if a.shape() == shape && a.is_c_contiguous() => Ok(a),
        _ => Err(bad(obj, name, expected())),
    }
}

/// The data of a checked C-contiguous array (a ValueError naming it, should it not be).
fn data<T>(r: Result<T, numpy::AsSliceError>, name: &str) -> PyResult<T> {
    r.map_err(|_| {
        CoreError(Error::shape(
            name,
            "a C-contiguous array",
            "a non-contiguous array",
        ))
        .into()
    })
}

/// The actions, float32 or float64.
enum Actions<'py> {
    F32(PyReadonlyArrayDyn<'py, f32>),
    F64(PyReadonlyArrayDyn<'py, f64>),
}

/// Runs `work` with the GIL released for a batch of `rows >= INLINE_ROWS`, else holding it.
fn run<T: Send>(py: Python<'_>, rows: usize, work: impl FnOnce() -> T + Send) -> T {
    if rows >= INLINE_ROWS {
        py.detach(work)
    } else {
        work()
    }
}

#[pymethods]
impl PyEnvKernel {
    /// The kernel of `n_rotors`-rotor vehicles (`motor`: first-order motors, observed),
    /// `action_mode` "rotor_speeds" or "ctbr", `step_time` s per environment step, the box
    /// half-width `box_half_width` m, `max_tilt` rad in (0, pi], `max_episode_steps`, and
    /// exactly one task: `hover` (the set point (3,), m) or `helix` (radius m, rate rad/s,
    /// height m, climb m/s).
    #[new]
    #[pyo3(signature = (*, n_rotors, action_mode, motor, step_time, box_half_width, max_tilt, max_episode_steps, hover=None, helix=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        n_rotors: usize,
        action_mode: &str,
        motor: bool,
        step_time: f64,
        box_half_width: f64,
        max_tilt: f64,
        max_episode_steps: u64,
        hover: Option<[f64; 3]>,
        helix: Option<[f64; 4]>,
    ) -> PyResult<Self> {
        let task = match (hover, helix) {
            (Some(position), None) => Task::Hover { position },
            (None, Some([radius, rate, height, climb])) => Task::Helix {
                radius,
                rate,
                height,
                climb,
            },
            _ => {
                return Err(CoreError(Error::invalid(
                    "task",
                    "exactly one of hover (3,) and helix (4,)",
                    format!("hover {hover:?}, helix {helix:?}"),
                ))
                .into());
            }
        };
        let spec = EnvSpec {
            n_rotors,
            action_mode: ActionMode::from_name(action_mode).map_err(CoreError)?,
            motor,
            task,
            step_time,
            box_half_width,
            max_tilt,
            max_episode_steps,
        };
        spec.validate().map_err(CoreError)?;
        Ok(Self { spec })
    }

    /// Values per action.
    #[getter]
    fn action_size(&self) -> usize {
        self.spec.action_size()
    }

    /// Values per observation.
    #[getter]
    fn obs_size(&self) -> usize {
        self.spec.obs_size()
    }

    /// Rotors per vehicle.
    #[getter]
    fn n_rotors(&self) -> usize {
        self.spec.n_rotors
    }

    /// Rotor speeds (B, n) of `actions` (B, A) float32 or float64 into `speeds`, the clipped
    /// actions into `applied` (B, A) float64; `frame` (B, 18) the current state's (read by
    /// "ctbr"); `hover`, `weight` (B,), `inertia` (B, 3, 3), `alloc_pinv` (B, n, 4) the
    /// vehicles'. B is `hover`'s length.
    #[allow(clippy::too_many_arguments)]
    fn actions<'py>(
        &self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        frame: &Bound<'py, PyAny>,
        hover: &Bound<'py, PyAny>,
        weight: &Bound<'py, PyAny>,
        inertia: &Bound<'py, PyAny>,
        alloc_pinv: &Bound<'py, PyAny>,
        applied: &Bound<'py, PyAny>,
        speeds: &Bound<'py, PyAny>,
    ) -> PyResult<()> {
        let hover = hover_rows(hover)?;
        let b = hover.shape()[0];
        let (n, na) = (self.spec.n_rotors, self.spec.action_size());
        let acts = match actions.extract::<PyReadonlyArrayDyn<'py, f32>>() {
            Ok(a) if a.shape() == [b, na] && a.is_c_contiguous() => Actions::F32(a),
            _ => match read::<f64>(actions, "actions", &[b, na]) {
                Ok(a) => Actions::F64(a),
                Err(_) => {
                    let expected = format!(
                        "a C-contiguous float32 or float64 array of shape ({b}, {na}) (num_envs, action size)"
                    );
                    return Err(bad(actions, "actions", expected));
                }
            },
        };
        let frame = read::<f64>(frame, "frame", &[b, core::FRAME])?;
        let weight = read::<f64>(weight, "weight", &[b])?;
        let inertia = read::<f64>(inertia, "inertia", &[b, 3, 3])?;
        let alloc_pinv = read::<f64>(alloc_pinv, "alloc_pinv", &[b, n, 4])?;
        let mut applied = write::<f64>(applied, "applied", &[b, na])?;
        let mut speeds = write::<f64>(speeds, "speeds", &[b, n])?;
        let vehicles = EnvVehicles {
            hover: data(hover.as_slice(), "hover")?,
            weight: data(weight.as_slice(), "weight")?,
            inertia: data(inertia.as_slice(), "inertia")?,
            alloc_pinv: data(alloc_pinv.as_slice(), "alloc_pinv")?,
        };
        let frame = data(frame.as_slice(), "frame")?;
        let applied = data(applied.as_slice_mut(), "applied")?;
        let speeds = data(speeds.as_slice_mut(), "speeds")?;
        let spec = &self.spec;
        let result = match &acts {
            Actions::F32(a) => {
                let a = data(a.as_slice(), "actions")?;
                run(py, b, || {
                    core::map_actions(spec, &vehicles, a, frame, applied, speeds)
                })
            }
            Actions::F64(a) => {
                let a = data(a.as_slice(), "actions")?;
                run(py, b, || {
                    core::map_actions(spec, &vehicles, a, frame, applied, speeds)
                })
            }
        };
        Ok(result.map_err(CoreError)?)
    }

    /// The observation (B, obs_size) float32, reward (B,) float64 and the flags (B,) bool of
    /// every environment into `obs`, `reward`, `terminated`, `truncated`, from `frame` (B, 18),
    /// `hover` (B,), `rotor_speeds` (B, n; exactly with motors, else None), `last_action`
    /// (B, A), `steps` (B,) int64, `phase` (B,; the helix, else None) and `resetting` (B,) bool
    /// or None. B is `hover`'s length.
    #[pyo3(signature = (frame, hover, rotor_speeds, last_action, steps, phase, resetting, obs, reward, terminated, truncated))]
    #[allow(clippy::too_many_arguments)]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
        hover: &Bound<'py, PyAny>,
        rotor_speeds: Option<&Bound<'py, PyAny>>,
        last_action: &Bound<'py, PyAny>,
        steps: &Bound<'py, PyAny>,
        phase: Option<&Bound<'py, PyAny>>,
        resetting: Option<&Bound<'py, PyAny>>,
        obs: &Bound<'py, PyAny>,
        reward: &Bound<'py, PyAny>,
        terminated: &Bound<'py, PyAny>,
        truncated: &Bound<'py, PyAny>,
    ) -> PyResult<()> {
        let hover = hover_rows(hover)?;
        let b = hover.shape()[0];
        let spec = &self.spec;
        let (n, na) = (spec.n_rotors, spec.action_size());
        let frame = read::<f64>(frame, "frame", &[b, core::FRAME])?;
        let rotor_speeds = rotor_speeds
            .map(|u| read::<f64>(u, "rotor_speeds", &[b, n]))
            .transpose()?;
        let last_action = read::<f64>(last_action, "last_action", &[b, na])?;
        let steps = read::<i64>(steps, "steps", &[b])?;
        let phase = phase.map(|p| read::<f64>(p, "phase", &[b])).transpose()?;
        let resetting = resetting
            .map(|r| read::<bool>(r, "resetting", &[b]))
            .transpose()?;
        let mut obs = write::<f32>(obs, "obs", &[b, spec.obs_size()])?;
        let mut reward = write::<f64>(reward, "reward", &[b])?;
        let mut terminated = write::<bool>(terminated, "terminated", &[b])?;
        let mut truncated = write::<bool>(truncated, "truncated", &[b])?;
        let input = StepInputs {
            frame: data(frame.as_slice(), "frame")?,
            hover: data(hover.as_slice(), "hover")?,
            rotor_speeds: rotor_speeds
                .as_ref()
                .map(|u| data(u.as_slice(), "rotor_speeds"))
                .transpose()?,
            last_action: data(last_action.as_slice(), "last_action")?,
            steps: data(steps.as_slice(), "steps")?,
            phase: match &phase {
                Some(p) => data(p.as_slice(), "phase")?,
                None => &[],
            },
            resetting: resetting
                .as_ref()
                .map(|r| data(r.as_slice(), "resetting"))
                .transpose()?,
        };
        let out = StepOutputs {
            obs: data(obs.as_slice_mut(), "obs")?,
            reward: data(reward.as_slice_mut(), "reward")?,
            terminated: data(terminated.as_slice_mut(), "terminated")?,
            truncated: data(truncated.as_slice_mut(), "truncated")?,
        };
        Ok(run(py, b, || core::evaluate(spec, &input, out)).map_err(CoreError)?)
    }
}

/// `hover` (B,) float64: its length is the batch size.
fn hover_rows<'py>(hover: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    match hover.extract::<PyReadonlyArrayDyn<'py, f64>>() {
        Ok(a) if a.ndim() == 1 && a.is_c_contiguous() => Ok(a),
        _ => Err(bad(
            hover,
            "hover",
            "a C-contiguous float64 array of shape (B,)".to_string(),
        )),
    }
}
