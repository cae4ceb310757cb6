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
//! has them, for the Euler-angle models) the states stay in structure-of-arrays lanes between
//! calls and are advanced by the rollout kernels' own code (`rollout/stepping.rs`), bit-identical
//! to a fast-kernel rollout; on the reference path (`kernel = Reference`, and always for
//! `ne-quat`, which has no fast kernel yet) one trajectory at a time through `models/*.rs`,
//! bit-identical to a reference rollout. The stepper has no motor or wind yet.
//!
//! A trajectory that reaches the Euler singularity (models with Euler angles) or a non-finite
//! state stops: its [`Status`] names the step, its `q` reads NaN (as a rollout's
//! `on_error = "nan"`), further steps leave it alone, and [`Stepper::reset`] restarts it.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::input::{check_speeds, RotorInput};
use crate::models::{
    EulerLagrange, Model, ModelKind, NewtonEuler, NewtonEulerQuat, QuatState, RevisedEulerLagrange,
    State,
};
#[cfg(target_arch = "x86_64")]
use crate::rollout::stepping::{lane_kernel, LaneStepper, Settings};
use crate::rollout::{check_finite, Kernel, SampleCheck, SimConfig, Simulator};
use crate::scheme::Tableau;
use crate::vehicle::{Mixer, RigidBody, Vehicle};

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

/// One trajectory: native state `x`, canonical `q` (after the last step; the previous angles
/// from which ne-quat continues its Euler angles), the previous singularity measure and middle
/// angle (for the resolution check), the steps
/// taken and the status.
#[derive(Clone, Copy, Debug)]
struct Slot<X> {
    x: X,
    q: State,
    measure: (f64, f64),
    step: usize,
    status: Status,
}

