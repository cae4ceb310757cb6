//! Rollouts: one trajectory, or a batch in parallel (rayon), in canonical `q`.
//!
//! The model, the scheme and the sequence are chosen once per rollout (the step loop is
//! monomorphized over the model and runs the scheme's [`Tableau`]); the step loop allocates
//! nothing. Each trajectory is integrated by the same code whether alone or in a batch, so
//! results are bit-identical whatever the thread count. Step `k` starts at `t_k = k dt`; a rollout of `N` steps records
//! `N + 1` samples, the first being the initial state (see [`Record`] for fewer).
//!
//! Two engines integrate the same equations ([`Kernel`]):
//!
//! - the **reference** path: one trajectory at a time through the [`Model`] implementations of
//!   `models/*.rs` (nalgebra, libm `sin_cos`), the scalar reference of the equations;
//! - the **fast** kernels (the default where the CPU has them, [`Kernel::Auto`]): the batch in
//!   structure-of-arrays lanes, 8 trajectories per AVX-512 instruction or 4 per AVX2 + FMA
//!   instruction (selected at run time, so one build serves every x86-64 CPU), fused
//!   multiply-adds, a vectorized `sin_cos` (< 2 ulp), `R` and `W` applied rotation by rotation
//!   for any sequence (the paper's `zyx` with its axes as compile-time constants), rayon over
//!   groups of lanes, the scheme's tableau as data. They evaluate the reference equations and
//!   agree with the reference path to rounding (`crates/dynamics/tests/simd_kernels.rs` states
//!   and checks the tolerance: `1e-13` relative per derivative, `1e-11` over 40-step rollouts,
//!   observed about `4e-15`); their own results are bit-identical across lanes, batch sizes,
//!   thread counts and the two instruction sets. Without AVX2 + FMA (or off x86-64) `Auto`
//!   is the reference path.
//!
//! Both engines share the glue around the equations, written once over the crate's lane type
//! (`lanes.rs`; `f64` is the reference's one lane): the mixer ([`Mixer`]), the body torque,
//! the sines and cosines of the angles, the sinusoid input, the Runge-Kutta stage loop
//! ([`Tableau`]) and the sample checks (`rollout/failure.rs`). The fast kernels, by concern:
//! `rollout/dispatch.rs` (which compiled kernel), `schedule.rs` (tasks over threads),
//! `task.rs` (a task's step loop), `inputs.rs` and `sine_lanes.rs` (rotor speeds in lanes),
//! `lane_models.rs` and `kinematics.rs` (the three models per lane), `failure.rs`.
//!
//! Failures stop a trajectory (its samples from the failing one on are NaN): a non-finite
//! sample ([`Error::NonFinite`]), a sample within the singularity tolerance or across the
//! singularity ([`Error::Singularity`]), and a step that does not resolve the dynamics near the
//! singularity ([`Error::Unresolved`]: `|eta2_{k+1} - eta2_k| >= |m(eta2_k)|`, `m = cos eta2`
//! or `sin eta2`, docs/design.md section 4), tested identically by both engines
//! (`rollout/failure.rs`). Long rollouts poll the simulator's [`Cancel`] token
//! ([`Simulator::with_cancel`]) and stop with [`Error::Cancelled`].
//!
//! Per-trajectory vehicles (domain randomization) are [`Simulator::rollout_batch_vehicles`]:
//! the fast kernels hold every vehicle parameter per lane anyway, so they cost the same as a
//! shared vehicle, and trajectory `b` equals a shared-vehicle rollout of `vehicles[b]`
//! bit for bit.
//!
//! Memory: with [`Record::Final`] or [`Record::Every`] a rollout needs `O(B)` memory whatever
//! the number of steps (the input is evaluated step by step). A stored batch
//! trajectory is written into fresh memory ([`Simulator::rollout_batch`], advised onto
//! transparent huge pages on Linux) or into a caller's buffer
//! ([`Simulator::rollout_batch_into`]): reusing one saves the operating system's zeroing of
//! fresh pages, which for a large batch costs as much as the integration.

// The fast kernels, by concern.
mod cost;
mod dispatch;
mod failure;
mod flop_count;
mod inputs;
mod kinematics;
mod lane_effects;
mod lane_models;
mod lane_quat;
mod memory;
mod schedule;
mod sine_lanes;
#[cfg(target_arch = "x86_64")]
pub(crate) mod stepping;
mod stream;
mod task;
mod task_inputs;

pub use cost::{QuadraticCost, Weights};
#[doc(hidden)]
pub use flop_count::{flop_counts, ModelFlops, OpCounts};

use rayon::prelude::*;

use crate::cancel::Cancel;
use nalgebra::SVector;

use crate::effects::{Motor, Wind};
use crate::error::{Error, Result};
use crate::input::{InputBatch, RotorInput, Shared};
use crate::models::{
    EulerLagrange, Model, ModelKind, ModelOptions, NewtonEuler, NewtonEulerQuat,
    RevisedEulerLagrange, State,
};
use crate::scheme::{Scheme, Tableau};
use crate::vehicle::Drive;
use crate::vehicle::{Mixer, RigidBody, Vehicle, MAX_MOTOR_ROTORS};
pub(crate) use failure::SampleCheck;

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
            Record::All => steps.checked_add(1).ok_or_else(|| {
                Error::invalid("steps", format!("an integer < {}", usize::MAX), steps)
            }),
            Record::Final => Ok(1),
            Record::Every(0) => Err(Error::invalid("record_every", "an integer >= 1", 0)),
            Record::Every(k) if !steps.is_multiple_of(k) => Err(Error::invalid(
                "record_every",
                format!("a divisor of steps = {steps}"),
                k,
            )),
            Record::Every(k) => Ok(steps / k + 1),
        }
    }

    /// Whether sample `step` of a `steps`-step rollout is kept.
    #[inline(always)]
    pub fn keeps(self, step: usize, steps: usize) -> bool {
        match self {
            Record::All => true,
            Record::Every(k) => step.is_multiple_of(k),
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

/// Which engine integrates a rollout (see the [module docs](self)).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// The fastest kernel this CPU runs: [`Kernel::Avx512`], else [`Kernel::Avx2`], else
    /// [`Kernel::Reference`] (default).
    #[default]
    Auto,
    /// The scalar reference path through `models/*.rs`.
    Reference,
    /// 4 trajectories per AVX2 + FMA instruction (x86-64; needs AVX2, AVX, FMA, BMI1, BMI2 and
    /// POPCNT: `lanes::AVX2_FEATURES`).
    Avx2,
    /// 8 trajectories per AVX-512 instruction (x86-64; needs AVX-512 F, DQ and VL and the AVX2
    /// kernel's: `lanes::AVX512_FEATURES`); batches of at most 4 run on the AVX2 kernel (lower
    /// latency, same bits).
    Avx512,
}

impl Kernel {
    /// All four, in the order auto, reference, avx2, avx512.
    pub const ALL: [Kernel; 4] = [
        Kernel::Auto,
        Kernel::Reference,
        Kernel::Avx2,
        Kernel::Avx512,
    ];

    /// `Auto` resolved for this CPU.
    pub fn resolve(self) -> Kernel {
        match self {
            Kernel::Auto => dispatch::best().unwrap_or(Kernel::Reference),
            k => k,
        }
    }

    /// Whether this CPU runs it.
    pub fn is_supported(self) -> bool {
        dispatch::supported(self)
    }

    /// Trajectories advanced per instruction (1 for the reference path).
    pub fn lanes(self) -> usize {
        dispatch::width(self.resolve())
    }

    /// `"auto"`, `"reference"`, `"avx2"` or `"avx512"`.
    pub const fn name(self) -> &'static str {
        match self {
            Kernel::Auto => "auto",
            Kernel::Reference => "reference",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }
}

impl std::str::FromStr for Kernel {
    type Err = Error;
    /// `"auto"`, `"reference"`, `"avx2"` or `"avx512"`.
    fn from_str(s: &str) -> Result<Self> {
        Kernel::ALL
            .into_iter()
            .find(|k| s.eq_ignore_ascii_case(k.name()))
            .ok_or_else(|| {
                Error::invalid(
                    "kernel",
                    "one of 'auto', 'reference', 'avx2', 'avx512'",
                    format!("{s:?}"),
                )
            })
    }
}

/// What a rollout takes beyond the rotor commands (DESIGN.md section 7; default: nothing).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Extras<'a> {
    /// The motor speeds at `t = 0`, rad/s, one per rotor (only with a first-order motor;
    /// default: the first command, clamped to the motor's bounds).
    pub rotor_speeds0: Option<&'a [f64]>,
    /// The wind (default calm).
    pub wind: Wind<'a>,
}

