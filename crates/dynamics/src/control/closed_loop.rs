//! Closed-loop rollouts: a plant model integrated in Rust under the sampled controller, one
//! trajectory or a batch (rayon, one gain set per trajectory), and the stability verdict.
//!
//! Timing: the plant is integrated with step `dt` by the configured scheme; the controller runs
//! every `control_every` steps (period `T_c = control_every dt`) at `t_k = k T_c` from the
//! canonical state at that instant, and its rotor speeds are held until the next update
//! (zero-order hold: the drive is constant over the period). Control sample `k` is also the
//! record row `k` (every `record_every`-th), and a last update at the final time is made for
//! the record and the verdict only.
//!
//! Stability criterion ([`Criterion`], the one the margins use): a trajectory is *bounded* when,
//! at every control sample, the state is finite, the middle Euler angle is farther than
//! `singularity_tolerance` from its singular value, the attitude error
//! `max_i |wrap(eta_ref - eta)_i|` stays below `max_attitude_error` (0.5 rad by default), and
//! (with `saturation_after_transient`, the default) no rotor is saturated at a control sample
//! at or after the transient. The last condition catches the sampled-data instability of a
//! too-fast attitude loop: it grows into a bang-bang limit cycle at the control rate, every
//! sample saturated, whose attitude amplitude is tiny — bounded, but not the designed loop.
//! A trajectory that violates the criterion is *unstable*: the violation is reported in its
//! [`Status`], never raised, and (with `stop_on_violation`) the trajectory stops there, its
//! remaining record rows NaN. A non-finite or singular state always stops it.
//!
//! The same [`Session`] (controller state, stability monitor, record) drives the Rust plants
//! here and any external plant (the Python MuJoCo plant).

use rayon::prelude::*;

use crate::control::controller::{
    Compensation, ControlOutput, Controller, ControllerConfig, ControllerState, Gains,
};
use crate::control::margin::{search_margin, MarginResult, MarginSearch};
use crate::control::reference::Reference;
use crate::error::{Error, Result};
use crate::models::{
    EulerLagrange, Model, ModelKind, ModelOptions, NewtonEuler, RevisedEulerLagrange, State,
};
use crate::scheme::{Scheme, Tableau, ODE1, ODE2, ODE3, ODE4, ODE5};
use crate::sequence::EulerSequence;
use crate::vehicle::{Mixer, Vehicle};

/// When a trajectory counts as unstable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Criterion {
    /// Largest admissible attitude error `max_i |e_i|`, rad (default 0.5).
    pub max_attitude_error: f64,
    /// Stop a trajectory at its first violation (default true; false keeps integrating until the
    /// state is non-finite or singular, to see the divergence).
    pub stop_on_violation: bool,
    /// Distance of the middle Euler angle from its singular value that stops a trajectory, rad
    /// (default 1e-6).
    pub singularity_tolerance: f64,
    /// A rotor saturated at a control sample at or after the transient is a violation
    /// (default true).
    pub saturation_after_transient: bool,
}

impl Default for Criterion {
    fn default() -> Self {
        Self {
            max_attitude_error: 0.5,
            stop_on_violation: true,
            singularity_tolerance: 1e-6,
            saturation_after_transient: true,
        }
    }
}

impl Criterion {
    fn validate(&self) -> Result<()> {
        if self.max_attitude_error.is_nan() || self.max_attitude_error <= 0.0 {
            return Err(Error::invalid(
                "max_attitude_error",
                "an angle > 0 (rad)",
                self.max_attitude_error,
            ));
        }
        if !(self.singularity_tolerance.is_finite() && self.singularity_tolerance >= 0.0) {
            return Err(Error::invalid(
                "singularity_tolerance",
                "a finite number >= 0 (rad)",
                self.singularity_tolerance,
            ));
        }
        Ok(())
    }
}

/// How a closed-loop trajectory ended.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Status {
    /// Bounded over the whole run (stable by the [`Criterion`]).
    #[default]
    Bounded,
    /// The attitude error first exceeded the limit at `time` (s), with value `error` (rad).
    AttitudeLimit {
        /// Time of the first violation, s.
        time: f64,
        /// `max_i |e_i|` there, rad.
        error: f64,
    },
    /// The state became non-finite at `time` (s).
    NonFinite {
        /// Time of the first non-finite control sample, s.
        time: f64,
    },
    /// A rotor was saturated after the transient, first at `time` (s).
    Saturated {
        /// Time of the first saturated sample after the transient, s.
        time: f64,
    },
    /// The middle Euler angle reached its singular value at `time` (s).
    Singularity {
        /// Time, s.
        time: f64,
        /// The middle angle `eta2`, rad.
        angle: f64,
    },
}