#[derive(Clone, Debug)]
enum Slots {
    Euler(Vec<Slot<State>>),
    Quat(Vec<Slot<QuatState>>),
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

/// The stepper carries none of the effects of docs/design.md section 7 yet: a vehicle with a
/// first-order motor or drag is refused by name (`name` its argument) rather than flown
/// without them (rollouts carry every effect).
fn check_no_effects(name: &str, v: &Vehicle) -> Result<()> {
    if !v.motor.is_ideal() {
        return Err(Error::invalid(
            format!("{name}.motor.time_constant"),
            "0: the stepper has ideal motors only (rollouts carry first-order motors)",
            v.motor.time_constant,
        ));
    }
    if !v.drag.is_zero() {
        return Err(Error::invalid(
            format!("{name}.drag"),
            "no drag: the stepper carries none yet (rollouts do)",
            format!("{:?}", v.drag),
        ));
    }
    Ok(())
}

impl Simulator {
    /// A [`Stepper`] of `q0.len()` trajectories from `q0`, flying this simulator's vehicle or,
    /// with `vehicles`, `vehicles[b]` for trajectory `b` (validated as in
    /// [`Simulator::rollout_batch_vehicles`]). `q0` must be finite.
    pub fn stepper(&self, q0: &[State], vehicles: Option<&[Vehicle]>) -> Result<Stepper> {
        check_no_effects("vehicle", self.vehicle())?;
        let fleet = match vehicles {
            None => None,
            Some(v) => {
                for (b, v) in v.iter().enumerate() {
                    check_no_effects(&format!("vehicles[{b}]"), v)?;
                }
                let bodies = self.fleet_bodies(v, q0.len())?;
                Some(
                    bodies
                        .into_iter()
                        .zip(v)
                        .map(|(b, v)| Ok((b, v.mixer()?, v.clone())))
                        .collect::<Result<Vec<_>>>()?,
                )
            }
        };
        let config = *self.config();
        let slots = if config.model.has_euler_singularity() {
            Slots::Euler(vec![empty(State::zeros()); q0.len()])
        } else {
            Slots::Quat(vec![empty(QuatState::zeros()); q0.len()])
        };
        let body = self.vehicle().body()?;
        let mut engine = Engine::Reference(slots);
        #[cfg(target_arch = "x86_64")]
        if let Some(kernel) = lane_kernel(self.kernel(), config.model, q0.len()) {
            check_finite_rows(q0)?;
            let settings = Settings {
                model: config.model,
                options: config.options,
                dt: config.dt,
                tol: config.singularity_tolerance,
                tableau: config.scheme.tableau(),
            };
            let vehicle = |b: usize| match &fleet {
                Some(f) => (&f[b].0, &f[b].2),
                None => (&body, self.vehicle()),
            };
            let lanes = LaneStepper::new(settings, kernel, q0, &vehicle, fleet.is_some());
            engine = Engine::Lanes(Box::new(lanes), kernel);
        }
        let mut stepper = Stepper {
            config,
            body,
            mixer: self.mixer().clone(),
            vehicle: self.vehicle().clone(),
            fleet,
            engine,
        };
        if let Engine::Reference(_) = stepper.engine {
            stepper.reset(&vec![true; q0.len()], q0)?;
        }
        Ok(stepper)
    }
}

fn empty<X>(x: X) -> Slot<X> {
    Slot {
        x,
        q: State::zeros(),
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
            Engine::Reference(Slots::Euler(s)) => s.len(),
            Engine::Reference(Slots::Quat(s)) => s.len(),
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
            Engine::Reference(Slots::Euler(s)) => (s[b].step, s[b].status),
            Engine::Reference(Slots::Quat(s)) => (s[b].step, s[b].status),
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(l, _) => l.trajectory(b),
        }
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
    /// step 0, as a rollout from it would.
    pub fn reset(&mut self, mask: &[bool], q0: &[State]) -> Result<()> {
        let batch = self.batch();
        if mask.len() != batch {
            return Err(Error::shape(
                "mask",
                format!("({batch},)"),
                format!("({},)", mask.len()),
            ));
        }
        if q0.len() != batch {
            return Err(Error::shape(
                "q0",
                format!("({batch}, 12)"),
                format!("({}, 12)", q0.len()),
            ));
        }
        check_finite_masked(Some(mask), q0)?;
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
                lanes.reset(mask, q0);
                return Ok(());
            }
        };
        match slots {
            Slots::Euler(slots) => {
                for (b, slot) in slots.iter_mut().enumerate().filter(|(b, _)| mask[*b]) {
                    let q = &q0[b];
                    let x = match cfg.model {
                        ModelKind::NewtonEuler => {
                            NewtonEuler::new(body_of(b), opts).native_from_q(q)
                        }
                        _ => *q,
                    };
                    *slot = empty(x);
                    slot.q = *q;
                    match check.check_state(q, b, 0, (0.0, 0.0)) {
                        Ok(m) => slot.measure = m,
                        Err(e) => {
                            slot.status = Status::of(&e);
                            slot.q = State::repeat(f64::NAN);
                        }
                    }
                }
            }
            Slots::Quat(slots) => {
                for (b, slot) in slots.iter_mut().enumerate().filter(|(b, _)| mask[*b]) {
                    *slot = empty(NewtonEulerQuat::new(body_of(b), opts).native_from_q(&q0[b]));
                    slot.q = q0[b];
                }
            }
        }
        Ok(())
    }

    /// Replaces the vehicle of the trajectories `b` with `mask[b]` by `vehicles[b]` (domain
    /// randomization per episode; `vehicles` holds one vehicle per trajectory, validated as in
    /// [`Simulator::rollout_batch_vehicles`], the unmasked ones ignored). Call [`Stepper::reset`]
    /// for them next: the new vehicle flies from the next step on.
    pub fn set_vehicles(&mut self, mask: &[bool], vehicles: &[Vehicle]) -> Result<()> {
        let batch = self.batch();
        if mask.len() != batch {
            return Err(Error::shape(
                "mask",
                format!("({batch},)"),
                format!("({},)", mask.len()),
            ));
        }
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
            check_no_effects(&format!("vehicles[{b}]"), v)?;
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
        #[cfg(target_arch = "x86_64")]
        if let Engine::Lanes(lanes, _) = &mut self.engine {
            lanes.set_vehicles(mask, &|b| (&fleet[b].0, &fleet[b].2));
        }
        Ok(())
    }

    /// Advances every running trajectory by `steps` steps, trajectory `b` under the rotor
    /// speeds `u[b * n .. (b + 1) * n]` (rad/s, row-major `(batch, n_rotors)`, finite and
    /// `>= 0`) held over all of them. Batches of at least 64 run in parallel on rayon's pool.
    pub fn step(&mut self, u: &[f64], steps: usize) -> Result<()> {
        let (batch, n) = (self.batch(), self.n_rotors());
        if Some(u.len()) != batch.checked_mul(n) {
            return Err(Error::shape(
                "u",
                format!("({batch}, {n}) (batch, n_rotors)"),
                format!("{} values", u.len()),
            ));
        }
        check_speeds(u, n, "u")?;
        let cfg = self.config;
        let opts = cfg.options;
        let (body, mixer, fleet) = (self.body, &self.mixer, self.fleet.as_deref());
        let tab = cfg.scheme.tableau();
        let slots = match &mut self.engine {
            Engine::Reference(slots) => slots,
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(lanes, _) => {
                lanes.step(u, steps);
                return Ok(());
            }
        };
        let env = Env {
            cfg: &cfg,
            body,
            mixer,
            fleet,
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
        }
        Ok(())
    }

    /// Writes canonical `q` of every trajectory into `out` (row-major `(batch, 12)`; NaN rows
    /// for stopped trajectories).
    pub fn read_q(&self, out: &mut [f64]) -> Result<()> {
        let batch = self.batch();
        if out.len() != batch * 12 {
            return Err(Error::shape(
                "out",
                format!("({batch}, 12)"),
                format!("{} values", out.len()),
            ));
        }
        let rows = out.chunks_exact_mut(12);
        match &self.engine {
            Engine::Reference(Slots::Euler(s)) => rows
                .zip(s)
                .for_each(|(o, s)| o.copy_from_slice(s.q.as_slice())),
            Engine::Reference(Slots::Quat(s)) => rows
                .zip(s)
                .for_each(|(o, s)| o.copy_from_slice(s.q.as_slice())),
            #[cfg(target_arch = "x86_64")]
            Engine::Lanes(lanes, _) => lanes.read_q(out),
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
    fleet: Option<&'a [(RigidBody, Mixer, Vehicle)]>,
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

    /// `ne-quat`: the quaternion step loop of the reference rollout (its angles continued
    /// from the previous step's at every step).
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
                    let eta = slot.q.fixed_rows::<3>(3).into_owned();
                    slot.q = model.q_from_native(&slot.x, &eta);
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