/// What a batch rollout takes beyond the rotor commands (DESIGN.md section 7; default:
/// nothing), per trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BatchExtras<'a> {
    /// The motor speeds at `t = 0`, rad/s, row-major `(batch, n_rotors)` (only with first-order
    /// motors; default: each trajectory's first command, clamped to its motor's bounds).
    pub rotor_speeds0: Option<&'a [f64]>,
    /// The wind: none (calm, the default), one for every trajectory, or one per trajectory.
    pub winds: &'a [Wind<'a>],
}

/// The native state and the motor speeds in one vector for the scheme: rows `0..12` the
/// model's native state, rows `12..12 + n` the motor speeds (rad/s), the rest zero.
pub(crate) type Augmented = SVector<f64, { 12 + MAX_MOTOR_ROTORS }>;

/// As [`Augmented`] for [`NewtonEulerQuat`]: rows `0..13` its native state, then the motor
/// speeds.
pub(crate) type QuatAugmented = SVector<f64, { 13 + MAX_MOTOR_ROTORS }>;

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
    kernel: Kernel,
    cancel: Cancel,
}

/// Calls `$body` with `$model` bound to the configured model: the one place where the run-time
/// choice becomes a monomorphized call.
macro_rules! dispatch {
    ($sim:expr, |$model:ident| $body:expr) => {{
        let opts = $sim.config.options;
        let body = $sim.body;
        match $sim.config.model {
            ModelKind::NewtonEuler => {
                let $model = NewtonEuler::new(body, opts);
                $body
            }
            ModelKind::EulerLagrange => {
                let $model = EulerLagrange::new(body, opts);
                $body
            }
            ModelKind::RevisedEulerLagrange => {
                let $model = RevisedEulerLagrange::new(body, opts);
                $body
            }
            ModelKind::NewtonEulerQuat => {
                let $model = NewtonEulerQuat::new(body, opts);
                $body
            }
        }
    }};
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
        vehicle.motor.validate_step(config.dt)?;
        Ok(Self {
            body: vehicle.body()?,
            mixer: vehicle.mixer()?,
            vehicle,
            config,
            kernel: Kernel::Auto,
            cancel: Cancel::default(),
        })
    }

    /// The same simulator on another engine; an error if this CPU does not run `kernel`.
    ///
    /// ```
    /// use fastrotor_dynamics::{rollout::Kernel, SimConfig, Simulator, Vehicle};
    /// let sim = Simulator::new(Vehicle::paper(), SimConfig::default()).unwrap();
    /// let reference = sim.with_kernel(Kernel::Reference).unwrap();
    /// assert_eq!(reference.kernel(), Kernel::Reference);
    /// ```
    pub fn with_kernel(mut self, kernel: Kernel) -> Result<Self> {
        if !kernel.is_supported() {
            return Err(Error::invalid(
                "kernel",
                format!(
                    "a kernel this CPU runs (the best here is {:?})",
                    Kernel::Auto.resolve().name()
                ),
                kernel.name(),
            ));
        }
        self.kernel = kernel;
        Ok(self)
    }

    /// This simulator with its rollouts polling `cancel` ([`crate::cancel`]): once it is
    /// cancelled, they stop within [`POLL_STEPS`](crate::cancel::POLL_STEPS) steps and
    /// return [`Error::Cancelled`].
    pub fn with_cancel(mut self, cancel: Cancel) -> Self {
        self.cancel = cancel;
        self
    }

    /// The engine rollouts run on ([`Kernel::Auto`] resolved).
    pub fn kernel(&self) -> Kernel {
        self.kernel.resolve()
    }

    fn job<'a>(
        &'a self,
        q0: &'a [State],
        steps: usize,
        fleet: task::Fleet<'a>,
        first: usize,
        effects: Option<&'a task::EffectsJob<'a>>,
    ) -> task::Job<'a> {
        let cfg = &self.config;
        task::Job {
            options: cfg.options,
            dt: cfg.dt,
            steps,
            record: cfg.record,
            tol: cfg.singularity_tolerance,
            tableau: cfg.scheme.tableau(),
            q0,
            fleet,
            first,
            cancel: &self.cancel,
            effects,
            cost: None,
        }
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
        if let Some(ud) = u_dot
            && ud.len() != n
        {
            return Err(Error::shape(
                "u_dot",
                format!("({n},)"),
                format!("({},)", ud.len()),
            ));
        }
        let drive = match u_dot {
            Some(ud) => self.mixer.drive_with_rate(|i| u[i], |i| ud[i]),
            None => self.mixer.drive(|i| u[i]),
        };
        Ok(dispatch!(self, |model| model.q_derivative(q, &drive)))
    }

    /// Whether rollouts of this vehicle with `extras` take the path of DESIGN.md section 7
    /// (a first-order motor, drag, a wind or initial motor speeds).
    pub fn has_effects(&self, extras: &Extras<'_>) -> bool {
        !self.vehicle.motor.is_ideal()
            || !self.vehicle.drag.is_zero()
            || !extras.wind.is_calm()
            || extras.rotor_speeds0.is_some()
    }

    /// Time derivative of canonical `q` and of the motor speeds, under rotor commands `command`
    /// (rad/s) and the wind `wind` (world frame, m/s).
    ///
    /// With a first-order motor the rotors turn at `rotor_speeds` (default: the command,
    /// clamped to the motor's bounds) and the second value is the motor's
    /// `u_dot = (clamp(command) - u) / tau_m`, which also drives the rotor-acceleration
    /// reaction. With the ideal motor the rotors turn at the command, `rotor_speeds` must be
    /// `None`, `u_dot` (default zero) is the rotor acceleration, and the second value is `None`.
    pub fn derivative_with(
        &self,
        q: &State,
        command: &[f64],
        rotor_speeds: Option<&[f64]>,
        u_dot: Option<&[f64]>,
        wind: [f64; 3],
    ) -> Result<(State, Option<Vec<f64>>)> {
        let motor = self.vehicle.motor;
        let n = self.mixer.n_rotors();
        Wind::Constant(wind).validate(0)?;
        if motor.is_ideal() {
            if rotor_speeds.is_some() {
                return Err(no_motor("rotor_speeds"));
            }
            let mut q_dot = self.derivative(q, command, u_dot)?;
            if !self.vehicle.drag.is_zero() {
                let drive = match u_dot {
                    Some(ud) => self.mixer.drive_with_rate(|i| command[i], |i| ud[i]),
                    None => self.mixer.drive(|i| command[i]),
                };
                let drive = crate::vehicle::Drive { wind, ..drive };
                q_dot = dispatch!(self, |model| model.q_derivative(q, &drive));
            }
            return Ok((q_dot, None));
        }
        if u_dot.is_some() {
            return Err(Error::invalid(
                "u_dot",
                "None with a first-order motor (its rate follows from the command)",
                "an array",
            ));
        }
        for (name, v) in [("u", Some(command)), ("rotor_speeds", rotor_speeds)] {
            if let Some(v) = v {
                if v.len() != n {
                    return Err(Error::shape(
                        name,
                        format!("({n},)"),
                        format!("({},)", v.len()),
                    ));
                }
                crate::input::check_speeds(v, n, name)?;
            }
        }
        let speeds: Vec<f64> = match rotor_speeds {
            Some(u) => u.to_vec(),
            None => command
                .iter()
                .map(|c| c.clamp(motor.speed_min, motor.speed_max))
                .collect(),
        };
        let rates: Vec<f64> = (0..n)
            .map(|i| motor.speed_rate(command[i], speeds[i]))
            .collect();
        let drive = crate::vehicle::Drive {
            wind,
            ..self.mixer.drive_with_rate(|i| speeds[i], |i| rates[i])
        };
        let q_dot = dispatch!(self, |model| model.q_derivative(q, &drive));
        Ok((q_dot, Some(rates)))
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
        if let Some(have) = input.steps()
            && have < steps
        {
            return Err(Error::shape(
                "u",
                format!("at least steps = {steps} rows"),
                have,
            ));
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
        let mut out = memory::zeroed(1, self.samples(steps)?)?;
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
        if Some(out.len()) != samples.checked_mul(12) {
            return Err(Error::shape(
                "out",
                format!("({samples}, 12)"),
                format!("{} values", out.len()),
            ));
        }
        if self.has_effects(&Extras::default()) {
            return self.rollout_with_into(
                q0,
                input,
                steps,
                &Extras::default(),
                trajectory,
                out,
                None,
            );
        }
        let fast = self.kernel();
        if fast != Kernel::Reference {
            let q0 = std::slice::from_ref(q0);
            let job = self.job(
                q0,
                steps,
                task::Fleet::Shared(&self.body, &self.vehicle),
                trajectory,
                None,
            );
            let mut outcome = [Ok(())];
            let n = self.mixer.n_rotors();
            let bad_speed = dispatch::rollout(
                fast,
                self.config.model,
                &job,
                &Shared(input),
                n,
                out,
                &mut [],
                &mut outcome,
            );
            // A `RotorInput` is checked when it is made; only a deferred batch is not.
            debug_assert!(!bad_speed, "a shared input has no held rows of its own");
            let [outcome] = outcome;
            return outcome;
        }
        self.reference_into(q0, input, steps, trajectory, out)
    }

    /// [`Simulator::rollout_into`] of the paper's models on the reference path (`out` checked).
    fn reference_into<I: RotorInput>(
        &self,
        q0: &State,
        input: &I,
        steps: usize,
        trajectory: usize,
        out: &mut [f64],
    ) -> Result<()> {
        self.check_input(input, steps)?;
        let cfg = &self.config;
        let run = Run {
            mixer: &self.mixer,
            dt: cfg.dt,
            steps,
            record: cfg.record,
            tol: cfg.singularity_tolerance,
            trajectory,
            cancel: &self.cancel,
        };
        let tableau = cfg.scheme.tableau();
        dispatch!(self, |model| model.run(&run, tableau, input, q0, out))
    }

    /// As [`Simulator::rollout`], with the motor state and the wind of DESIGN.md section 7:
    /// returns the samples of `q`, row-major `(samples, 12)`, and with a first-order motor the
    /// motor speeds at the same samples, row-major `(samples, n_rotors)`.
    ///
    /// ```
    /// use fastrotor_dynamics::{Extras, HeldSpeeds, Motor, SimConfig, Simulator, State, Vehicle, Wind};
    /// let veh = Vehicle { motor: Motor { time_constant: 0.03, ..Motor::default() }, ..Vehicle::paper() };
    /// let sim = Simulator::new(veh, SimConfig::default()).unwrap();
    /// let cmd = [500.0; 4 * 10];
    /// let extras = Extras { rotor_speeds0: Some(&[476.0; 4]), wind: Wind::Constant([2.0, 0.0, 0.0]) };
    /// let (q, u) = sim.rollout_with(&State::zeros(), &HeldSpeeds::new(&cmd, 4).unwrap(), 10, &extras).unwrap();
    /// let u = u.unwrap();
    /// assert_eq!((q.len(), u.len()), (11 * 12, 11 * 4));
    /// // The motors spin up towards the command, without reaching it in 0.1 s = 3.3 tau_m.
    /// assert!(u[40] > 476.0 && u[40] < 500.0);
    /// ```
    pub fn rollout_with<I: RotorInput>(
        &self,
        q0: &State,
        input: &I,
        steps: usize,
        extras: &Extras<'_>,
    ) -> Result<(Vec<f64>, Option<Vec<f64>>)> {
        let samples = self.samples(steps)?;
        let mut out = memory::zeroed(1, samples)?;
        let mut speeds = if self.vehicle.motor.is_ideal() {
            None
        } else {
            Some(vec![0.0; samples * self.mixer.n_rotors()])
        };
        self.rollout_with_into(q0, input, steps, extras, 0, &mut out, speeds.as_deref_mut())?;
        Ok((out, speeds))
    }

    /// As [`Simulator::rollout_with`], writing into `out` (`samples * 12` values) and, with a
    /// first-order motor, `speeds` (`samples * n_rotors` values, or `None` not to keep them);
    /// `trajectory` is the index reported in errors. On error the samples from the failing one
    /// on are NaN. Runs on the simulator's kernel, as every rollout.
    #[allow(clippy::too_many_arguments)]
    pub fn rollout_with_into<I: RotorInput>(
        &self,
        q0: &State,
        input: &I,
        steps: usize,
        extras: &Extras<'_>,
        trajectory: usize,
        out: &mut [f64],
        speeds: Option<&mut [f64]>,
    ) -> Result<()> {
        if !self.has_effects(extras) {
            if let Some(s) = speeds
                && !s.is_empty()
            {
                return Err(no_motor("speeds"));
            }
            return self.rollout_into(q0, input, steps, trajectory, out);
        }
        if self.kernel() != Kernel::Reference {
            self.check_input(input, steps)?;
            let samples = self.samples(steps)?;
            if Some(out.len()) != samples.checked_mul(12) {
                return Err(Error::shape(
                    "out",
                    format!("({samples}, 12)"),
                    format!("{} values", out.len()),
                ));
            }
            let extras = BatchExtras {
                rotor_speeds0: extras.rotor_speeds0,
                winds: std::slice::from_ref(&extras.wind),
            };
            let q0 = std::slice::from_ref(q0);
            let [outcome] = self
                .engine(
                    None,
                    q0,
                    &Shared(input),
                    steps,
                    &extras,
                    trajectory,
                    out,
                    speeds,
                    None,
                )?
                .try_into()
                .expect("one trajectory, one outcome");
            return outcome;
        }
        self.reference_effects(q0, input, steps, extras, trajectory, out, speeds)
    }

    /// [`Simulator::rollout_with_into`] on the reference path.
    #[allow(clippy::too_many_arguments)]
    fn reference_effects<I: RotorInput>(
        &self,
        q0: &State,
        input: &I,
        steps: usize,
        extras: &Extras<'_>,
        trajectory: usize,
        out: &mut [f64],
        speeds: Option<&mut [f64]>,
    ) -> Result<()> {
        self.check_input(input, steps)?;
        extras.wind.validate(steps)?;
        let samples = self.samples(steps)?;
        let n = self.mixer.n_rotors();
        if Some(out.len()) != samples.checked_mul(12) {
            return Err(Error::shape(
                "out",
                format!("({samples}, 12)"),
                format!("{} values", out.len()),
            ));
        }
        let motor = self.vehicle.motor;
        let mut u0 = [0.0; MAX_MOTOR_ROTORS];
        if motor.is_ideal() {
            if extras.rotor_speeds0.is_some() {
                return Err(no_motor("rotor_speeds0"));
            }
        } else {
            match extras.rotor_speeds0 {
                Some(given) => {
                    if given.len() != n {
                        return Err(Error::shape(
                            "rotor_speeds0",
                            format!("({n},)"),
                            format!("({},)", given.len()),
                        ));
                    }
                    crate::input::check_speeds(given, n, "rotor_speeds0")?;
                    u0[..n].copy_from_slice(given);
                }
                None => {
                    for (i, u) in u0[..n].iter_mut().enumerate() {
                        *u = input
                            .speed(i, 0, 0.0)
                            .clamp(motor.speed_min, motor.speed_max);
                    }
                }
            }
        }
        let speeds = match speeds {
            Some(s) if motor.is_ideal() && !s.is_empty() => return Err(no_motor("speeds")),
            Some(s) if !motor.is_ideal() => {
                if Some(s.len()) != samples.checked_mul(n) {
                    return Err(Error::shape(
                        "speeds",
                        format!("({samples}, {n})"),
                        format!("{} values", s.len()),
                    ));
                }
                Some(s)
            }
            _ => None,
        };
        let cfg = &self.config;
        let run = Run {
            mixer: &self.mixer,
            dt: cfg.dt,
            steps,
            record: cfg.record,
            tol: cfg.singularity_tolerance,
            trajectory,
            cancel: &self.cancel,
        };
        let motion = Motion {
            motor: &motor,
            wind: &extras.wind,
            u0: &u0[..n],
        };
        let tableau = cfg.scheme.tableau();
        dispatch!(self, |model| model
            .run_effects(&run, tableau, input, &motion, q0, out, speeds))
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
        let mut out = memory::zeroed(q0.len(), self.samples(steps)?)?;
        let outcomes = self.batch(None, q0, inputs, steps, threads, &mut out)?;
        Ok((out, outcomes))
    }

    /// As [`Simulator::rollout_batch`], writing into `out` (`batch * samples * 12` values, e.g.
    /// a buffer reused from call to call: fresh memory costs the operating system's page
    /// zeroing, which for a stored batch trajectory can exceed the integration itself).
    pub fn rollout_batch_into<B: InputBatch>(
        &self,
        q0: &[State],
        inputs: &B,
        steps: usize,
        threads: Option<usize>,
        out: &mut [f64],
    ) -> Result<Vec<Result<()>>> {
        self.batch(None, q0, inputs, steps, threads, out)
    }

    /// As [`Simulator::rollout_batch`], trajectory `b` flying `vehicles[b]` instead of this
    /// simulator's vehicle (domain randomization: mass, inertia, `k`, `b`, `Jr`, gravity and the
    /// rotors, positions and spins, may all differ; the number of rotors may not). Each vehicle
    /// is validated (errors name `vehicles[b].field`). Trajectory `b` is bit-identical to
    /// `Simulator::new(vehicles[b].clone(), config)` run alone on the same kernel.
    ///
    /// ```
    /// use fastrotor_dynamics::{Shared, SimConfig, Simulator, Sinusoid, State, Vehicle};
    /// let sim = Simulator::new(Vehicle::paper(), SimConfig::default()).unwrap();
    /// let heavy = Vehicle { mass: 1.3, ..Vehicle::paper() };
    /// let (q, outcomes) = sim
    ///     .rollout_batch_vehicles(&[Vehicle::paper(), heavy], &[State::zeros(); 2], &Shared(Sinusoid::paper()), 100, None)
    ///     .unwrap();
    /// assert!(outcomes.iter().all(|r| r.is_ok()));
    /// // The heavier vehicle sinks: its final height is lower.
    /// assert!(q[2 * 101 * 12 - 12 + 2] < q[101 * 12 - 12 + 2]);
    /// ```
    pub fn rollout_batch_vehicles<B: InputBatch>(
        &self,
        vehicles: &[Vehicle],
        q0: &[State],
        inputs: &B,
        steps: usize,
        threads: Option<usize>,
    ) -> Result<(Vec<f64>, Vec<Result<()>>)> {
        let mut out = memory::zeroed(q0.len(), self.samples(steps)?)?;
        let outcomes = self.batch(Some(vehicles), q0, inputs, steps, threads, &mut out)?;
        Ok((out, outcomes))
    }

    /// As [`Simulator::rollout_batch_vehicles`], writing into `out` (see
    /// [`Simulator::rollout_batch_into`]).
    pub fn rollout_batch_vehicles_into<B: InputBatch>(
        &self,
        vehicles: &[Vehicle],
        q0: &[State],
        inputs: &B,
        steps: usize,
        threads: Option<usize>,
        out: &mut [f64],
    ) -> Result<Vec<Result<()>>> {
        self.batch(Some(vehicles), q0, inputs, steps, threads, out)
    }

    /// Checks vehicle `vehicles[b]` of a per-trajectory batch against this simulator
    /// ([`check_fleet_vehicle`]).
    pub(crate) fn check_fleet_vehicle(&self, b: usize, v: &Vehicle) -> Result<()> {
        check_fleet_vehicle(b, v, self.mixer.n_rotors(), self.config.dt)
    }

    /// Validates one vehicle per trajectory ([`Simulator::check_fleet_vehicle`]) and returns
    /// their rigid bodies.
    pub(crate) fn fleet_bodies(
        &self,
        vehicles: &[Vehicle],
        batch: usize,
    ) -> Result<Vec<RigidBody>> {
        if vehicles.len() != batch {
            return Err(Error::shape(
                "vehicles",
                format!("{batch} vehicles (one per trajectory, as q0)"),
                vehicles.len(),
            ));
        }
        vehicles
            .iter()
            .enumerate()
            .map(|(b, v)| {
                self.check_fleet_vehicle(b, v)?;
                v.body()
            })
            .collect()
    }

    /// As [`Simulator::rollout_batch_vehicles_into`] (`vehicles` `None`: this simulator's vehicle
    /// for all) with the motors, drag and wind of DESIGN.md section 7: `extras` the motor speeds
    /// at `t = 0` and the wind per trajectory, `speeds` the motor speeds at the samples,
    /// row-major `(batch, samples, n_rotors)` (with first-order motors; `None` not to keep
    /// them). Runs on the simulator's kernel: the fast kernels carry every effect per
    /// trajectory, so trajectory `b` is bit-identical to [`Simulator::rollout_with_into`] of
    /// `vehicles[b]` alone with its wind and `rotor_speeds0` row on the same kernel. In one
    /// batch the motors are all first-order or all ideal.
    ///
    /// ```
    /// use fastrotor_dynamics::{BatchExtras, Motor, Shared, SimConfig, Simulator, Sinusoid, State, Vehicle, Wind};
    /// let veh = Vehicle { motor: Motor { time_constant: 0.03, ..Motor::default() }, ..Vehicle::paper() };
    /// let sim = Simulator::new(veh, SimConfig::default()).unwrap();
    /// let winds = [Wind::Constant([2.0, 0.0, 0.0]), Wind::Calm];
    /// let extras = BatchExtras { rotor_speeds0: None, winds: &winds };
    /// let mut q = vec![0.0; 2 * 11 * 12];
    /// let mut u = vec![0.0; 2 * 11 * 4];
    /// let outcomes = sim
    ///     .rollout_batch_with_into(None, &[State::zeros(); 2], &Shared(Sinusoid::paper()), 10, &extras, None, &mut q, Some(&mut u))
    ///     .unwrap();
    /// assert!(outcomes.iter().all(|r| r.is_ok()));
    /// ```
    #[allow(clippy::too_many_arguments)]
    pub fn rollout_batch_with_into<B: InputBatch>(
        &self,
        vehicles: Option<&[Vehicle]>,
        q0: &[State],
        inputs: &B,
        steps: usize,
        extras: &BatchExtras<'_>,
        threads: Option<usize>,
        out: &mut [f64],
        speeds: Option<&mut [f64]>,
    ) -> Result<Vec<Result<()>>> {
        in_pool(local_threads(threads, q0.len()), || {
            self.engine(vehicles, q0, inputs, steps, extras, 0, out, speeds, None)
        })?
    }

    /// Integrates `q0.len()` trajectories as [`Simulator::rollout_batch`] (or, with
    /// `vehicles`, [`Simulator::rollout_batch_vehicles`]) and returns the [`QuadraticCost`] of
    /// each (NaN for a failed one), its final state (`(batch, 12)`) and its outcome; no
    /// trajectory is stored (the sum is accumulated step by step in the kernels, see
    /// `rollout/cost.rs`).
    #[allow(clippy::type_complexity)]
    pub fn rollout_batch_cost<B: InputBatch>(
        &self,
        q0: &[State],
        inputs: &B,
        steps: usize,
        cost: &QuadraticCost,
        threads: Option<usize>,
        vehicles: Option<&[Vehicle]>,
    ) -> Result<(Vec<f64>, Vec<f64>, Vec<Result<()>>)> {
        cost.check(steps, self.mixer.n_rotors())?;
        let sim = Simulator {
            config: SimConfig {
                record: Record::Final,
                ..self.config
            },
            ..self.clone()
        };
        let mut last = memory::zeroed(q0.len(), 1)?;
        let slots = cost::slots(q0.len());
        let sink = cost::CostSink { cost, out: &slots };
        let extras = BatchExtras::default();
        let outcomes = in_pool(local_threads(threads, q0.len()), || {
            sim.engine(
                vehicles,
                q0,
                inputs,
                steps,
                &extras,
                0,
                &mut last,
                None,
                Some(&sink),
            )
        })??;
        Ok((cost::values(slots), last, outcomes))
    }

    /// Every batch rollout without effects: [`Simulator::rollout_batch_with_into`].
    fn batch<B: InputBatch>(
        &self,
        vehicles: Option<&[Vehicle]>,
        q0: &[State],
        inputs: &B,
        steps: usize,
        threads: Option<usize>,
        out: &mut [f64],
    ) -> Result<Vec<Result<()>>> {
        let extras = BatchExtras::default();
        self.rollout_batch_with_into(vehicles, q0, inputs, steps, &extras, threads, out, None)
    }

    /// Every rollout on the current pool: validation, then the fast kernel or the reference
    /// path; `first` is the index errors report for trajectory 0.
    #[allow(clippy::too_many_arguments)]
    fn engine<B: InputBatch>(
        &self,
        vehicles: Option<&[Vehicle]>,
        q0: &[State],
        inputs: &B,
        steps: usize,
        extras: &BatchExtras<'_>,
        first: usize,
        out: &mut [f64],
        speeds: Option<&mut [f64]>,
        cost: Option<&cost::CostSink<'_>>,
    ) -> Result<Vec<Result<()>>> {
        let batch = q0.len();
        if let Some(n) = inputs.len()
            && n != batch
        {
            return Err(Error::shape(
                "u",
                format!("batch of {batch} (as q0)"),
                format!("batch of {n}"),
            ));
        }
        if batch > 0 {
            self.check_input(&inputs.get(0), steps)?;
        }
        let samples = self.samples(steps)?;
        let per = samples.saturating_mul(12);
        if Some(out.len()) != batch.checked_mul(per) {
            return Err(Error::shape(
                "out",
                format!("({batch}, {samples}, 12)"),
                format!("{} values", out.len()),
            ));
        }
        let n = self.mixer.n_rotors();
        let bodies = match vehicles {
            Some(vehicles) => self.fleet_bodies(vehicles, batch)?,
            None => Vec::new(),
        };
        let has_effects = |v: &Vehicle| !v.motor.is_ideal() || !v.drag.is_zero();
        let effects = match vehicles {
            None => has_effects(&self.vehicle),
            Some(v) => v.iter().any(has_effects),
        } || extras.winds.iter().any(|w| !w.is_calm())
            || extras.rotor_speeds0.is_some();
        let (u0, speeds) = if effects {
            self.check_extras(vehicles, inputs, steps, extras, batch, samples, speeds)?
        } else {
            if speeds.is_some_and(|s| !s.is_empty()) {
                return Err(no_motor("speeds"));
            }
            (Vec::new(), None)
        };
        let fast = self.kernel();
        if cost.is_some() && effects && fast == Kernel::Reference {
            return Err(Error::invalid(
                "cost",
                "a fast kernel with motors, drag or wind (the reference path keeps no cost with them)",
                "kernel 'reference'",
            ));
        }
        if fast != Kernel::Reference {
            let fleet = match vehicles {
                None => task::Fleet::Shared(&self.body, &self.vehicle),
                Some(v) => task::Fleet::Each(&bodies, v),
            };
            let fx = task::EffectsJob {
                winds: extras.winds,
                u0: &u0,
            };
            let mut outcomes = vec![Ok(()); batch];
            let mut job = self.job(q0, steps, fleet, first, effects.then_some(&fx));
            job.cost = cost;
            let speeds = speeds.unwrap_or_default();
            let bad_speed = dispatch::rollout(
                fast,
                self.config.model,
                &job,
                inputs,
                n,
                out,
                speeds,
                &mut outcomes,
            );
            // The speeds of a deferred batch (`HeldBatch::deferred`): the kernels tested every
            // held row they read, and did not read on past the step at which a whole chunk
            // stopped. So a bad speed was read, or it is in a trajectory that stopped; the
            // failed trajectories in order name the first one.
            if bad_speed {
                inputs.check_deferred(None)?;
            }
            for (b, outcome) in outcomes.iter().enumerate() {
                if outcome.is_err() {
                    inputs.check_deferred(Some(b))?;
                }
            }
            return Ok(outcomes);
        }
        // The reference path reads the speeds one by one: a deferred batch is checked first.
        inputs.check_deferred(None)?;
        let sims = match vehicles {
            None => Vec::new(),
            Some(v) => v
                .iter()
                .map(|v| {
                    let sim = Simulator::new(v.clone(), self.config)?;
                    Ok(sim
                        .with_kernel(Kernel::Reference)?
                        .with_cancel(self.cancel.clone()))
                })
                .collect::<Result<Vec<_>>>()?,
        };
        let per_speeds = speeds.as_ref().map_or(0, |s| s.len() / batch.max(1));
        let mut speed_parts: Vec<Option<&mut [f64]>> = match speeds {
            Some(s) if per_speeds > 0 => s.chunks_mut(per_speeds).map(Some).collect(),
            _ => (0..batch).map(|_| None).collect(),
        };
        let one = |(b, ((chunk, x0), s)): Slot<'_, '_>| {
            let sim = sims.get(b).unwrap_or(self);
            if !effects {
                return match cost {
                    None => sim.reference_into(x0, &inputs.get(b), steps, first + b, chunk),
                    // Cost rollouts start at trajectory 0 (`first` = 0): `b` is the sink's slot.
                    Some(sink) => sim.rollout_cost_into(x0, &inputs.get(b), steps, b, chunk, sink),
                };
            }
            let wind = match extras.winds.len() {
                0 => Wind::Calm,
                1 => extras.winds[0],
                _ => extras.winds[b],
            };
            let extras = Extras {
                rotor_speeds0: (!u0.is_empty()).then(|| &u0[b * n..(b + 1) * n]),
                wind,
            };
            let input = inputs.get(b);
            sim.reference_effects(x0, &input, steps, &extras, first + b, chunk, s.take())
        };
        Ok(if sequential() {
            out.chunks_mut(per.max(1))
                .zip(q0)
                .zip(speed_parts.iter_mut())
                .enumerate()
                .map(one)
                .collect()
        } else {
            out.par_chunks_mut(per.max(1))
                .zip(q0.par_iter())
                .zip(speed_parts.par_iter_mut())
                .enumerate()
                .map(one)
                .collect()
        })
    }

    /// Checks the effects arguments of a batch (the wind of each trajectory, the motor speeds at
    /// `t = 0`, the buffer of motor speeds) and returns the motor speeds at `t = 0`, row-major
    /// `(batch, n_rotors)` (empty with ideal motors), and the buffer (`None` with ideal motors).
    #[allow(clippy::too_many_arguments)]
    fn check_extras<'s, B: InputBatch>(
        &self,
        vehicles: Option<&[Vehicle]>,
        inputs: &B,
        steps: usize,
        extras: &BatchExtras<'_>,
        batch: usize,
        samples: usize,
        speeds: Option<&'s mut [f64]>,
    ) -> Result<(Vec<f64>, Option<&'s mut [f64]>)> {
        let n = self.mixer.n_rotors();
        let motor_of = |b: usize| vehicles.map_or(&self.vehicle.motor, |v| &v[b].motor);
        let motor = !motor_of(0).is_ideal();
        if vehicles.is_some()
            && let Some(b) = (0..batch).find(|&b| motor_of(b).is_ideal() == motor)
            && b > 0
        {
            return Err(Error::invalid(
                format!("vehicles[{b}].motor.time_constant"),
                format!(
                    "{} as vehicles[0] (one batch has first-order motors or ideal ones, not both)",
                    if motor { "> 0" } else { "0" }
                ),
                motor_of(b).time_constant,
            ));
        }
        match extras.winds.len() {
            0 | 1 => {}
            k if k == batch => {}
            k => {
                return Err(Error::shape(
                    "wind",
                    format!("one wind, or {batch} (one per trajectory)"),
                    format!("{k} winds"),
                ))
            }
        }
        for (b, w) in extras.winds.iter().enumerate() {
            w.validate(steps).map_err(|e| match e {
                Error::InvalidParameter {
                    name,
                    expected,
                    got,
                } if extras.winds.len() > 1 => Error::InvalidParameter {
                    name: format!("{name} (trajectory {b})"),
                    expected,
                    got,
                },
                other => other,
            })?;
        }
        if !motor {
            if extras.rotor_speeds0.is_some() {
                return Err(no_motor("rotor_speeds0"));
            }
            if speeds.as_ref().is_some_and(|s| !s.is_empty()) {
                return Err(no_motor("speeds"));
            }
            return Ok((Vec::new(), None));
        }
        let u0 = match extras.rotor_speeds0 {
            Some(given) => {
                if Some(given.len()) != batch.checked_mul(n) {
                    return Err(Error::shape(
                        "rotor_speeds0",
                        format!("({batch}, {n})"),
                        format!("{} values", given.len()),
                    ));
                }
                crate::input::check_speeds(given, n, "rotor_speeds0")?;
                given.to_vec()
            }
            None => (0..batch)
                .flat_map(|b| {
                    let (m, input) = (motor_of(b), inputs.get(b));
                    (0..n)
                        .map(move |i| input.speed(i, 0, 0.0).clamp(m.speed_min, m.speed_max))
                        .collect::<Vec<_>>()
                })
                .collect(),
        };
        if let Some(s) = &speeds {
            let want = batch.checked_mul(samples).and_then(|v| v.checked_mul(n));
            if Some(s.len()) != want {
                return Err(Error::shape(
                    "speeds",
                    format!("({batch}, {samples}, {n})"),
                    format!("{} values", s.len()),
                ));
            }
        }
        Ok((u0, speeds))
    }
}