impl Status {
    /// `true` for [`Status::Bounded`].
    pub fn is_stable(&self) -> bool {
        matches!(self, Status::Bounded)
    }

    /// `"bounded"`, `"attitude_limit"`, `"saturated"`, `"non_finite"` or `"singularity"`.
    pub fn name(&self) -> &'static str {
        match self {
            Status::Bounded => "bounded",
            Status::AttitudeLimit { .. } => "attitude_limit",
            Status::Saturated { .. } => "saturated",
            Status::NonFinite { .. } => "non_finite",
            Status::Singularity { .. } => "singularity",
        }
    }

    /// Time of the violation, s (`None` when bounded).
    pub fn time(&self) -> Option<f64> {
        match *self {
            Status::Bounded => None,
            Status::AttitudeLimit { time, .. }
            | Status::Saturated { time }
            | Status::NonFinite { time }
            | Status::Singularity { time, .. } => Some(time),
        }
    }
}

/// What a closed-loop trajectory measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Summary {
    /// The verdict (the first violation).
    pub status: Status,
    /// `max_k max_i |e_i(t_k)|` over the control samples that were run, rad.
    pub max_attitude_error: f64,
    /// Position RMSE `sqrt(mean_k |p_ref - p|^2)` over the control samples with
    /// `t_k >= transient`, m (NaN when none were run).
    pub position_rmse: f64,
    /// Attitude RMSE `sqrt(mean_k |e|^2)` over the same samples, rad.
    pub attitude_rmse: f64,
    /// Number of control samples with at least one rotor saturated.
    pub saturated_samples: usize,
    /// Number of control samples run.
    pub control_samples: usize,
    /// Number of samples in the RMSE.
    pub rmse_samples: usize,
}

/// The recorded rows of a trajectory (row-major, one row per recorded control sample; rows
/// after a stop are NaN).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Records {
    /// Number of rows.
    pub rows: usize,
    /// Number of rotors.
    pub n_rotors: usize,
    /// Times, s: `(rows,)`.
    pub t: Vec<f64>,
    /// Canonical states: `(rows, 12)`.
    pub q: Vec<f64>,
    /// Reference positions, m: `(rows, 3)`.
    pub p_ref: Vec<f64>,
    /// Desired attitudes, rad: `(rows, 3)`.
    pub eta_ref: Vec<f64>,
    /// Attitude errors `wrap(eta_ref - eta)`, rad: `(rows, 3)`.
    pub attitude_error: Vec<f64>,
    /// Commanded rotor speeds (held over the following period), rad/s: `(rows, n_rotors)`.
    pub u: Vec<f64>,
    /// Number of rotors saturated: `(rows,)`.
    pub saturated: Vec<f64>,
}

impl Records {
    /// Room for `rows` rows, all NaN, or an error naming `steps` when the record's size
    /// overflows or cannot be allocated (instead of aborting the process).
    fn with_rows(rows: usize, n_rotors: usize) -> Result<Self> {
        let too_big = |what: String| {
            Error::invalid(
                "steps",
                "a closed loop whose record fits in memory (record fewer rows with a larger \
                 record_every, or record_every=None)",
                what,
            )
        };
        let nan = |width: usize| -> Result<Vec<f64>> {
            let len = rows
                .checked_mul(width)
                .ok_or_else(|| too_big(format!("{rows} rows of {width} doubles")))?;
            let mut v = Vec::new();
            v.try_reserve_exact(len).map_err(|_| {
                too_big(format!(
                    "{rows} rows of {width} doubles ({:.3e} bytes, allocation failed)",
                    len as f64 * 8.0
                ))
            })?;
            v.resize(len, f64::NAN);
            Ok(v)
        };
        Ok(Self {
            rows,
            n_rotors,
            t: nan(1)?,
            q: nan(12)?,
            p_ref: nan(3)?,
            eta_ref: nan(3)?,
            attitude_error: nan(3)?,
            u: nan(n_rotors)?,
            saturated: nan(1)?,
        })
    }

