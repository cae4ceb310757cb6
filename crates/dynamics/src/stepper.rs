//! A stateful batched stepper: `B` trajectories whose native states stay here between calls,
//! advanced by [`Stepper::step`] under rotor speeds the caller chooses from the current state
//! (a policy, a model-predictive controller, hardware in the loop).
//!
//! Each call holds its `(B, n_rotors)` speeds over its steps (the zero-order hold of a held
//! array, docs/design.md section 4). The native state is never rebuilt from `q` between calls,
//! so stepping `N` steps in any number of calls is **bit-identical** to one
//! [`Simulator::rollout`] on the reference kernel with the same held rows: the same tableau,
//! the same derivative, the same stage times, the same checks (tested for every model, every
//! scheme and several batch sizes).
//!
//! Two engines, as for rollouts ([`Kernel`]): on the fast kernels (the default where the CPU
//! has them, every model) the states stay in structure-of-arrays lanes between calls and are
//! advanced by the rollout kernels' own code (`rollout/stepping.rs`; `ne-quat`'s derivative
//! and renormalization from `rollout/lane_quat.rs`), bit-identical to a fast-kernel rollout;
//! on the reference path (`kernel = Reference`) one trajectory at a time through
//! `models/*.rs`, bit-identical to a reference rollout.
//!
//! **`ne-quat`'s canonical `q` is formed when read** ([`Stepper::read_q`],
//! [`Stepper::step_into`] with an output), not at every step: a loop that observes the
//! vehicle through [`Stepper::read_frame`] (the quaternion's `R`, no Euler angles) never pays
//! for the conversion. A read converts the native state by
//! [`NewtonEulerQuat::q_from_native`] with the angles *continued from the trajectory's
//! previous conversion*: its last read (a read converts every trajectory) or, before any,
//! its `q0` at the reset; a second read with no step between returns the same `q`. A rollout
//! continues them from the previous step's at every step. The conversion picks, among the
//! finitely many angle sets of `R` (two solutions and their `2 pi` copies), the one nearest
//! its hint, and its value depends on the hint only through that choice (outside the
//! singular band, below); so:
//! - read after every step, `q` is the rollout's bit for bit (the same hints);
//! - read every `k` steps, `q` is the rollout's bit for bit whenever the last read's angles
//!   select the same angle set as the rollout's chain of per-step choices, i.e. while the
//!   motion between two reads stays on the branch: sufficient is that the continued angles
//!   move by less than `pi / sqrt(2)` (Euclidean, rad) between reads, half the least
//!   distance between two candidates (`2 pi` for a copy, at least `pi sqrt(2)` for the other
//!   solution, whose `eta1` and `eta3` differ by `pi`). Tested through pitch = 90 deg read
//!   every 1, 2, 5 and 10 steps (`tests/test_stepper.py`);
//! - otherwise (a spin read rarely: more than `pi` of yaw between reads) the read picks the
//!   candidate nearest the last read, another `2 pi` copy (or the other solution) than the
//!   rollout's: the same attitude `R`, the same `p`, `p_dot`, and `eta_dot = W^-1 omega` up to
//!   the rounding of the shifted angles (tested);
//! - within `SINGULAR_BAND` (`1e-7` rad) of the singularity `eta1` is held at the hint's,
//!   the last read's here, the previous step's in a rollout.
//!
//! The effects of docs/design.md section 7 ride along as in a rollout: first-order motors (the
//! motor speeds are states, integrated with `q` by the same scheme; [`Stepper::read_rotor_speeds`]),
//! rotor, parasitic and linear drag, and a wind, which here is **constant per trajectory**
//! (a rollout's may also be held per step or sinusoidal; for stepping, where the caller
//! decides each call, a constant wind per trajectory is enough). The motor speeds at `t = 0`
//! are given, or (as a rollout's default) the first command of the next call, clamped to the
//! motor's bounds. Stepping stays bit-identical to
//! [`Simulator::rollout_batch_with_into`] with the same held rows, `rotor_speeds0` and wind.
//!
//! A trajectory that reaches the Euler singularity (models with Euler angles) or a non-finite
//! state stops: its [`Status`] names the step, its `q` reads NaN (as a rollout's
//! `on_error = "nan"`), further steps leave it alone, and [`Stepper::reset`] restarts it.

use rayon::prelude::*;

use crate::effects::Wind;
use crate::error::{Error, Result};
use crate::input::{check_speeds, RotorInput};
use crate::models::newton_euler_quat::rotation;
use crate::models::{
    EulerLagrange, Model, ModelKind, NewtonEuler, NewtonEulerQuat, QuatState, RevisedEulerLagrange,
    State,
};
#[cfg(target_arch = "x86_64")]
use crate::rollout::stepping::{lane_kernel, Effects, LaneStepper, Settings};
use crate::rollout::{
    check_finite, effects_step, Augmented, Kernel, Motion, QuatAugmented, SampleCheck, SimConfig,
    Simulator,
};
use crate::scheme::Tableau;
use crate::sequence::{EulerSequence, Trig};
use crate::vehicle::{Mixer, RigidBody, Vehicle};
use nalgebra::{Matrix3, Vector3};

/// Where a trajectory of a [`Stepper`] stands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Status {
    /// Integrating.
    #[default]
    Ok,
    /// Stopped at the Euler singularity at this step (see [`Error::Singularity`]).
    Singular {
        /// Index of the first singular sample.
        step: usize,
    },
    /// Stopped at a non-finite state at this step.
    NonFinite {
        /// Index of the first non-finite sample.
        step: usize,
    },
}

impl Status {
    /// `0` ok, `1` singular, `2` non-finite.
    pub const fn code(self) -> u8 {
        match self {
            Status::Ok => 0,
            Status::Singular { .. } => 1,
            Status::NonFinite { .. } => 2,
        }
    }

    /// The step at which it stopped, if it did.
    pub const fn step(self) -> Option<usize> {
        match self {
            Status::Ok => None,
            Status::Singular { step } | Status::NonFinite { step } => Some(step),
        }
    }

    pub(crate) fn of(e: &Error) -> Self {
        match *e {
            // A step that cannot resolve the dynamics near the singularity stops there too.
            Error::Singularity { step, .. } | Error::Unresolved { step, .. } => {
                Status::Singular { step }
            }
            Error::NonFinite { step, .. } => Status::NonFinite { step },
            _ => Status::NonFinite { step: 0 },
        }
    }
}

