//! Rollouts: one trajectory, or a batch in parallel (rayon), in canonical `q`.
//!
//! The model, the scheme and the sequence are chosen once per rollout (the step loop is
//! monomorphized over model and scheme); the step loop allocates nothing. Each trajectory is
//! integrated by the same code whether alone or in a batch, so results are bit-identical
//! whatever the thread count. Step `k` starts at `t_k = k dt`; a rollout of `N` steps records
//! `N + 1` samples, the first being the initial state (see [`Record`] for fewer).

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::input::{InputBatch, RotorInput};
use crate::models::{
    EulerLagrange, Model, ModelKind, ModelOptions, NewtonEuler, RevisedEulerLagrange, State,
};
use crate::scheme::{Scheme, Tableau, ODE1, ODE2, ODE3, ODE4, ODE5};
use crate::vehicle::{Mixer, RigidBody, Vehicle};

/// Which samples a rollout keeps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Record {
    /// Every sample: `N + 1` of them (default).
    #[default]
    All,
    /// Every `k`-th sample (steps `0, k, 2k, ..., N`; `N` must be a multiple of `k`).
    Every(usize),
    /// The final state only.
    Final,
}

impl Record {
    /// Number of samples kept for `steps` steps, or an error when `Every(k)` does not divide it.
    pub fn samples(self, steps: usize) -> Result<usize> {
        match self {
            Record::All => Ok(steps + 1),
            Record::Final => Ok(1),
            Record::Every(0) => Err(Error::invalid("record_every", "an integer >= 1", 0)),
            Record::Every(k) if steps % k != 0 => Err(Error::invalid(
                "record_every",
                format!("a divisor of steps = {steps}"),
                k,
            )),
            Record::Every(k) => Ok(steps / k + 1),
        }
    }

    #[inline(always)]
    fn keeps(self, step: usize, steps: usize) -> bool {
        match self {
            Record::All => true,
            Record::Every(k) => step % k == 0,
            Record::Final => step == steps,
        }
    }
}

/// Simulation settings: a plain parameter struct; every field has a default.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimConfig {
    /// Which model (default r-E-L).
    pub model: ModelKind,
    /// Which scheme (default `ode3`).
    pub scheme: Scheme,
    /// Step, s (default 0.01).
    pub dt: f64,
    /// Sequence, gyroscopic torque, rotor-acceleration reaction.
    pub options: ModelOptions,
    /// A sample whose middle angle is closer than this to its singular value (rad) stops the
    /// trajectory with [`Error::Singularity`] (default 1e-6).
    pub singularity_tolerance: f64,
    /// Which samples to keep (default all).
    pub record: Record,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            model: ModelKind::default(),
            scheme: Scheme::default(),
            dt: 0.01,
            options: ModelOptions::default(),
            singularity_tolerance: 1e-6,
            record: Record::All,
        }
    }
}

/// A vehicle with its simulation settings, validated once.
///
/// ```
/// use fastrotor_dynamics::{Simulator, SimConfig, Sinusoid, State, Vehicle};
/// let sim = Simulator::new(Vehicle::paper(), SimConfig::default()).unwrap();
/// let q = sim.rollout(&State::zeros(), &Sinusoid::paper(), 100).unwrap();
/// assert_eq!(q.len(), 101 * 12);
/// ```
#[derive(Clone, Debug)]
pub struct Simulator {
    vehicle: Vehicle,
    body: RigidBody,
    mixer: Mixer,
    config: SimConfig,
}

/// Calls `$body` with `$model` bound to the configured model and `$tab` to the configured
/// tableau: the one place where the run-time choice becomes a monomorphized call.
macro_rules! dispatch {
    ($sim:expr, |$model:ident, $tab:ident| $body:expr) => {{
        let opts = $sim.config.options;
        let body = $sim.body;
        match $sim.config.model {
            ModelKind::NewtonEuler => {
                let $model = NewtonEuler::new(body, opts);
                dispatch!(@scheme $sim, $tab, $body)
            }
            ModelKind::EulerLagrange => {
                let $model = EulerLagrange::new(body, opts);
                dispatch!(@scheme $sim, $tab, $body)
            }
            ModelKind::RevisedEulerLagrange => {
                let $model = RevisedEulerLagrange::new(body, opts);
                dispatch!(@scheme $sim, $tab, $body)
            }
        }
    }};
    (@scheme $sim:expr, $tab:ident, $body:expr) => {
        match $sim.config.scheme {
            Scheme::Ode1 => { let $tab = &ODE1; $body }
            Scheme::Ode2 => { let $tab = &ODE2; $body }
            Scheme::Ode3 => { let $tab = &ODE3; $body }
            Scheme::Ode4 => { let $tab = &ODE4; $body }
            Scheme::Ode5 => { let $tab = &ODE5; $body }
        }
    };
}