    fn put(&mut self, row: usize, t: f64, q: &State, out: &ControlOutput, u: &[f64]) {
        if row >= self.rows {
            return;
        }
        self.t[row] = t;
        self.q[row * 12..row * 12 + 12].copy_from_slice(q.as_slice());
        self.p_ref[row * 3..row * 3 + 3].copy_from_slice(out.reference.p.as_slice());
        self.eta_ref[row * 3..row * 3 + 3].copy_from_slice(out.eta_ref.as_slice());
        self.attitude_error[row * 3..row * 3 + 3].copy_from_slice(out.attitude_error.as_slice());
        let n = self.n_rotors;
        self.u[row * n..row * n + n].copy_from_slice(u);
        self.saturated[row] = out.saturated as f64;
    }
}

/// A finished trajectory: its summary and, if requested, its record.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// What was measured.
    pub summary: Summary,
    /// The record (`None` when not requested).
    pub records: Option<Records>,
}

/// The controller side of one closed-loop trajectory: the controller's state, the gains, the
/// stability monitor and the optional record. Call [`Session::update`] once per control period
/// with the plant's state; the plant holds the returned speeds until the next call.
#[derive(Clone, Debug)]
pub struct Session {
    gains: Gains,
    state: ControllerState,
    period: f64,
    transient: f64,
    criterion: Criterion,
    sample: usize,
    record_every: usize,
    records: Option<Records>,
    summary: Summary,
    stopped: bool,
    sum_p2: f64,
    sum_e2: f64,
    measure: Option<f64>,
}

impl Session {
    /// A session of `controller` for a trajectory starting at `q0`, with control period `period`
    /// (s), RMSE from `transient` (s) on, and a record of every `record_every`-th sample with
    /// room for `record_rows` rows (`record_rows = 0`: no record).
    pub fn new(
        controller: &Controller,
        gains: Gains,
        q0: &State,
        period: f64,
        transient: f64,
        criterion: Criterion,
        record: (usize, usize),
    ) -> Result<Self> {
        gains.validate()?;
        criterion.validate()?;
        if !(period.is_finite() && period > 0.0) {
            return Err(Error::invalid(
                "period",
                "a finite control period > 0 (s)",
                period,
            ));
        }
        if !transient.is_finite() {
            return Err(Error::invalid("transient", "a finite time (s)", transient));
        }
        let (record_every, rows) = record;
        if record_every == 0 {
            return Err(Error::invalid("record_every", "an integer >= 1", 0));
        }
        Ok(Self {
            gains,
            state: controller.start(q0),
            period,
            transient,
            criterion,
            sample: 0,
            record_every,
            records: (rows > 0)
                .then(|| Records::with_rows(rows, controller.allocator().n_rotors()))
                .transpose()?,
            summary: Summary::default(),
            stopped: false,
            sum_p2: 0.0,
            sum_e2: 0.0,
            measure: None,
        })
    }

    /// Time of the next update, s.
    pub fn time(&self) -> f64 {
        self.sample as f64 * self.period
    }

    /// `true` once the trajectory must stop (a hard failure, or a violation with
    /// `stop_on_violation`).
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// The current verdict.
    pub fn status(&self) -> Status {
        self.summary.status
    }

    /// The controller's state.
    pub fn state(&self) -> &ControllerState {
        &self.state
    }

    /// Marks the trajectory non-finite at `time` (for plants that fail between updates).
    pub fn fail_non_finite(&mut self, time: f64) {
        if self.summary.status.is_stable() {
            self.summary.status = Status::NonFinite { time };
        }
        self.stopped = true;
    }