/// One trajectory: native state `x`, canonical `q` (the Euler-angle models: after the last
/// step; `ne-quat`: at its last conversion, step `q_step`, whose angles the next conversion
/// continues), the previous singularity measure and middle angle (for the resolution check),
/// the steps taken and the status.
#[derive(Clone, Copy, Debug)]
struct Slot<X> {
    x: X,
    q: State,
    q_step: usize,
    measure: (f64, f64),
    step: usize,
    status: Status,
}

/// The reference path's trajectories: without the effects, the models' native states; with
/// them (`Fx`), `[x, u]` as a reference rollout with the effects holds them.
#[derive(Clone, Debug)]
enum Slots {
    Euler(Vec<Slot<State>>),
    Quat(Vec<Slot<QuatState>>),
    EulerFx(Vec<Slot<Augmented>>),
    QuatFx(Vec<Slot<QuatAugmented>>),
}

impl Slots {
    fn len(&self) -> usize {
        match self {
            Slots::Euler(s) => s.len(),
            Slots::Quat(s) => s.len(),
            Slots::EulerFx(s) => s.len(),
            Slots::QuatFx(s) => s.len(),
        }
    }

    fn trajectory(&self, b: usize) -> (usize, Status) {
        match self {
            Slots::Euler(s) => (s[b].step, s[b].status),
            Slots::Quat(s) => (s[b].step, s[b].status),
            Slots::EulerFx(s) => (s[b].step, s[b].status),
            Slots::QuatFx(s) => (s[b].step, s[b].status),
        }
    }

    /// The same trajectories with the effects (`fx`) or without: the native states carried
    /// over (the motor speeds, which only a vehicle with motors has, start at zero).
    fn with_effects(self, fx: bool) -> Self {
        fn moved<X, Y: Copy>(s: Vec<Slot<X>>, y: impl Fn(&X) -> Y) -> Vec<Slot<Y>> {
            s.into_iter()
                .map(|s| Slot {
                    x: y(&s.x),
                    q: s.q,
                    q_step: s.q_step,
                    measure: s.measure,
                    step: s.step,
                    status: s.status,
                })
                .collect()
        }
        match (self, fx) {
            (Slots::Euler(s), true) => Slots::EulerFx(moved(s, |x| {
                let mut z = Augmented::zeros();
                z.fixed_rows_mut::<12>(0).copy_from(x);
                z
            })),
            (Slots::Quat(s), true) => Slots::QuatFx(moved(s, |x| {
                let mut z = QuatAugmented::zeros();
                z.fixed_rows_mut::<13>(0).copy_from(x);
                z
            })),
            (Slots::EulerFx(s), false) => {
                Slots::Euler(moved(s, |z| z.fixed_rows::<12>(0).into_owned()))
            }
            (Slots::QuatFx(s), false) => {
                Slots::Quat(moved(s, |z| z.fixed_rows::<13>(0).into_owned()))
            }
            (same, _) => same,
        }
    }
}

/// Rotor speeds held for as long as a call lasts.
struct Hold<'a>(&'a [f64]);

impl RotorInput for Hold<'_> {
    fn n_rotors(&self) -> usize {
        self.0.len()
    }
    #[inline(always)]
    fn speed(&self, i: usize, _step: usize, _t: f64) -> f64 {
        self.0[i]
    }
    #[inline(always)]
    fn speed_rate(&self, _i: usize, _step: usize, _t: f64) -> f64 {
        0.0
    }
    fn steps(&self) -> Option<usize> {
        None
    }
    fn held_over_step(&self) -> bool {
        true
    }
}

/// Batches at least this large are stepped in parallel on rayon's pool.
const PARALLEL_BATCH: usize = 64;

/// `B` trajectories of one simulator's model and scheme, stepped under caller-chosen held
/// rotor speeds (see the [module docs](self)).
///
/// ```
/// use fastrotor_dynamics::{SimConfig, Simulator, State, Vehicle};
/// let sim = Simulator::new(Vehicle::paper(), SimConfig::default()).unwrap();
/// let mut stepper = sim.stepper(&[State::zeros(); 2], None).unwrap();
/// let u = vec![sim.vehicle().hover_speed(); 2 * 4];
/// stepper.step(&u, 10).unwrap();
/// let mut q = vec![0.0; 2 * 12];
/// stepper.read_q(&mut q).unwrap();
/// assert!(q.iter().all(|v| v.abs() < 1e-9)); // hovering
/// ```
#[derive(Clone, Debug)]
pub struct Stepper {
    config: SimConfig,
    body: RigidBody,
    mixer: Mixer,
    vehicle: Vehicle,
    /// Per-trajectory bodies, mixers and vehicles (domain randomization), or none for the
    /// shared vehicle.
    fleet: Option<Vec<(RigidBody, Mixer, Vehicle)>>,
    /// The constant wind of each trajectory, world frame, m/s (empty: calm).
    winds: Vec<[f64; 3]>,
    /// First-order motors (every vehicle's, or none): the motor speeds are states.
    motor: bool,
    /// The trajectories whose motor speeds the next call sets to its commands, clamped (reset
    /// without `rotor_speeds0`, as a rollout's default).
    pending: Vec<bool>,
    /// Their count (0: nothing to do before a call).
    n_pending: usize,
    engine: Engine,
}

/// Where the states live and which code advances them.
#[derive(Clone, Debug)]
enum Engine {
    /// One trajectory at a time through `models/*.rs`.
    Reference(Slots),
    /// In lanes, on the fast kernels (`rollout/stepping.rs`), `.1` the kernel. Boxed: the
    /// lane vectors need their alignment (64 bytes for AVX-512), which the memory holding a
    /// `Stepper` need not have (a Python object's, say); a `Box` allocates with it.
    #[cfg(target_arch = "x86_64")]
    Lanes(Box<LaneStepper>, Kernel),
}

/// Whether a vehicle has any effect of docs/design.md section 7 (a first-order motor, drag).
fn has_effects(v: &Vehicle) -> bool {
    !v.motor.is_ideal() || !v.drag.is_zero()
}

/// The motor speeds of the first call: rotor `i`'s command clamped to the motor's bounds (a
/// rollout's default `rotor_speeds0`).
fn first_speeds(v: &Vehicle, command: &[f64], out: &mut [f64]) {
    for (o, u) in out.iter_mut().zip(command) {
        *o = u.clamp(v.motor.speed_min, v.motor.speed_max);
    }
}