/// Checks vehicle `vehicles[b]` of a per-trajectory batch (errors name `vehicles[b].field`):
/// [`Vehicle::validate`], `n_rotors` rotors (the simulator's), and a motor the step `dt` can
/// integrate ([`Motor::validate_step`]). The one check of a fleet's vehicle: the batch rollouts
/// call it, and so can the stepper's `set_vehicles` (`stepper.rs`, which today repeats the first
/// two checks).
pub(crate) fn check_fleet_vehicle(b: usize, v: &Vehicle, n_rotors: usize, dt: f64) -> Result<()> {
    let named = |e: Error| match e {
        Error::InvalidParameter {
            name,
            expected,
            got,
        } => Error::InvalidParameter {
            name: format!("vehicles[{b}].{name}"),
            expected,
            got,
        },
        other => other,
    };
    v.validate().map_err(named)?;
    if v.n_rotors() != n_rotors {
        return Err(Error::invalid(
            format!("vehicles[{b}].rotors"),
            format!("{n_rotors} rotors (as the simulator's vehicle)"),
            v.n_rotors(),
        ));
    }
    v.motor.validate_step(dt).map_err(named)
}

/// One trajectory of a batch on the reference path: its index, its samples, its `q0` and its
/// motor speeds.
type Slot<'o, 's> = (
    usize,
    ((&'o mut [f64], &'o State), &'o mut Option<&'s mut [f64]>),
);