    /// One control update from the plant's canonical state `q` at [`Session::time`]: checks the
    /// state (finite; middle angle not at, nor across since the last update, its singular
    /// value), computes the rotor speeds, updates the verdict, the RMSE and the record, and
    /// returns the speeds (the previous ones, unchanged, if the state is non-finite or singular).
    pub fn update<R: Reference + ?Sized>(
        &mut self,
        controller: &Controller,
        reference: &R,
        q: &State,
    ) -> &[f64] {
        let t = self.time();
        let seq = controller.sequence();
        if !q.iter().all(|x| x.is_finite()) {
            self.fail_non_finite(t);
            self.sample += 1;
            return &self.state.u;
        }
        let measure = seq.singularity_measure(q[4]);
        let crossed = self.measure.is_some_and(|m| m * measure < 0.0);
        self.measure = Some(measure);
        if crossed || measure.abs().min(1.0).asin() <= self.criterion.singularity_tolerance {
            if self.summary.status.is_stable() {
                self.summary.status = Status::Singularity {
                    time: t,
                    angle: q[4],
                };
            }
            self.stopped = true;
            self.sample += 1;
            return &self.state.u;
        }
        let out = controller.update(&mut self.state, t, self.period, q, reference, &self.gains);
        let err = out.attitude_error.amax();
        let s = &mut self.summary;
        s.control_samples += 1;
        s.max_attitude_error = s.max_attitude_error.max(err);
        if out.saturated > 0 {
            s.saturated_samples += 1;
        }
        let after = t >= self.transient - 1e-9 * self.period;
        if after {
            self.sum_p2 += out.position_error.norm_squared();
            self.sum_e2 += out.attitude_error.norm_squared();
            s.rmse_samples += 1;
        }
        let violation = if err.is_nan() || err >= self.criterion.max_attitude_error {
            Some(Status::AttitudeLimit {
                time: t,
                error: err,
            })
        } else if after && out.saturated > 0 && self.criterion.saturation_after_transient {
            Some(Status::Saturated { time: t })
        } else {
            None
        };
        if let Some(v) = violation {
            if s.status.is_stable() {
                s.status = v;
            }
            if self.criterion.stop_on_violation || !err.is_finite() {
                self.stopped = true;
            }
        }
        if self.sample.is_multiple_of(self.record_every)
            && let Some(rec) = self.records.as_mut()
        {
            rec.put(self.sample / self.record_every, t, q, &out, &self.state.u);
        }
        self.sample += 1;
        &self.state.u
    }

    /// The summary so far.
    pub fn summary(&self) -> Summary {
        let mut s = self.summary;
        let n = s.rmse_samples as f64;
        s.position_rmse = if s.rmse_samples > 0 {
            (self.sum_p2 / n).sqrt()
        } else {
            f64::NAN
        };
        s.attitude_rmse = if s.rmse_samples > 0 {
            (self.sum_e2 / n).sqrt()
        } else {
            f64::NAN
        };
        s
    }

    /// The summary and the record.
    pub fn finish(self) -> Outcome {
        Outcome {
            summary: self.summary(),
            records: self.records,
        }
    }

    /// The record so far.
    pub fn records(&self) -> Option<&Records> {
        self.records.as_ref()
    }
}

/// Settings of closed-loop rollouts (a plain parameter struct; every field has a default).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosedLoopConfig {
    /// The plant model (default Newton-Euler).
    pub plant: ModelKind,
    /// The plant's scheme (default `ode3`).
    pub scheme: Scheme,
    /// Plant step, s (default 1e-3).
    pub dt: f64,
    /// Plant options: sequence, gyroscopic torque (default on), rotor-acceleration reaction.
    pub options: ModelOptions,
    /// Plant steps per control period (default 2: 500 Hz control at the 1 ms step).
    pub control_every: usize,
    /// Samples of the RMSE start at this time, s (default 5).
    pub transient: f64,
    /// The stability criterion.
    pub criterion: Criterion,
}

impl Default for ClosedLoopConfig {
    fn default() -> Self {
        Self {
            plant: ModelKind::NewtonEuler,
            scheme: Scheme::Ode3,
            dt: 1e-3,
            options: ModelOptions::default(),
            control_every: 2,
            transient: 5.0,
            criterion: Criterion::default(),
        }
    }
}

impl ClosedLoopConfig {
    /// The control period `control_every dt`, s.
    pub fn period(&self) -> f64 {
        self.control_every as f64 * self.dt
    }
}

/// Which attitude gains a margin search scales.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GainScaling {
    /// `kp`, `ki` and `kd` of the attitude loop together.
    Attitude,
    /// The attitude `ki` alone (as the paper's Fig. 3).
    AttitudeKi,
}

impl GainScaling {
    /// Both, in the order attitude, ki.
    pub const ALL: [GainScaling; 2] = [Self::Attitude, Self::AttitudeKi];

    /// The gains `base` scaled by `scale`.
    pub fn apply(self, base: &Gains, scale: f64) -> Gains {
        match self {
            Self::Attitude => base.scale_attitude(scale),
            Self::AttitudeKi => base.scale_attitude_ki(scale),
        }
    }

    /// `"attitude"` or `"ki"`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Attitude => "attitude",
            Self::AttitudeKi => "ki",
        }
    }
}