impl Simulator {
    /// A [`Stepper`] of `q0.len()` trajectories from `q0`, flying this simulator's vehicle or,
    /// with `vehicles`, `vehicles[b]` for trajectory `b` (validated as in
    /// [`Simulator::rollout_batch_vehicles`]). `q0` must be finite. Calm, and with first-order
    /// motors their speeds at `t = 0` the first call's commands: [`Simulator::stepper_with`]
    /// sets them and the wind.
    pub fn stepper(&self, q0: &[State], vehicles: Option<&[Vehicle]>) -> Result<Stepper> {
        self.stepper_with(q0, vehicles, None, &[])
    }

    /// [`Simulator::stepper`] with the motor speeds at `t = 0` `rotor_speeds0` (row-major
    /// `(batch, n_rotors)`, rad/s, finite and `>= 0`; only with first-order motors; `None`:
    /// the first call's commands clamped to the motor's bounds, as a rollout's default) and a
    /// constant wind per trajectory `winds` (world frame, m/s, finite: none for calm, one for
    /// every trajectory, or `batch`).
    pub fn stepper_with(
        &self,
        q0: &[State],
        vehicles: Option<&[Vehicle]>,
        rotor_speeds0: Option<&[f64]>,
        winds: &[[f64; 3]],
    ) -> Result<Stepper> {
        let batch = q0.len();
        let fleet = match vehicles {
            None => None,
            Some(v) => {
                let bodies = self.fleet_bodies(v, batch)?;
                Some(
                    bodies
                        .into_iter()
                        .zip(v)
                        .map(|(b, v)| Ok((b, v.mixer()?, v.clone())))
                        .collect::<Result<Vec<_>>>()?,
                )
            }
        };
        let motor = !vehicles.map_or(self.vehicle(), |v| &v[0]).motor.is_ideal();
        if let Some(v) = vehicles
            && let Some(b) = v.iter().position(|v| v.motor.is_ideal() == motor)
        {
            return Err(Error::invalid(
                format!("vehicles[{b}].motor.time_constant"),
                format!(
                    "{} as vehicles[0] (one batch has first-order motors or ideal ones, not both)",
                    if motor { "> 0" } else { "0" }
                ),
                v[b].motor.time_constant,
            ));
        }
        let winds: Vec<[f64; 3]> = match winds.len() {
            0 => Vec::new(),
            1 => vec![winds[0]; batch],
            k if k == batch => winds.to_vec(),
            k => {
                return Err(Error::shape(
                    "wind",
                    format!("(3,) or ({batch}, 3)"),
                    format!("({k}, 3)"),
                ))
            }
        };
        for (b, w) in winds.iter().enumerate() {
            if let Some(j) = w.iter().position(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    format!("wind[{b}, {j}]"),
                    "a finite number",
                    w[j],
                ));
            }
        }
        let config = *self.config();
        let body = self.vehicle().body()?;
        let mut stepper = Stepper {
            config,
            body,
            mixer: self.mixer().clone(),
            vehicle: self.vehicle().clone(),
            fleet,
            winds,
            motor,
            pending: vec![motor; batch],
            n_pending: if motor { batch } else { 0 },
            engine: Engine::Reference(Slots::Euler(Vec::new())),
        };
        let fx = stepper.fx();
        let slots = if config.model.has_euler_singularity() {
            Slots::Euler(vec![empty(State::zeros()); batch])
        } else {
            Slots::Quat(vec![empty(QuatState::zeros()); batch])
        };
        stepper.engine = Engine::Reference(slots.with_effects(fx));
        #[cfg(target_arch = "x86_64")]
        if let Some(kernel) = lane_kernel(self.kernel(), batch) {
            check_finite_rows(q0)?;
            let settings = Settings {
                model: config.model,
                options: config.options,
                dt: config.dt,
                tol: config.singularity_tolerance,
                tableau: config.scheme.tableau(),
            };
            let s = &stepper;
            let vehicle = |b: usize| match &s.fleet {
                Some(f) => (&f[b].0, &f[b].2),
                None => (&s.body, &s.vehicle),
            };
            let effects = Effects {
                on: fx,
                motor,
                winds: &s.winds,
            };
            let lanes =
                LaneStepper::new(settings, kernel, q0, &vehicle, s.fleet.is_some(), &effects);
            stepper.engine = Engine::Lanes(Box::new(lanes), kernel);
        }
        if let Engine::Reference(_) = stepper.engine {
            stepper.reset(&vec![true; batch], q0)?;
        }
        if let Some(u0) = rotor_speeds0 {
            stepper.set_rotor_speeds(&vec![true; batch], u0)?;
        }
        Ok(stepper)
    }
}

fn empty<X>(x: X) -> Slot<X> {
    Slot {
        x,
        q: State::zeros(),
        q_step: 0,
        measure: (0.0, 0.0),
        step: 0,
        status: Status::Ok,
    }
}

/// The first non-finite component of `q0`, as an error naming it.
fn check_finite_rows(q0: &[State]) -> Result<()> {
    check_finite_masked(None, q0)
}

fn check_finite_masked(mask: Option<&[bool]>, q0: &[State]) -> Result<()> {
    for (b, q) in q0.iter().enumerate() {
        if mask.is_some_and(|m| !m[b]) {
            continue;
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                format!("q0[{b}, {i}]"),
                "a finite number",
                q[i],
            ));
        }
    }
    Ok(())
}

impl Stepper {
    /// Number of trajectories.
    pub fn batch(&self) -> usize {
        match &self.engine {
            Engine::Reference(s) => s.len(),
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(l, _) => l.batch(),
        }
    }

    /// The engine that advances the states: [`Kernel::Reference`], [`Kernel::Avx2`] or
    /// [`Kernel::Avx512`] (see the [module docs](self)).
    pub fn kernel(&self) -> Kernel {
        match &self.engine {
            Engine::Reference(_) => Kernel::Reference,
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(_, k) => *k,
        }
    }

    /// Steps taken since the reset and status of trajectory `b`.
    fn trajectory(&self, b: usize) -> (usize, Status) {
        match &self.engine {
            Engine::Reference(s) => s.trajectory(b),
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(l, _) => l.trajectory(b),
        }
    }

    /// The vehicle of trajectory `b`.
    fn vehicle_of(&self, b: usize) -> &Vehicle {
        self.fleet.as_ref().map_or(&self.vehicle, |f| &f[b].2)
    }