impl Simulator {
    /// Validates `vehicle` and `config`.
    pub fn new(vehicle: Vehicle, config: SimConfig) -> Result<Self> {
        vehicle.validate()?;
        if !(config.dt.is_finite() && config.dt > 0.0) {
            return Err(Error::invalid("dt", "a finite step > 0 (s)", config.dt));
        }
        if !(config.singularity_tolerance.is_finite() && config.singularity_tolerance >= 0.0) {
            return Err(Error::invalid(
                "singularity_tolerance",
                "a finite number >= 0 (rad)",
                config.singularity_tolerance,
            ));
        }
        if let Record::Every(0) = config.record {
            return Err(Error::invalid("record_every", "an integer >= 1", 0));
        }
        Ok(Self {
            body: vehicle.body()?,
            mixer: vehicle.mixer()?,
            vehicle,
            config,
        })
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The rotor-to-wrench map.
    pub fn mixer(&self) -> &Mixer {
        &self.mixer
    }

    /// Time derivative of canonical `q` at rotor speeds `u` (rad/s) and rotor accelerations
    /// `u_dot` (rad/s^2; only used with the rotor-acceleration reaction on).
    pub fn derivative(&self, q: &State, u: &[f64], u_dot: Option<&[f64]>) -> Result<State> {
        let n = self.mixer.n_rotors();
        if u.len() != n {
            return Err(Error::shape(
                "u",
                format!("({n},)"),
                format!("({},)", u.len()),
            ));
        }
        crate::input::check_speeds(u, n, "u")?;
        if let Some(ud) = u_dot {
            if ud.len() != n {
                return Err(Error::shape(
                    "u_dot",
                    format!("({n},)"),
                    format!("({},)", ud.len()),
                ));
            }
        }
        let drive = match u_dot {
            Some(ud) => self.mixer.drive_with_rate(|i| u[i], |i| ud[i]),
            None => self.mixer.drive(|i| u[i]),
        };
        Ok(dispatch!(self, |model, _tab| model.q_derivative(q, &drive)))
    }

    fn check_input<I: RotorInput + ?Sized>(&self, input: &I, steps: usize) -> Result<()> {
        let n = self.mixer.n_rotors();
        if input.n_rotors() != n {
            return Err(Error::shape(
                "u",
                format!("{n} rotor speeds per sample (the vehicle has {n} rotors)"),
                input.n_rotors(),
            ));
        }
        if let Some(have) = input.steps() {
            if have < steps {
                return Err(Error::shape(
                    "u",
                    format!("at least steps = {steps} rows"),
                    have,
                ));
            }
        }
        Ok(())
    }

    /// Number of `State` samples a rollout of `steps` steps records.
    pub fn samples(&self, steps: usize) -> Result<usize> {
        self.config.record.samples(steps)
    }

    /// Integrates one trajectory of `steps` steps from `q0`; returns the recorded samples of
    /// canonical `q`, row-major `(samples, 12)`.
    pub fn rollout<I: RotorInput>(&self, q0: &State, input: &I, steps: usize) -> Result<Vec<f64>> {
        let mut out = vec![0.0; self.samples(steps)? * 12];
        self.rollout_into(q0, input, steps, 0, &mut out)?;
        Ok(out)
    }

    /// As [`Simulator::rollout`], writing into `out` (`samples * 12` values); `trajectory` is
    /// the index reported in errors. On error the samples from the failing one on are NaN.
    pub fn rollout_into<I: RotorInput>(
        &self,
        q0: &State,
        input: &I,
        steps: usize,
        trajectory: usize,
        out: &mut [f64],
    ) -> Result<()> {
        self.check_input(input, steps)?;
        let samples = self.samples(steps)?;
        if out.len() != samples * 12 {
            return Err(Error::shape(
                "out",
                format!("({samples}, 12)"),
                format!("{} values", out.len()),
            ));
        }
        let cfg = &self.config;
        let run = Run {
            mixer: &self.mixer,
            dt: cfg.dt,
            steps,
            record: cfg.record,
            tol: cfg.singularity_tolerance,
            trajectory,
        };
        dispatch!(self, |model, tab| run
            .integrate(&model, tab, input, q0, out))
    }

    /// Integrates `q0.len()` trajectories in parallel, trajectory `b` from `q0[b]` under
    /// `inputs.get(b)`. Returns the samples, row-major `(batch, samples, 12)`, and one outcome per
    /// trajectory (a failed trajectory's samples from the failure on are NaN). `threads`: `None`
    /// uses rayon's global pool, `Some(n)` a pool of `n` threads.
    pub fn rollout_batch<B: InputBatch>(
        &self,
        q0: &[State],
        inputs: &B,
        steps: usize,
        threads: Option<usize>,
    ) -> Result<(Vec<f64>, Vec<Result<()>>)> {
        let batch = q0.len();
        if let Some(n) = inputs.len() {
            if n != batch {
                return Err(Error::shape(
                    "u",
                    format!("batch of {batch} (as q0)"),
                    format!("batch of {n}"),
                ));
            }
        }
        if batch > 0 {
            self.check_input(&inputs.get(0), steps)?;
        }
        let per = self.samples(steps)? * 12;
        let mut out = vec![0.0; batch * per];
        let work = |out: &mut Vec<f64>| -> Vec<Result<()>> {
            out.par_chunks_mut(per.max(1))
                .zip(q0.par_iter())
                .enumerate()
                .map(|(b, (chunk, x0))| self.rollout_into(x0, &inputs.get(b), steps, b, chunk))
                .collect()
        };
        let outcomes = match threads {
            None => work(&mut out),
            Some(0) => return Err(Error::invalid("threads", "an integer >= 1 or None", 0)),
            Some(n) => rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| Error::invalid("threads", "a thread count the OS can start", e))?
                .install(|| work(&mut out)),
        };
        Ok((out, outcomes))
    }
}