/// The error for a motor input given to a vehicle with the ideal motor.
fn no_motor(name: &str) -> Error {
    Error::invalid(
        name,
        "None for a vehicle without a first-order motor (motor.time_constant = 0)",
        "rotor speeds",
    )
}

/// The most threads a rollout may ask for.
pub const MAX_THREADS: usize = 1024;

/// Runs `work` on rayon's global pool (`None`, or `n` its size) or on a pool of `n` threads.
/// `threads` for a batch of `batch`, except that a single trajectory has nothing to share out:
/// it runs on the calling thread, whatever `threads` says (handing it to a pool and waiting costs
/// about 0.1 ms).
fn local_threads(threads: Option<usize>, batch: usize) -> Option<usize> {
    match threads {
        Some(n) if batch <= 1 && (1..=MAX_THREADS).contains(&n) => None,
        t => t,
    }
}

pub(crate) fn in_pool<T: Send>(
    threads: Option<usize>,
    work: impl FnOnce() -> T + Send,
) -> Result<T> {
    match threads {
        None => Ok(work()),
        Some(n) if !(1..=MAX_THREADS).contains(&n) => Err(Error::invalid(
            "threads",
            format!("an integer in 1..={MAX_THREADS} or None"),
            n,
        )),
        Some(n) if n == rayon::current_num_threads() => Ok(work()),
        // One thread: this one, with no pool to hand the work to and wait for.
        Some(1) => {
            SEQUENTIAL.set(true);
            let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(work));
            SEQUENTIAL.set(false);
            Ok(out.unwrap_or_else(|p| std::panic::resume_unwind(p)))
        }
        Some(n) => Ok(pool(n)?.install(work)),
    }
}