    /// Whether the batch flies with any effect of docs/design.md section 7 (motors, drag,
    /// wind): then it runs on the kernels with the effects, as a rollout would.
    fn fx(&self) -> bool {
        let drag = match &self.fleet {
            None => has_effects(&self.vehicle),
            Some(f) => f.iter().any(|(_, _, v)| has_effects(v)),
        };
        drag || !self.winds.is_empty()
    }

    /// Whether the vehicles have first-order motors (then [`Stepper::read_rotor_speeds`]
    /// reads their speeds).
    pub fn has_motor(&self) -> bool {
        self.motor
    }

    /// Sets the motor speeds of the trajectories `b` with `mask[b]` to
    /// `rotor_speeds[b n .. b n + n]` (row-major `(batch, n_rotors)`, rad/s, finite and
    /// `>= 0`; the unmasked rows are ignored). Only for vehicles with first-order motors.
    pub fn set_rotor_speeds(&mut self, mask: &[bool], rotor_speeds: &[f64]) -> Result<()> {
        let n = self.n_rotors();
        self.check_rotor_speeds(rotor_speeds)?;
        self.check_mask(mask)?;
        for (p, _) in self
            .pending
            .iter_mut()
            .zip(mask)
            .filter(|(p, m)| **p && **m)
        {
            *p = false;
            self.n_pending -= 1;
        }
        match &mut self.engine {
            Engine::Reference(Slots::EulerFx(s)) => set_rows(s, 12, mask, rotor_speeds, n),
            Engine::Reference(Slots::QuatFx(s)) => set_rows(s, 13, mask, rotor_speeds, n),
            Engine::Reference(_) => unreachable!("first-order motors run with the effects"),
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(lanes, _) => lanes.set_rotor_speeds(mask, rotor_speeds),
        }
        Ok(())
    }

    /// Writes the motor speeds of every trajectory (rad/s, row-major `(batch, n_rotors)`)
    /// into `out`: NaN rows for stopped trajectories and for those whose speeds the next
    /// call's commands will set (reset without `rotor_speeds0`). Only with first-order motors.
    pub fn read_rotor_speeds(&self, out: &mut [f64]) -> Result<()> {
        let (batch, n) = (self.batch(), self.n_rotors());
        if !self.motor {
            return Err(Error::invalid(
                "rotor_speeds",
                "a vehicle with first-order motors (motor.time_constant > 0)",
                "ideal motors, whose speeds are the commands",
            ));
        }
        if out.len() != batch * n {
            return Err(Error::shape(
                "out",
                format!("({batch}, {n})"),
                format!("{} values", out.len()),
            ));
        }
        fn rows<X: std::ops::Index<usize, Output = f64>>(
            s: &[Slot<X>],
            from: usize,
            out: &mut [f64],
            n: usize,
        ) {
            for (o, s) in out.chunks_exact_mut(n).zip(s) {
                for (r, o) in o.iter_mut().enumerate() {
                    *o = if s.status == Status::Ok {
                        s.x[from + r]
                    } else {
                        f64::NAN
                    };
                }
            }
        }
        match &self.engine {
            Engine::Reference(Slots::EulerFx(s)) => rows(s, 12, out, n),
            Engine::Reference(Slots::QuatFx(s)) => rows(s, 13, out, n),
            Engine::Reference(_) => unreachable!("first-order motors run with the effects"),
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(lanes, _) => lanes.read_rotor_speeds(out),
        }
        for (b, o) in out.chunks_exact_mut(n).enumerate() {
            if self.pending[b] {
                o.fill(f64::NAN);
            }
        }
        Ok(())
    }

    /// Number of rotors of every vehicle (the width of a row of speeds).
    pub fn n_rotors(&self) -> usize {
        self.mixer.n_rotors()
    }

    /// The settings (model, scheme, step, options).
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Restarts the trajectories `b` with `mask[b]` from `q0[b]` at time 0 with status ok
    /// (`mask` and `q0` of length `batch`; the others are untouched). `q0[b]` must be finite; a
    /// `q0[b]` at the Euler singularity of an Euler-angle model starts stopped, singular at
    /// step 0, as a rollout from it would. With first-order motors the next call's commands
    /// set the motor speeds (clamped, as a rollout's default); [`Stepper::reset_with`] sets
    /// them.
    pub fn reset(&mut self, mask: &[bool], q0: &[State]) -> Result<()> {
        self.reset_with(mask, q0, None)
    }

    /// [`Stepper::reset`] with the motor speeds of the masked trajectories `rotor_speeds0`
    /// (as in [`Stepper::set_rotor_speeds`]; `None`: the next call's commands, clamped).
    pub fn reset_with(
        &mut self,
        mask: &[bool],
        q0: &[State],
        rotor_speeds0: Option<&[f64]>,
    ) -> Result<()> {
        let batch = self.batch();
        self.check_mask(mask)?;
        if q0.len() != batch {
            return Err(Error::shape(
                "q0",
                format!("({batch}, 12)"),
                format!("({}, 12)", q0.len()),
            ));
        }
        self.reset_each(mask, &|b| q0[b], rotor_speeds0)
    }

    /// [`Stepper::reset_with`] with the `q0` of trajectory `b` given by `q0_of(b)`, called for
    /// the masked trajectories only (a reset of a few rows of a large batch reads and converts
    /// those alone).
    pub fn reset_each(
        &mut self,
        mask: &[bool],
        q0_of: &dyn Fn(usize) -> State,
        rotor_speeds0: Option<&[f64]>,
    ) -> Result<()> {
        if let Some(u0) = rotor_speeds0 {
            // Checked before anything changes (the speeds are set after the reset).
            self.check_rotor_speeds(u0)?;
        }
        self.reset_states(mask, q0_of)?;
        if self.motor {
            for (p, _) in self
                .pending
                .iter_mut()
                .zip(mask)
                .filter(|(p, m)| !**p && **m)
            {
                *p = true;
                self.n_pending += 1;
            }
        }
        if let Some(u0) = rotor_speeds0 {
            self.set_rotor_speeds(mask, u0)?;
        }
        Ok(())
    }

    /// The checks of [`Stepper::set_rotor_speeds`] on `u0`, changing nothing.
    fn check_rotor_speeds(&self, u0: &[f64]) -> Result<()> {
        let (batch, n) = (self.batch(), self.n_rotors());
        if !self.motor {
            return Err(Error::invalid(
                "rotor_speeds0",
                "None: the vehicle has ideal motors (motor.time_constant 0), whose speeds are the commands",
                "an array of motor speeds",
            ));
        }
        if Some(u0.len()) != batch.checked_mul(n) {
            return Err(Error::shape(
                "rotor_speeds0",
                format!("({batch}, {n}) (batch, n_rotors)"),
                format!("{} values", u0.len()),
            ));
        }
        check_speeds(u0, n, "rotor_speeds0")
    }