impl std::str::FromStr for GainScaling {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|g| s.eq_ignore_ascii_case(g.name()))
            .ok_or_else(|| {
                Error::invalid(
                    "scaling",
                    "'attitude' (kp, ki, kd together) or 'ki'",
                    format!("{s:?}"),
                )
            })
    }
}

/// A vehicle, its controller and the closed-loop settings, validated once.
///
/// ```
/// use fastrotor_dynamics::control::{ClosedLoop, ClosedLoopConfig, ControllerConfig, Gains, Helix, YawMode};
/// use fastrotor_dynamics::{State, Vehicle};
/// use nalgebra::Vector3;
/// let v = Vehicle::paper();
/// let cl = ClosedLoop::new(&v, ClosedLoopConfig::default(), ControllerConfig::for_vehicle(&v)).unwrap();
/// let helix = Helix { start: Vector3::zeros(), radius: 1.0, rate: 0.5, climb: 0.1, yaw: YawMode::Held(0.0) };
/// let out = cl.run(&State::zeros(), &helix, &Gains::triple_pole(2.0, 10.0), 6000, None).unwrap();
/// assert!(out.summary.status.is_stable());
/// assert!(out.summary.position_rmse < 0.05);
/// ```
#[derive(Clone, Debug)]
pub struct ClosedLoop {
    controller: Controller,
    mixer: Mixer,
    body: crate::vehicle::RigidBody,
    motor: crate::effects::Motor,
    config: ClosedLoopConfig,
    cancel: crate::Cancel,
}