thread_local! {
    /// Set while a rollout asked for one thread runs on the calling thread.
    static SEQUENTIAL: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether the current rollout runs on this thread alone (`threads = Some(1)`).
pub(crate) fn sequential() -> bool {
    SEQUENTIAL.get()
}

/// Pools kept for the next rollouts that ask for the same thread count: starting a pool's
/// threads takes about as long as a short rollout. The [`POOLS_KEPT`] most recently used.
static POOLS: std::sync::Mutex<Vec<(usize, std::sync::Arc<rayon::ThreadPool>)>> =
    std::sync::Mutex::new(Vec::new());
const POOLS_KEPT: usize = 4;

/// A pool of `n` threads.
fn pool(n: usize) -> Result<std::sync::Arc<rayon::ThreadPool>> {
    // A panic elsewhere cannot leave the list inconsistent: use it as it is.
    let mut pools = POOLS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(i) = pools.iter().position(|(k, _)| *k == n) {
        let hit = pools.remove(i);
        let p = hit.1.clone();
        pools.push(hit);
        return Ok(p);
    }
    let p = std::sync::Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .thread_name(move |i| format!("fastrotor-{n}-{i}"))
            .build()
            .map_err(|e| Error::invalid("threads", "a thread count the OS can start", e))?,
    );
    if pools.len() == POOLS_KEPT {
        pools.remove(0);
    }
    pools.push((n, p.clone()));
    Ok(p)
}