    /// `mask` has one entry per trajectory.
    fn check_mask(&self, mask: &[bool]) -> Result<()> {
        let batch = self.batch();
        if mask.len() != batch {
            return Err(Error::shape(
                "mask",
                format!("({batch},)"),
                format!("({},)", mask.len()),
            ));
        }
        Ok(())
    }

    fn reset_states(&mut self, mask: &[bool], q0_of: &dyn Fn(usize) -> State) -> Result<()> {
        let batch = self.batch();
        self.check_mask(mask)?;
        for b in (0..batch).filter(|&b| mask[b]) {
            let q = q0_of(b);
            if let Some(i) = q.iter().position(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    format!("q0[{b}, {i}]"),
                    "a finite number",
                    q[i],
                ));
            }
        }
        let cfg = self.config;
        let check =
            SampleCheck::<f64>::new(cfg.options.sequence, cfg.dt, cfg.singularity_tolerance);
        let opts = cfg.options;
        let (body, fleet) = (self.body, &self.fleet);
        let body_of = |b: usize| fleet.as_ref().map_or(body, |f| f[b].0);
        let slots = match &mut self.engine {
            Engine::Reference(slots) => slots,
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(lanes, _) => {
                lanes.reset(mask, q0_of);
                return Ok(());
            }
        };
        let euler = |b: usize| {
            let q = &q0_of(b);
            let x = match cfg.model {
                ModelKind::NewtonEuler => NewtonEuler::new(body_of(b), opts).native_from_q(q),
                _ => *q,
            };
            let mut slot = empty(x);
            slot.q = *q;
            match check.check_state(q, b, 0, (0.0, 0.0)) {
                Ok(m) => slot.measure = m,
                Err(e) => {
                    slot.status = Status::of(&e);
                    slot.q = State::repeat(f64::NAN);
                }
            }
            slot
        };
        let quat = |b: usize| {
            let q = q0_of(b);
            let mut slot = empty(NewtonEulerQuat::new(body_of(b), opts).native_from_q(&q));
            slot.q = q;
            slot
        };
        // With the effects the motor speeds (rows past the native state) stay: they are set
        // by `set_rotor_speeds` or the next call.
        let masked = |b: &usize| mask[*b];
        match slots {
            Slots::Euler(s) => (0..batch).filter(masked).for_each(|b| s[b] = euler(b)),
            Slots::Quat(s) => (0..batch).filter(masked).for_each(|b| s[b] = quat(b)),
            Slots::EulerFx(s) => (0..batch).filter(masked).for_each(|b| {
                let e = euler(b);
                let mut z = s[b].x;
                z.fixed_rows_mut::<12>(0).copy_from(&e.x);
                s[b] = Slot {
                    x: z,
                    q: e.q,
                    q_step: 0,
                    measure: e.measure,
                    step: e.step,
                    status: e.status,
                };
            }),
            Slots::QuatFx(s) => (0..batch).filter(masked).for_each(|b| {
                let e = quat(b);
                let mut z = s[b].x;
                z.fixed_rows_mut::<13>(0).copy_from(&e.x);
                s[b] = Slot {
                    x: z,
                    q: e.q,
                    q_step: 0,
                    measure: e.measure,
                    step: e.step,
                    status: e.status,
                };
            }),
        }
        Ok(())
    }

    /// Replaces the vehicle of the trajectories `b` with `mask[b]` by `vehicles[b]` (domain
    /// randomization per episode; `vehicles` holds one vehicle per trajectory, validated as in
    /// [`Simulator::rollout_batch_vehicles`], the unmasked ones ignored). Call [`Stepper::reset`]
    /// for them next: the new vehicle flies from the next step on.
    pub fn set_vehicles(&mut self, mask: &[bool], vehicles: &[Vehicle]) -> Result<()> {
        let batch = self.batch();
        self.check_mask(mask)?;
        if vehicles.len() != batch {
            return Err(Error::shape(
                "vehicles",
                format!("{batch} vehicles (one per trajectory)"),
                vehicles.len(),
            ));
        }
        let n = self.n_rotors();
        let mut new = Vec::with_capacity(batch);
        for (b, v) in vehicles.iter().enumerate().filter(|(b, _)| mask[*b]) {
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
            if v.motor.is_ideal() == self.motor {
                return Err(Error::invalid(
                    format!("vehicles[{b}].motor.time_constant"),
                    format!(
                        "{} (as the stepper's vehicles: its motors are first-order or ideal for good)",
                        if self.motor { "> 0" } else { "0" }
                    ),
                    v.motor.time_constant,
                ));
            }
            if v.n_rotors() != n {
                return Err(Error::invalid(
                    format!("vehicles[{b}].rotors"),
                    format!("{n} rotors (as the simulator's vehicle)"),
                    v.n_rotors(),
                ));
            }
            new.push((b, (v.body()?, v.mixer()?, v.clone())));
        }
        let (body, mixer, vehicle) = (self.body, &self.mixer, &self.vehicle);
        let fleet = self
            .fleet
            .get_or_insert_with(|| vec![(body, mixer.clone(), vehicle.clone()); batch]);
        for (b, entry) in new {
            fleet[b] = entry;
        }
        let fx = self.fx();
        let fleet = self.fleet.as_ref().expect("set above");
        match &mut self.engine {
            Engine::Reference(slots) => {
                let s = std::mem::replace(slots, Slots::Euler(Vec::new()));
                *slots = s.with_effects(fx);
            }
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(lanes, _) => {
                lanes.set_vehicles(mask, &|b| (&fleet[b].0, &fleet[b].2), fx);
            }
        }
        Ok(())
    }

    /// Advances every running trajectory by `steps` steps, trajectory `b` under the rotor
    /// speeds `u[b * n .. (b + 1) * n]` (rad/s, row-major `(batch, n_rotors)`, finite and
    /// `>= 0`) held over all of them. Batches of at least 64 run in parallel on rayon's pool.
    pub fn step(&mut self, u: &[f64], steps: usize) -> Result<()> {
        self.step_into(u, steps, None)
    }

    /// [`Stepper::step`], then, with `q_out`, [`Stepper::read_q`] into it: on the lanes in
    /// the same parallel pass (each chunk's `q` formed right after it steps), the same values.
    /// Nothing changes if an argument is refused.
    pub fn step_into(&mut self, u: &[f64], steps: usize, q_out: Option<&mut [f64]>) -> Result<()> {
        let (batch, n) = (self.batch(), self.n_rotors());
        if Some(u.len()) != batch.checked_mul(n) {
            return Err(Error::shape(
                "u",
                format!("({batch}, {n}) (batch, n_rotors)"),
                format!("{} values", u.len()),
            ));
        }
        if let Some(out) = &q_out
            && out.len() != batch * 12
        {
            return Err(Error::shape(
                "out",
                format!("({batch}, 12)"),
                format!("{} values", out.len()),
            ));
        }
        check_speeds(u, n, "u")?;
        if self.n_pending > 0 && steps > 0 {
            // The motor speeds at t = 0 of the trajectories reset without them: this call's
            // commands, clamped (a rollout's default).
            let mut rows = vec![0.0; batch * n];
            for b in (0..batch).filter(|&b| self.pending[b]) {
                let r = b * n..(b + 1) * n;
                first_speeds(self.vehicle_of(b), &u[r.clone()], &mut rows[r]);
            }
            let mask = self.pending.clone();
            self.set_rotor_speeds(&mask, &rows)?;
        }
        let cfg = self.config;
        let opts = cfg.options;
        let (body, mixer, fleet) = (self.body, &self.mixer, self.fleet.as_deref());
        let tab = cfg.scheme.tableau();
        let slots = match &mut self.engine {
            Engine::Reference(slots) => slots,
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(lanes, _) => {
                lanes.step(u, steps, q_out);
                return Ok(());
            }
        };
        let winds = &self.winds;
        let env = Env {
            cfg: &cfg,
            body,
            mixer,
            motor: &self.vehicle.motor,
            fleet,
            winds,
            u,
            n,
            steps,
        };
        match slots {
            Slots::Euler(slots) => {
                match cfg.model {
                    ModelKind::NewtonEuler => {
                        env.advance(slots, tab, |b| NewtonEuler::new(b, opts))
                    }
                    ModelKind::EulerLagrange => {
                        env.advance(slots, tab, |b| EulerLagrange::new(b, opts))
                    }
                    ModelKind::RevisedEulerLagrange => {
                        env.advance(slots, tab, |b| RevisedEulerLagrange::new(b, opts))
                    }
                    // Slots::Quat holds it.
                    ModelKind::NewtonEulerQuat => {}
                }
            }
            Slots::Quat(slots) => env.advance_quat(slots, tab),
            Slots::EulerFx(slots) => match cfg.model {
                ModelKind::NewtonEuler => env.advance_fx(slots, tab, |b| NewtonEuler::new(b, opts)),
                ModelKind::EulerLagrange => {
                    env.advance_fx(slots, tab, |b| EulerLagrange::new(b, opts))
                }
                ModelKind::RevisedEulerLagrange => {
                    env.advance_fx(slots, tab, |b| RevisedEulerLagrange::new(b, opts))
                }
                ModelKind::NewtonEulerQuat => {}
            },
            Slots::QuatFx(slots) => env.advance_quat_fx(slots, tab),
        }
        match q_out {
            Some(out) => self.read_q(out),
            None => Ok(()),
        }
    }

    /// Writes canonical `q` of every trajectory into `out` (row-major `(batch, 12)`; NaN rows
    /// for stopped trajectories). `ne-quat` converts its native state here, not at every
    /// step: the angles are continued from this trajectory's previous conversion (the last
    /// read, or `q0` at its reset), which this one becomes (see the [module docs](self)).
    pub fn read_q(&mut self, out: &mut [f64]) -> Result<()> {
        let batch = self.batch();
        if out.len() != batch * 12 {
            return Err(Error::shape(
                "out",
                format!("({batch}, 12)"),
                format!("{} values", out.len()),
            ));
        }
        fn rows<X>(s: &[Slot<X>], out: &mut [f64]) {
            out.chunks_exact_mut(12)
                .zip(s)
                .for_each(|(o, s)| o.copy_from_slice(s.q.as_slice()));
        }
        let model = NewtonEulerQuat::new(self.body, self.config.options);
        match &mut self.engine {
            Engine::Reference(Slots::Euler(s)) => rows(s, out),
            Engine::Reference(Slots::Quat(s)) => quat_rows(&model, s, out, |x| *x),
            Engine::Reference(Slots::EulerFx(s)) => rows(s, out),
            Engine::Reference(Slots::QuatFx(s)) => {
                quat_rows(&model, s, out, |z| z.fixed_rows::<13>(0).into_owned())
            }
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(lanes, _) => lanes.read_q(out),
        }
        Ok(())
    }

    /// Writes the body frame of every trajectory into `out` (row-major `(batch, 18)`, see
    /// [`FRAME`]): `[p (3), v_world = p_dot (3), R body-to-world row-major (9), omega_body (3)]`,
    /// computed from the native state (no Euler angles for `ne-quat`; NaN rows for stopped
    /// trajectories). For the Euler-angle models `R = R(eta)` and, for the Euler-Lagrange
    /// ones, `omega = W(eta) eta_dot` (paper eqs. 6, 8-9; docs/design.md section 2); for
    /// N-E `v_world = R v_body` (eq. 10) and `omega` its state; for `ne-quat`
    /// `R = R(quat / |quat|)` and `v_world = R v_body`.
    pub fn read_frame(&self, out: &mut [f64]) -> Result<()> {
        let batch = self.batch();
        if out.len() != batch * FRAME {
            return Err(Error::shape(
                "out",
                format!("({batch}, {FRAME})"),
                format!("{} values", out.len()),
            ));
        }
        let seq = self.config.options.sequence;
        let model = self.config.model;
        fn rows<X>(s: &[Slot<X>], out: &mut [f64], frame: impl Fn(&X, &mut [f64])) {
            for (o, s) in out.chunks_exact_mut(FRAME).zip(s) {
                if s.status == Status::Ok {
                    frame(&s.x, o);
                } else {
                    o.fill(f64::NAN);
                }
            }
        }
        let euler = |x: &State, o: &mut [f64]| euler_frame(model, seq, x, o);
        let quat = |x: &QuatState, o: &mut [f64]| quat_frame(x, o);
        match &self.engine {
            Engine::Reference(Slots::Euler(s)) => rows(s, out, euler),
            Engine::Reference(Slots::Quat(s)) => rows(s, out, quat),
            Engine::Reference(Slots::EulerFx(s)) => {
                rows(s, out, |z, o| euler(&z.fixed_rows::<12>(0).into_owned(), o))
            }
            Engine::Reference(Slots::QuatFx(s)) => {
                rows(s, out, |z, o| quat(&z.fixed_rows::<13>(0).into_owned(), o))
            }
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(lanes, _) => lanes.read_frame(out),
        }
        Ok(())
    }

    /// Writes the time of every trajectory (steps taken since its reset times `dt`, s) into
    /// `out` (length `batch`).
    pub fn read_time(&self, out: &mut [f64]) -> Result<()> {
        let batch = self.batch();
        if out.len() != batch {
            return Err(Error::shape(
                "out",
                format!("({batch},)"),
                format!("({},)", out.len()),
            ));
        }
        let dt = self.config.dt;
        for (b, o) in out.iter_mut().enumerate() {
            *o = self.trajectory(b).0 as f64 * dt;
        }
        Ok(())
    }

    /// The status of every trajectory.
    pub fn status(&self) -> Vec<Status> {
        (0..self.batch()).map(|b| self.trajectory(b).1).collect()
    }

    /// Writes the status codes ([`Status::code`]) and the step each stopped trajectory
    /// stopped at (`-1` while running) into `codes` and `steps` (length `batch` each).
    pub fn read_status(&self, codes: &mut [u8], steps: &mut [i64]) -> Result<()> {
        let batch = self.batch();
        if codes.len() != batch || steps.len() != batch {
            return Err(Error::shape(
                "out",
                format!("({batch},)"),
                format!("({},)", codes.len().min(steps.len())),
            ));
        }
        for b in 0..batch {
            let s = self.trajectory(b).1;
            codes[b] = s.code();
            steps[b] = s.step().map_or(-1, |k| k as i64);
        }
        Ok(())
    }
}