impl ClosedLoop {
    /// Validates the vehicle, the plant settings and the controller settings.
    pub fn new(
        vehicle: &Vehicle,
        config: ClosedLoopConfig,
        controller: ControllerConfig,
    ) -> Result<Self> {
        if !(config.dt.is_finite() && config.dt > 0.0) {
            return Err(Error::invalid("dt", "a finite step > 0 (s)", config.dt));
        }
        if !config.plant.has_euler_singularity() {
            return Err(Error::invalid(
                "plant",
                "one of 'ne', 'el', 'rel' (the closed loop does not fly 'ne-quat' yet)",
                config.plant.name(),
            ));
        }
        if config.control_every == 0 {
            return Err(Error::invalid("control_every", "an integer >= 1", 0));
        }
        if !config.transient.is_finite() {
            return Err(Error::invalid(
                "transient",
                "a finite time (s)",
                config.transient,
            ));
        }
        config.criterion.validate()?;
        vehicle.motor.validate_step(config.dt)?;
        Ok(Self {
            controller: Controller::new(vehicle, config.options.sequence, controller)?,
            mixer: vehicle.mixer()?,
            body: vehicle.body()?,
            motor: vehicle.motor,
            config,
            cancel: crate::Cancel::default(),
        })
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The settings.
    pub fn config(&self) -> &ClosedLoopConfig {
        &self.config
    }

    /// The compensation model of the controller.
    pub fn compensation(&self) -> Compensation {
        self.controller.config().compensation
    }

    /// This closed loop with its runs (and batches and margin searches) polling `cancel`
    /// ([`crate::cancel`]): once it is cancelled, they stop within
    /// [`POLL_STEPS`](crate::cancel::POLL_STEPS) steps and return [`Error::Cancelled`].
    pub fn with_cancel(mut self, cancel: crate::Cancel) -> Self {
        self.cancel = cancel;
        self
    }

    /// The sequence of the angles.
    pub fn sequence(&self) -> EulerSequence {
        self.config.options.sequence
    }

    /// Checks `steps` and `record_every`; returns the number of record rows.
    pub fn record_rows(&self, steps: usize, record_every: Option<usize>) -> Result<usize> {
        let every = self.config.control_every;
        if !steps.is_multiple_of(every) {
            return Err(Error::invalid(
                "steps",
                format!("a multiple of control_every = {every}"),
                steps,
            ));
        }
        let samples = steps / every;
        match record_every {
            None => Ok(0),
            Some(0) => Err(Error::invalid("record_every", "an integer >= 1", 0)),
            Some(k) if !samples.is_multiple_of(k) => Err(Error::invalid(
                "record_every",
                format!("a divisor of the number of control periods {samples}"),
                k,
            )),
            Some(k) => Ok(samples / k + 1),
        }
    }

    /// The controller side of one trajectory of `steps` plant steps from `q0` with `gains`, on
    /// a plant stepped elsewhere (e.g. MuJoCo): this loop's controller, control period,
    /// transient and criterion, recording every `record_every`-th control sample (`None`:
    /// summary only). `steps` must be a multiple of `control_every` and `record_every` must
    /// divide the number of control periods ([`ClosedLoop::record_rows`]).
    pub fn session(
        &self,
        q0: &State,
        gains: &Gains,
        steps: usize,
        record_every: Option<usize>,
    ) -> Result<Session> {
        let rows = self.record_rows(steps, record_every)?;
        if !q0.iter().all(|x| x.is_finite()) {
            return Err(Error::invalid(
                "q0",
                "a finite state",
                format!("{:?}", q0.as_slice()),
            ));
        }
        Session::new(
            &self.controller,
            *gains,
            q0,
            self.config.period(),
            self.config.transient,
            self.config.criterion,
            (record_every.unwrap_or(1), rows),
        )
    }

    /// Runs one trajectory of `steps` plant steps from `q0` tracking `reference` with `gains`;
    /// records every `record_every`-th control sample (`None`: summary only). Errors only for
    /// bad arguments; a diverging trajectory is reported in its [`Status`].
    pub fn run<R: Reference + ?Sized>(
        &self,
        q0: &State,
        reference: &R,
        gains: &Gains,
        steps: usize,
        record_every: Option<usize>,
    ) -> Result<Outcome> {
        let session = self.session(q0, gains, steps, record_every)?;
        self.integrate_dispatch(session, q0, reference, steps)
    }

    /// Runs one trajectory per gain set in parallel (rayon; `threads`: `None` the global pool,
    /// `Some(n)` a pool of `n`), all from `q0` on `reference`. The outcomes are in the order of
    /// `gains` and bit-identical to one-by-one [`ClosedLoop::run`]s.
    pub fn run_batch<R: Reference + ?Sized>(
        &self,
        q0: &State,
        reference: &R,
        gains: &[Gains],
        steps: usize,
        record_every: Option<usize>,
        threads: Option<usize>,
    ) -> Result<Vec<Outcome>> {
        self.record_rows(steps, record_every)?;
        for g in gains {
            g.validate()?;
        }
        let one = |g: &Gains| self.run(q0, reference, g, steps, record_every);
        let work = || -> Result<Vec<Outcome>> {
            if crate::rollout::sequential() {
                gains.iter().map(one).collect()
            } else {
                gains.par_iter().map(one).collect()
            }
        };
        crate::rollout::in_pool(threads, work)?
    }

    /// The stability margin of the attitude loop: the largest `scale` of `scaling` applied to
    /// `base` for which the trajectory from `q0` stays bounded for `steps` steps, found by
    /// [`search_margin`] over batched sweeps ([`ClosedLoop::run_batch`]).
    #[allow(clippy::too_many_arguments)]
    pub fn stability_margin<R: Reference + ?Sized>(
        &self,
        q0: &State,
        reference: &R,
        base: &Gains,
        scaling: GainScaling,
        steps: usize,
        search: &MarginSearch,
        threads: Option<usize>,
    ) -> Result<MarginResult> {
        search_margin(search, |scales: &[f64]| -> Result<Vec<bool>> {
            let gains: Vec<Gains> = scales.iter().map(|&s| scaling.apply(base, s)).collect();
            Ok(self
                .run_batch(q0, reference, &gains, steps, None, threads)?
                .iter()
                .map(|o| o.summary.status.is_stable())
                .collect())
        })
    }

    fn integrate_dispatch<R: Reference + ?Sized>(
        &self,
        session: Session,
        q0: &State,
        reference: &R,
        steps: usize,
    ) -> Result<Outcome> {
        let (body, opts) = (self.body, self.config.options);
        macro_rules! scheme {
            ($model:expr) => {
                match self.config.scheme {
                    Scheme::Ode1 => self.integrate(&$model, &ODE1, session, q0, reference, steps),
                    Scheme::Ode2 => self.integrate(&$model, &ODE2, session, q0, reference, steps),
                    Scheme::Ode3 => self.integrate(&$model, &ODE3, session, q0, reference, steps),
                    Scheme::Ode4 => self.integrate(&$model, &ODE4, session, q0, reference, steps),
                    Scheme::Ode5 => self.integrate(&$model, &ODE5, session, q0, reference, steps),
                }
            };
        }
        match self.config.plant {
            ModelKind::NewtonEuler => scheme!(NewtonEuler::new(body, opts)),
            ModelKind::EulerLagrange => scheme!(EulerLagrange::new(body, opts)),
            ModelKind::RevisedEulerLagrange => scheme!(RevisedEulerLagrange::new(body, opts)),
            // Rejected by `ClosedLoop::new`.
            ModelKind::NewtonEulerQuat => unreachable!("'ne-quat' is not a closed-loop plant"),
        }
    }

    /// The step loop, monomorphized per plant model (the scheme is its tableau). Allocates nothing.
    #[inline(never)]
    fn integrate<M: Model, R: Reference + ?Sized>(
        &self,
        model: &M,
        tab: &Tableau,
        mut session: Session,
        q0: &State,
        reference: &R,
        steps: usize,
    ) -> Result<Outcome> {
        if !self.motor.is_ideal() {
            return self.integrate_motor(model, tab, session, q0, reference, steps);
        }
        let dt = self.config.dt;
        let every = self.config.control_every;
        let mut x = model.native_from_q(q0);
        let mut drive = self.mixer.drive(|i| session.state().u[i]);
        for k in 0..steps {
            if self.cancel.polled_at(k) {
                return Err(Error::Cancelled);
            }
            if k % every == 0 {
                let q = model.q_from_native(&x);
                session.update(&self.controller, reference, &q);
                if session.stopped() {
                    return Ok(session.finish());
                }
                let u = &session.state().u;
                drive = self.mixer.drive(|i| u[i]);
            }
            x = tab.step(k as f64 * dt, dt, &x, |_, xs| model.derivative(xs, &drive));
            if !x.iter().all(|v| v.is_finite()) {
                session.fail_non_finite((k + 1) as f64 * dt);
                return Ok(session.finish());
            }
        }
        let q = model.q_from_native(&x);
        session.update(&self.controller, reference, &q);
        Ok(session.finish())
    }

    /// The step loop with the vehicle's first-order motor (DESIGN.md section 7): the rotor
    /// commands are held over each control period, the motor speeds (starting at the first
    /// command, clamped) ride with the native state through the scheme, and the plant is driven
    /// by them and, with the rotor-acceleration option, by their rates.
    #[inline(never)]
    fn integrate_motor<M: Model, R: Reference + ?Sized>(
        &self,
        model: &M,
        tab: &Tableau,
        mut session: Session,
        q0: &State,
        reference: &R,
        steps: usize,
    ) -> Result<Outcome> {
        use crate::rollout::Augmented;
        let dt = self.config.dt;
        let every = self.config.control_every;
        let motor = self.motor;
        let n = self.mixer.n_rotors();
        let with_rate = self.config.options.rotor_acceleration;
        let mut z = Augmented::zeros();
        z.fixed_rows_mut::<12>(0)
            .copy_from(&model.native_from_q(q0));
        let mut command = [0.0; crate::vehicle::MAX_MOTOR_ROTORS];
        for (i, u) in session.state().u.iter().enumerate().take(n) {
            command[i] = *u;
            z[12 + i] = u.clamp(motor.speed_min, motor.speed_max);
        }
        for k in 0..steps {
            if self.cancel.polled_at(k) {
                return Err(Error::Cancelled);
            }
            if k % every == 0 {
                let x: State = z.fixed_rows::<12>(0).into_owned();
                session.update(&self.controller, reference, &model.q_from_native(&x));
                if session.stopped() {
                    return Ok(session.finish());
                }
                command[..n].copy_from_slice(&session.state().u[..n]);
            }
            z = tab.step(k as f64 * dt, dt, &z, |_, zs| {
                let x: State = zs.fixed_rows::<12>(0).into_owned();
                let mut zd = Augmented::zeros();
                for i in 0..n {
                    zd[12 + i] = motor.speed_rate(command[i], zs[12 + i]);
                }
                let drive = if with_rate {
                    self.mixer.drive_with_rate(|i| zs[12 + i], |i| zd[12 + i])
                } else {
                    self.mixer.drive(|i| zs[12 + i])
                };
                zd.fixed_rows_mut::<12>(0)
                    .copy_from(&model.derivative(&x, &drive));
                zd
            });
            if !z.iter().all(|v| v.is_finite()) {
                session.fail_non_finite((k + 1) as f64 * dt);
                return Ok(session.finish());
            }
        }
        let x: State = z.fixed_rows::<12>(0).into_owned();
        session.update(&self.controller, reference, &model.q_from_native(&x));
        Ok(session.finish())
    }
}