/// The motor and the wind of one trajectory (DESIGN.md section 7).
pub(crate) struct Motion<'a> {
    pub motor: &'a Motor,
    pub wind: &'a Wind<'a>,
    /// Motor speeds at `t = 0`, rad/s (unused with the ideal motor).
    pub u0: &'a [f64],
}

/// The step loops of a model: [`Run::integrate`] and [`Run::integrate_effects`] for the
/// Euler-angle models, the quaternion loops [`Run::integrate_quat`] and
/// [`Run::integrate_quat_effects`] for [`NewtonEulerQuat`].
trait StepLoop {
    fn run<I: RotorInput>(
        &self,
        run: &Run<'_>,
        tab: &Tableau,
        input: &I,
        q0: &State,
        out: &mut [f64],
    ) -> Result<()>;

    #[allow(clippy::too_many_arguments)]
    fn run_effects<I: RotorInput>(
        &self,
        run: &Run<'_>,
        tab: &Tableau,
        input: &I,
        motion: &Motion<'_>,
        q0: &State,
        out: &mut [f64],
        speeds: Option<&mut [f64]>,
    ) -> Result<()>;
}

impl<M: Model> StepLoop for M {
    #[inline(always)]
    fn run<I: RotorInput>(
        &self,
        run: &Run<'_>,
        tab: &Tableau,
        input: &I,
        q0: &State,
        out: &mut [f64],
    ) -> Result<()> {
        run.integrate(self, tab, input, q0, out)
    }