/// What one call needs, shared by every trajectory.
struct Env<'a> {
    cfg: &'a SimConfig,
    body: RigidBody,
    mixer: &'a Mixer,
    /// The shared vehicle's motor.
    motor: &'a crate::effects::Motor,
    fleet: Option<&'a [(RigidBody, Mixer, Vehicle)]>,
    /// Constant wind per trajectory (empty: calm).
    winds: &'a [[f64; 3]],
    u: &'a [f64],
    n: usize,
    steps: usize,
}

impl Env<'_> {
    #[inline(always)]
    fn parts(&self, b: usize) -> (RigidBody, &Mixer, Hold<'_>) {
        let (body, mixer) = match self.fleet {
            Some(f) => (f[b].0, &f[b].1),
            None => (self.body, self.mixer),
        };
        (body, mixer, Hold(&self.u[b * self.n..(b + 1) * self.n]))
    }

    /// Trajectory `b`'s motor and wind (with the effects).
    fn motion(&self, b: usize) -> (&crate::effects::Motor, Wind<'static>) {
        let motor = self.fleet.map_or(self.motor, |f| &f[b].2.motor);
        let wind = self.winds.get(b).map_or(Wind::Calm, |w| Wind::Constant(*w));
        (motor, wind)
    }

    fn each<X: Send>(&self, slots: &mut [Slot<X>], one: impl Fn(usize, &mut Slot<X>) + Sync) {
        if slots.len() >= PARALLEL_BATCH {
            slots
                .par_iter_mut()
                .enumerate()
                .with_min_len(8)
                .for_each(|(b, s)| one(b, s));
        } else {
            slots.iter_mut().enumerate().for_each(|(b, s)| one(b, s));
        }
    }

    /// The Euler-angle models: the step loop of the reference rollout (the same tableau step,
    /// derivative, stage times and checks), `q` converted once at the end.
    fn advance<M: Model>(
        &self,
        slots: &mut [Slot<State>],
        tab: &Tableau,
        model_of: impl Fn(RigidBody) -> M + Sync,
    ) {
        let (dt, tol) = (self.cfg.dt, self.cfg.singularity_tolerance);
        let check = SampleCheck::<f64>::new(self.cfg.options.sequence, dt, tol);
        let with_rate = self.cfg.options.rotor_acceleration;
        self.each(slots, |b, slot| {
            if slot.status != Status::Ok {
                return;
            }
            let (body, mixer, input) = self.parts(b);
            let model = model_of(body);
            let mut run = || -> Result<()> {
                for _ in 0..self.steps {
                    let k = slot.step;
                    let t = k as f64 * dt;
                    slot.x = tab.step(t, dt, &slot.x, |ts, xs| {
                        model.derivative(xs, &input.drive(mixer, k, ts, with_rate))
                    });
                    slot.step = k + 1;
                    slot.measure = check.check_state(&slot.x, b, k + 1, slot.measure)?;
                }
                Ok(())
            };
            match run() {
                Ok(()) => slot.q = model.q_from_native(&slot.x),
                Err(e) => {
                    slot.status = Status::of(&e);
                    slot.q = State::repeat(f64::NAN);
                }
            }
        });
    }

    /// `ne-quat`: the quaternion step loop of the reference rollout; canonical `q` is formed
    /// when read ([`Stepper::read_q`]).
    fn advance_quat(&self, slots: &mut [Slot<QuatState>], tab: &Tableau) {
        let dt = self.cfg.dt;
        let opts = self.cfg.options;
        self.each(slots, |b, slot| {
            if slot.status != Status::Ok {
                return;
            }
            let (body, mixer, input) = self.parts(b);
            let model = NewtonEulerQuat::new(body, opts);
            let mut run = || -> Result<()> {
                for _ in 0..self.steps {
                    let k = slot.step;
                    let t = k as f64 * dt;
                    slot.x = model.step(tab, t, dt, &slot.x, |ts| {
                        input.drive(mixer, k, ts, opts.rotor_acceleration)
                    });
                    slot.step = k + 1;
                    check_finite(slot.x.as_slice(), b, k + 1, dt)?;
                }
                Ok(())
            };
            if let Err(e) = run() {
                slot.status = Status::of(&e);
                slot.q = State::repeat(f64::NAN);
            }
        });
    }

    /// The Euler-angle models with the effects: the step loop of a reference rollout with
    /// them (`effects_step`, state `[x, u]`), its checks (the native state's, then every
    /// component finite).
    fn advance_fx<M: Model>(
        &self,
        slots: &mut [Slot<Augmented>],
        tab: &Tableau,
        model_of: impl Fn(RigidBody) -> M + Sync,
    ) {
        let (dt, tol) = (self.cfg.dt, self.cfg.singularity_tolerance);
        let check = SampleCheck::<f64>::new(self.cfg.options.sequence, dt, tol);
        self.each(slots, |b, slot| {
            if slot.status != Status::Ok {
                return;
            }
            let (body, mixer, input) = self.parts(b);
            let model = model_of(body);
            let (motor, wind) = self.motion(b);
            let u0 = [0.0; crate::vehicle::MAX_MOTOR_ROTORS];
            let motion = Motion {
                motor,
                wind: &wind,
                u0: &u0[..self.n],
            };
            let mut run = || -> Result<()> {
                for _ in 0..self.steps {
                    let k = slot.step;
                    slot.x = effects_step(&model, mixer, tab, &input, &motion, k, dt, &slot.x);
                    slot.step = k + 1;
                    let x: State = slot.x.fixed_rows::<12>(0).into_owned();
                    slot.measure = check.check_state(&x, b, k + 1, slot.measure)?;
                    check_finite(slot.x.as_slice(), b, k + 1, dt)?;
                }
                Ok(())
            };
            match run() {
                Ok(()) => slot.q = model.q_from_native(&slot.x.fixed_rows::<12>(0).into_owned()),
                Err(e) => {
                    slot.status = Status::of(&e);
                    slot.q = State::repeat(f64::NAN);
                }
            }
        });
    }

    /// `ne-quat` with the effects: the step loop of a reference rollout with them
    /// (`quat_effects_step`); canonical `q` is formed when read.
    fn advance_quat_fx(&self, slots: &mut [Slot<QuatAugmented>], tab: &Tableau) {
        let dt = self.cfg.dt;
        let opts = self.cfg.options;
        self.each(slots, |b, slot| {
            if slot.status != Status::Ok {
                return;
            }
            let (body, mixer, input) = self.parts(b);
            let model = NewtonEulerQuat::new(body, opts);
            let (motor, wind) = self.motion(b);
            let u0 = [0.0; crate::vehicle::MAX_MOTOR_ROTORS];
            let motion = Motion {
                motor,
                wind: &wind,
                u0: &u0[..self.n],
            };
            let mut run = || -> Result<()> {
                for _ in 0..self.steps {
                    let k = slot.step;
                    slot.x = effects_step(&model, mixer, tab, &input, &motion, k, dt, &slot.x);
                    slot.step = k + 1;
                    check_finite(slot.x.as_slice(), b, k + 1, dt)?;
                }
                Ok(())
            };
            if let Err(e) = run() {
                slot.status = Status::of(&e);
                slot.q = State::repeat(f64::NAN);
            }
        });
    }
}