/// The settings of one trajectory's step loop.
struct Run<'a> {
    mixer: &'a Mixer,
    dt: f64,
    steps: usize,
    record: Record,
    tol: f64,
    trajectory: usize,
}

impl Run<'_> {
    /// The step loop, monomorphized per model, scheme and input.
    #[inline(never)]
    fn integrate<M: Model, I: RotorInput, const S: usize>(
        &self,
        model: &M,
        tab: &Tableau<S>,
        input: &I,
        q0: &State,
        out: &mut [f64],
    ) -> Result<()> {
        let seq = model.options().sequence;
        let with_rate = model.options().rotor_acceleration;
        let mut slot = 0;
        let mut record = |step: usize, q: &State, out: &mut [f64]| {
            if self.record.keeps(step, self.steps) {
                out[slot * 12..slot * 12 + 12].copy_from_slice(q.as_slice());
                slot += 1;
            }
        };
        let result = (|| {
            let mut measure = self.check(seq, q0, 0, None)?;
            record(0, q0, out);
            let mut x = model.native_from_q(q0);
            for k in 0..self.steps {
                let t = k as f64 * self.dt;
                x = tab.step(t, self.dt, &x, |ts, xs| {
                    model.derivative(xs, &input.drive(self.mixer, k, ts, with_rate))
                });
                let step = k + 1;
                if !x.iter().all(|v| v.is_finite()) {
                    return Err(Error::NonFinite {
                        trajectory: self.trajectory,
                        step,
                        time: step as f64 * self.dt,
                    });
                }
                measure = self.check(seq, &x, step, Some(measure))?;
                let q = model.q_from_native(&x);
                record(step, &q, out);
            }
            Ok(())
        })();
        if result.is_err() {
            out[slot * 12..].fill(f64::NAN);
        }
        result
    }

    /// Checks a sample (native or canonical: both hold `eta` in rows 3..6) for finiteness and
    /// the singularity, returning its signed singularity measure.
    #[inline(always)]
    fn check(
        &self,
        seq: crate::EulerSequence,
        x: &State,
        step: usize,
        previous: Option<f64>,
    ) -> Result<f64> {
        let time = step as f64 * self.dt;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFinite {
                trajectory: self.trajectory,
                step,
                time,
            });
        }
        let eta2 = x[4];
        let m = seq.singularity_measure(eta2);
        let distance = m.abs().min(1.0).asin();
        let crossed = previous.is_some_and(|p| p * m < 0.0);
        if distance <= self.tol || crossed {
            return Err(Error::Singularity {
                trajectory: self.trajectory,
                step,
                time,
                angle: eta2,
                distance: if crossed { 0.0 } else { distance },
            });
        }
        Ok(m)
    }
}