    #[inline(always)]
    fn run_effects<I: RotorInput>(
        &self,
        run: &Run<'_>,
        tab: &Tableau,
        input: &I,
        motion: &Motion<'_>,
        q0: &State,
        out: &mut [f64],
        speeds: Option<&mut [f64]>,
    ) -> Result<()> {
        run.integrate_effects(self, tab, input, motion, q0, out, speeds)
    }
}

impl StepLoop for NewtonEulerQuat {
    #[inline(always)]
    fn run<I: RotorInput>(
        &self,
        run: &Run<'_>,
        tab: &Tableau,
        input: &I,
        q0: &State,
        out: &mut [f64],
    ) -> Result<()> {
        run.integrate_quat(self, tab, input, q0, out)
    }

    #[inline(always)]
    fn run_effects<I: RotorInput>(
        &self,
        run: &Run<'_>,
        tab: &Tableau,
        input: &I,
        motion: &Motion<'_>,
        q0: &State,
        out: &mut [f64],
        speeds: Option<&mut [f64]>,
    ) -> Result<()> {
        run.integrate_quat_effects(self, tab, input, motion, q0, out, speeds)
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
    cancel: &'a Cancel,
}

impl Run<'_> {
    /// The step loop, monomorphized per model and input.
    #[inline(never)]
    fn integrate<M: Model, I: RotorInput>(
        &self,
        model: &M,
        tab: &Tableau,
        input: &I,
        q0: &State,
        out: &mut [f64],
    ) -> Result<()> {
        let with_rate = model.options().rotor_acceleration;
        let check = SampleCheck::<f64>::new(model.options().sequence, self.dt, self.tol);
        let mut slot = 0;
        let mut record = |q: &State, out: &mut [f64]| {
            out[slot * 12..slot * 12 + 12].copy_from_slice(q.as_slice());
            slot += 1;
        };
        let result = (|| {
            let mut measure = check.check_state(q0, self.trajectory, 0, (0.0, 0.0))?;
            if self.record.keeps(0, self.steps) {
                record(q0, out);
            }
            let mut x = model.native_from_q(q0);
            for k in 0..self.steps {
                if self.cancel.polled_at(k) {
                    return Err(Error::Cancelled);
                }
                let t = k as f64 * self.dt;
                x = tab.step(t, self.dt, &x, |ts, xs| {
                    model.derivative(xs, &input.drive(self.mixer, k, ts, with_rate))
                });
                let step = k + 1;
                // Native and canonical states both hold eta in rows 3..6.
                measure = check.check_state(&x, self.trajectory, step, measure)?;
                // Convert to canonical q only for the samples that are kept.
                if self.record.keeps(step, self.steps) {
                    record(&model.q_from_native(&x), out);
                }
            }
            Ok(())
        })();
        if result.is_err() {
            out[slot * 12..].fill(f64::NAN);
        }
        result
    }

    /// The step loop with the effects of DESIGN.md section 7: the native state and the motor
    /// speeds `u` integrated together by the scheme (state `[x, u]`), with
    /// `u_dot_i = (clamp(u_cmd_i, u_min, u_max) - u_i) / tau_m` (an ideal motor keeps `u` out
    /// of the state and drives with the command), and the wind at every stage time.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn integrate_effects<M: Model, I: RotorInput>(
        &self,
        model: &M,
        tab: &Tableau,
        input: &I,
        motion: &Motion<'_>,
        q0: &State,
        out: &mut [f64],
        mut speeds: Option<&mut [f64]>,
    ) -> Result<()> {
        let check = SampleCheck::<f64>::new(model.options().sequence, self.dt, self.tol);
        let n = motion.u0.len();
        let ideal = motion.motor.is_ideal();
        let mut slot = 0;
        // Writes sample `slot` of q and of the motor speeds.
        let record = |slot: &mut usize,
                      q: &State,
                      z: &Augmented,
                      out: &mut [f64],
                      speeds: &mut Option<&mut [f64]>| {
            out[*slot * 12..*slot * 12 + 12].copy_from_slice(q.as_slice());
            if let Some(s) = speeds.as_deref_mut() {
                s[*slot * n..*slot * n + n].copy_from_slice(&z.as_slice()[12..12 + n]);
            }
            *slot += 1;
        };
        let result = (|| {
            let mut previous = check.check_state(q0, self.trajectory, 0, (0.0, 0.0))?;
            let mut z = Augmented::zeros();
            z.fixed_rows_mut::<12>(0)
                .copy_from(&model.native_from_q(q0));
            if !ideal {
                z.as_mut_slice()[12..12 + n].copy_from_slice(motion.u0);
            }
            if self.record.keeps(0, self.steps) {
                // q0 itself, not its round trip through native coordinates.
                record(&mut slot, q0, &z, out, &mut speeds);
            }
            for k in 0..self.steps {
                if self.cancel.polled_at(k) {
                    return Err(Error::Cancelled);
                }
                z = effects_step(model, self.mixer, tab, input, motion, k, self.dt, &z);
                let step = k + 1;
                let x: State = z.fixed_rows::<12>(0).into_owned();
                previous = check.check_state(&x, self.trajectory, step, previous)?;
                if !z.iter().all(|v| v.is_finite()) {
                    return Err(Error::NonFinite {
                        trajectory: self.trajectory,
                        step,
                        time: step as f64 * self.dt,
                    });
                }
                if self.record.keeps(step, self.steps) {
                    record(&mut slot, &model.q_from_native(&x), &z, out, &mut speeds);
                }
            }
            Ok(())
        })();
        if result.is_err() {
            out[slot * 12..].fill(f64::NAN);
            if let Some(s) = speeds {
                s[slot * n..].fill(f64::NAN);
            }
        }
        result
    }

    /// [`Run::integrate_quat`] with the effects of DESIGN.md section 7, as
    /// [`Run::integrate_effects`]: state `[x, u]`, `x` the 13 components of [`NewtonEulerQuat`]
    /// (the quaternion renormalized after each step, as [`NewtonEulerQuat::step`]), `u` the
    /// motor speeds; only finiteness checked.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn integrate_quat_effects<I: RotorInput>(
        &self,
        model: &NewtonEulerQuat,
        tab: &Tableau,
        input: &I,
        motion: &Motion<'_>,
        q0: &State,
        out: &mut [f64],
        mut speeds: Option<&mut [f64]>,
    ) -> Result<()> {
        let n = motion.u0.len();
        let ideal = motion.motor.is_ideal();
        let mut slot = 0;
        let record = |slot: &mut usize,
                      q: &State,
                      z: &QuatAugmented,
                      out: &mut [f64],
                      speeds: &mut Option<&mut [f64]>| {
            out[*slot * 12..*slot * 12 + 12].copy_from_slice(q.as_slice());
            if let Some(s) = speeds.as_deref_mut() {
                s[*slot * n..*slot * n + n].copy_from_slice(&z.as_slice()[13..13 + n]);
            }
            *slot += 1;
        };
        let result = (|| {
            check_finite(q0.as_slice(), self.trajectory, 0, self.dt)?;
            let mut z = QuatAugmented::zeros();
            z.fixed_rows_mut::<13>(0)
                .copy_from(&model.native_from_q(q0));
            if !ideal {
                z.as_mut_slice()[13..13 + n].copy_from_slice(motion.u0);
            }
            if self.record.keeps(0, self.steps) {
                record(&mut slot, q0, &z, out, &mut speeds);
            }
            let mut eta = q0.fixed_rows::<3>(3).into_owned();
            for k in 0..self.steps {
                if self.cancel.polled_at(k) {
                    return Err(Error::Cancelled);
                }
                z = effects_step(model, self.mixer, tab, input, motion, k, self.dt, &z);
                let step = k + 1;
                check_finite(z.as_slice(), self.trajectory, step, self.dt)?;
                let x: crate::models::QuatState = z.fixed_rows::<13>(0).into_owned();
                let q = model.q_from_native(&x, &eta);
                eta = q.fixed_rows::<3>(3).into_owned();
                if self.record.keeps(step, self.steps) {
                    record(&mut slot, &q, &z, out, &mut speeds);
                }
            }
            Ok(())
        })();
        if result.is_err() {
            out[slot * 12..].fill(f64::NAN);
            if let Some(s) = speeds {
                s[slot * n..].fill(f64::NAN);
            }
        }
        result
    }

    /// The step loop of [`NewtonEulerQuat`]: as [`Run::integrate`], with the quaternion
    /// renormalized after each step ([`NewtonEulerQuat::step`]), only finiteness checked (it has
    /// no singularity), and each kept sample's angles continued from the previous sample's
    /// (the previous step's, whether kept or not).
    #[inline(never)]
    fn integrate_quat<I: RotorInput>(
        &self,
        model: &NewtonEulerQuat,
        tab: &Tableau,
        input: &I,
        q0: &State,
        out: &mut [f64],
    ) -> Result<()> {
        let with_rate = model.options.rotor_acceleration;
        let mut slot = 0;
        let result = (|| {
            check_finite(q0.as_slice(), self.trajectory, 0, self.dt)?;
            if self.record.keeps(0, self.steps) {
                out[..12].copy_from_slice(q0.as_slice());
                slot += 1;
            }
            let mut x = model.native_from_q(q0);
            let mut eta = q0.fixed_rows::<3>(3).into_owned();
            for k in 0..self.steps {
                let t = k as f64 * self.dt;
                x = model.step(tab, t, self.dt, &x, |ts| {
                    input.drive(self.mixer, k, ts, with_rate)
                });
                let step = k + 1;
                check_finite(x.as_slice(), self.trajectory, step, self.dt)?;
                let q = model.q_from_native(&x, &eta);
                eta = q.fixed_rows::<3>(3).into_owned();
                if self.record.keeps(step, self.steps) {
                    out[slot * 12..slot * 12 + 12].copy_from_slice(q.as_slice());
                    slot += 1;
                }
            }
            Ok(())
        })();
        if result.is_err() {
            out[slot * 12..].fill(f64::NAN);
        }
        result
    }
}