/// `ne-quat`'s canonical `q` of the reference path's slots into `out`: converted from the
/// native state `native(x)` where it changed since the last conversion, the angles continued
/// from it (its `q`); NaN for stopped trajectories. In parallel for large batches.
fn quat_rows<X: Send + Sync>(
    model: &NewtonEulerQuat,
    slots: &mut [Slot<X>],
    out: &mut [f64],
    native: impl Fn(&X) -> QuatState + Sync,
) {
    let one = |(s, o): (&mut Slot<X>, &mut [f64])| {
        if s.status == Status::Ok && s.q_step != s.step {
            let eta = s.q.fixed_rows::<3>(3).into_owned();
            s.q = model.q_from_native(&native(&s.x), &eta);
            s.q_step = s.step;
        }
        o.copy_from_slice(s.q.as_slice());
    };
    if slots.len() >= PARALLEL_BATCH {
        slots
            .par_iter_mut()
            .zip(out.par_chunks_exact_mut(12))
            .with_min_len(8)
            .for_each(one);
    } else {
        slots.iter_mut().zip(out.chunks_exact_mut(12)).for_each(one);
    }
}

/// Components of a row of [`Stepper::read_frame`]: `p (3), v_world (3), R row-major (9),
/// omega_body (3)`.
pub const FRAME: usize = 18;