/// A model whose native state has `N` components (12, or [`NewtonEulerQuat`]'s 13), as
/// [`effects_step`] integrates it together with the motor speeds.
pub(crate) trait NativeModel<const N: usize> {
    /// Whether the drive carries the rotor accelerations (`ModelOptions::rotor_acceleration`).
    fn with_rate(&self) -> bool;
    /// The native time derivative at `x` under `drive`.
    fn native_derivative(&self, x: &SVector<f64, N>, drive: &Drive) -> SVector<f64, N>;
    /// Restores the native state's invariant after a step (the quaternion's unit norm).
    #[inline(always)]
    fn after_step(&self, _x: &mut [f64]) {}
}

impl<M: Model> NativeModel<12> for M {
    #[inline(always)]
    fn with_rate(&self) -> bool {
        self.options().rotor_acceleration
    }

    #[inline(always)]
    fn native_derivative(&self, x: &State, drive: &Drive) -> State {
        self.derivative(x, drive)
    }
}

impl NativeModel<13> for NewtonEulerQuat {
    #[inline(always)]
    fn with_rate(&self) -> bool {
        self.options.rotor_acceleration
    }

    #[inline(always)]
    fn native_derivative(
        &self,
        x: &crate::models::QuatState,
        drive: &Drive,
    ) -> crate::models::QuatState {
        self.derivative(x, drive)
    }

    /// The quaternion (rows `3..7`) renormalized, as [`NewtonEulerQuat::step`].
    #[inline(always)]
    fn after_step(&self, x: &mut [f64]) {
        let mut quat = nalgebra::Vector4::from_column_slice(&x[3..7]);
        let norm = quat.norm();
        quat.unscale_mut(norm);
        x[3..7].copy_from_slice(quat.as_slice());
    }
}

/// One step of [`Run::integrate_effects`] and [`Run::integrate_quat_effects`] (and of the
/// stepper's reference path with the effects, `stepper.rs`): the state `z = [x, u]` (the
/// model's `N` native components, then the `motion.u0.len()` motor speeds; `Z` = [`Augmented`]'s
/// or [`QuatAugmented`]'s length) at step `k` advanced by the tableau under `input`, then the
/// model's [`NativeModel::after_step`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn effects_step<const N: usize, const Z: usize, M: NativeModel<N>, I: RotorInput>(
    model: &M,
    mixer: &Mixer,
    tab: &Tableau,
    input: &I,
    motion: &Motion<'_>,
    k: usize,
    dt: f64,
    z: &SVector<f64, Z>,
) -> SVector<f64, Z> {
    let n = motion.u0.len();
    let with_rate = model.with_rate();
    let mut z = tab.step(k as f64 * dt, dt, z, |ts, zs| {
        let x: SVector<f64, N> = zs.fixed_rows::<N>(0).into_owned();
        let mut zd = SVector::<f64, Z>::zeros();
        let drive = effects_drive(
            mixer,
            input,
            motion,
            k,
            ts,
            &zs.as_slice()[N..N + n],
            &mut zd.as_mut_slice()[N..N + n],
            with_rate,
        );
        zd.fixed_rows_mut::<N>(0)
            .copy_from(&model.native_derivative(&x, &drive));
        zd
    });
    model.after_step(&mut z.as_mut_slice()[..N]);
    z
}

/// The drive at stage time `ts` of step `k` with the effects of DESIGN.md section 7: with
/// the ideal motor the commands' (`speeds` and `rates` unused), else the motor speeds
/// `speeds` with their rates `u_dot_i = (clamp(u_cmd_i, u_min, u_max) - u_i) / tau_m`
/// written into `rates`; the wind at `ts`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn effects_drive<I: RotorInput>(
    mixer: &Mixer,
    input: &I,
    motion: &Motion<'_>,
    k: usize,
    ts: f64,
    speeds: &[f64],
    rates: &mut [f64],
    with_rate: bool,
) -> Drive {
    let motor = motion.motor;
    let mut drive = if motor.is_ideal() {
        input.drive(mixer, k, ts, with_rate)
    } else {
        for i in 0..speeds.len() {
            rates[i] = motor.speed_rate(input.speed(i, k, ts), speeds[i]);
        }
        if with_rate {
            mixer.drive_with_rate(|i| speeds[i], |i| rates[i])
        } else {
            mixer.drive(|i| speeds[i])
        }
    };
    drive.wind = motion.wind.at(k, ts).into();
    drive
}

/// A non-finite error at `step` if any of `x` is not finite.
#[inline(always)]
pub(crate) fn check_finite(x: &[f64], trajectory: usize, step: usize, dt: f64) -> Result<()> {
    if x.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinite {
            trajectory,
            step,
            time: step as f64 * dt,
        })
    }
}