/// The frame row ([`Stepper::read_frame`]) of an Euler-angle model's native state `x`:
/// `[p, eta, v_body, omega_body]` for N-E, canonical `q = [p, eta, p_dot, eta_dot]` for the
/// Euler-Lagrange models (eqs. 6, 8-10).
fn euler_frame(model: ModelKind, seq: EulerSequence, x: &State, o: &mut [f64]) {
    let eta = x.fixed_rows::<3>(3).into_owned();
    let trig = Trig::new(&eta);
    let r = seq.rotation_trig(&trig);
    let (a, b) = (
        x.fixed_rows::<3>(6).into_owned(),
        x.fixed_rows::<3>(9).into_owned(),
    );
    let (v_world, omega) = match model {
        ModelKind::NewtonEuler => (r * a, b),
        _ => (a, seq.w_matrix_trig(&trig) * b),
    };
    frame_row(&x.fixed_rows::<3>(0).into_owned(), &v_world, &r, &omega, o);
}

/// The frame row of `ne-quat`'s native state `[p, quat, v_body, omega_body]`: `R` of the
/// normalized quaternion, `v_world = R v_body`; no Euler angles.
fn quat_frame(x: &QuatState, o: &mut [f64]) {
    let r = rotation(&x.fixed_rows::<4>(3).into_owned());
    let v_world = r * x.fixed_rows::<3>(7);
    let omega = x.fixed_rows::<3>(10).into_owned();
    frame_row(&x.fixed_rows::<3>(0).into_owned(), &v_world, &r, &omega, o);
}

fn frame_row(
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    r: &Matrix3<f64>,
    omega: &Vector3<f64>,
    o: &mut [f64],
) {
    o[..3].copy_from_slice(p.as_slice());
    o[3..6].copy_from_slice(v.as_slice());
    for i in 0..3 {
        for j in 0..3 {
            o[6 + 3 * i + j] = r[(i, j)];
        }
    }
    o[15..18].copy_from_slice(omega.as_slice());
}

/// Rows `from .. from + n` of each masked slot's state := that trajectory's row of `rows`.
fn set_rows<X: std::ops::IndexMut<usize, Output = f64>>(
    slots: &mut [Slot<X>],
    from: usize,
    mask: &[bool],
    rows: &[f64],
    n: usize,
) {
    for (b, s) in slots.iter_mut().enumerate().filter(|(b, _)| mask[*b]) {
        for r in 0..n {
            s.x[from + r] = rows[b * n + r];
        }
    }
}
