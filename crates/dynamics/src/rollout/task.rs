//! One task of the fast kernels: up to [`GROUP`] chunks of `W` trajectories, advanced step by
//! step (what drives the chunks, their inputs, vehicles and winds, in `task_inputs.rs`, which
//! `"ne-quat"`'s task in `lane_quat.rs` shares).
//!
//! Layout: structure of arrays, `x[i]` holds component `i` of `W` states (a chunk). A task
//! advances its chunks step by step, so an input shared by the batch (a
//! [`Shared`](crate::Shared) sinusoid, say) is evaluated, and with a shared vehicle mixed into
//! thrust and moments, once per step for `GROUP * W` trajectories. Each task is one call of a
//! function compiled for the instruction set (`dispatch.rs`) and monomorphized over the model:
//! the scheme is a runtime tableau and the Euler sequence ([`SequenceAxes`]) is data, except
//! that the paper's `zyx` has kernels of its own with the axes as constants. Each kernel inlines
//! its derivative once, which keeps the compile time reasonable. Lanes past the end of the batch
//! repeat its last trajectory and are never recorded. A single trajectory (which fills every
//! lane) has 4-wide kernels of its own that evaluate its three angles' sines and cosines in one
//! vector ([`Trig::of_solo`]): a lone trajectory is bound by the floating-point ports, not by
//! memory.
//!
//! Determinism: every lane runs the same IEEE operations in the same order, whatever its lane,
//! chunk, task, thread or instruction set, so a trajectory's samples are bit-identical alone,
//! in any batch, on any thread count and with either fast kernel.

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use super::cost::{CostSink, LaneCost};
use super::failure::SampleCheck;
use super::inputs::{RotorDrive, SpeedSource};
use super::kinematics::SequenceAxes;
use super::lane_effects::EffectLanes;
use super::lane_models::{LaneModel, LaneState, VehicleLanes};
use super::schedule::GROUP;
use super::stream::{Staging, STREAM_BYTES};
use super::task_inputs::{chunk_trajectories, TaskInputs};
use super::Record;
use crate::effects::Wind;
use crate::error::Result;
use crate::lanes::{Lane, Shuffle};
use crate::models::{ModelOptions, State};
use crate::scheme::{Tableau, MAX_STAGES};
use crate::sequence::Trig;
use crate::vehicle::{Drive, RigidBody, Vehicle};

/// Which vehicle each trajectory flies.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Fleet<'a> {
    /// One vehicle for the whole batch.
    Shared(&'a RigidBody, &'a Vehicle),
    /// Trajectory `b` flies `vehicles[b]` (rigid-body part `bodies[b]`).
    Each(&'a [RigidBody], &'a [Vehicle]),
}

impl Fleet<'_> {
    pub(super) fn get(&self, b: usize) -> (&RigidBody, &Vehicle) {
        match *self {
            Fleet::Shared(body, veh) => (body, veh),
            Fleet::Each(bodies, vehicles) => (&bodies[b], &vehicles[b]),
        }
    }
}

/// Everything a rollout's tasks share.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Job<'a> {
    /// Model options (sequence, gyroscopic, rotor acceleration).
    pub options: ModelOptions,
    /// Step, s.
    pub dt: f64,
    /// Steps.
    pub steps: usize,
    /// Which samples to keep.
    pub record: Record,
    /// Singularity tolerance, rad.
    pub tol: f64,
    /// The scheme.
    pub tableau: &'static Tableau,
    /// Initial canonical states, one per trajectory.
    pub q0: &'a [State],
    /// The vehicles.
    pub fleet: Fleet<'a>,
    /// Index of trajectory 0 in error messages.
    pub first: usize,
    /// Polled every [`POLL_STEPS`](crate::cancel::POLL_STEPS) steps.
    pub cancel: &'a crate::Cancel,
    /// Motors, drag and wind (`None`: the paper's models, on the kernels without them).
    pub effects: Option<&'a EffectsJob<'a>>,
    /// A cost accumulated per trajectory at every sample (`cost.rs`), or none.
    pub cost: Option<&'a super::cost::CostSink<'a>>,
}

/// The effects of docs/design.md section 7 in a job (`None` in [`Job::effects`]: the paper's
/// models, on kernels that carry none of it).
#[derive(Clone, Copy, Debug)]
pub(crate) struct EffectsJob<'a> {
    /// The wind: none (calm), one for every trajectory, or one per trajectory.
    pub winds: &'a [Wind<'a>],
    /// The motor speeds at `t = 0`, row-major `(batch, n_rotors)`, rad/s; empty with ideal
    /// motors (then the speeds are the commands and are no states).
    pub u0: &'a [f64],
}

impl<'a> EffectsJob<'a> {
    /// Trajectory `b`'s wind.
    pub(super) fn wind(&self, b: usize) -> Wind<'a> {
        match self.winds.len() {
            0 => Wind::Calm,
            1 => self.winds[0],
            _ => self.winds[b],
        }
    }

    /// Whether the motor speeds are states (first-order motors).
    pub(super) fn motor(&self) -> bool {
        !self.u0.is_empty()
    }
}

/// One task: the job's trajectories `first .. first + outcomes.len()` (at most `GROUP * W`),
/// writing their `samples` (`(trajectories, samples, 12)`), motor `speeds`
/// (`(trajectories, samples, n_rotors)`, or empty not to keep them) and `outcomes`; `SOLO`: a
/// single trajectory (in every lane).
///
/// The state of a chunk has `D` components per lane: the model's native state in `0..12` and,
/// with first-order motors, the motor speeds in `12..12 + n_rotors` (docs/design.md section 7:
/// the rollout's state is `[q, u]`, integrated by the same tableau; `D >= 12 + n_rotors`, the
/// rest stays zero). `FX`: the kernel carries the effects of [`EffectsJob`] (motors, drag,
/// wind); without it (`D = 12`) it is the paper's models alone, with no trace of them.
#[inline(always)]
pub(super) fn task<
    M: LaneModel,
    L: Shuffle,
    const ZYX: bool,
    const SOLO: bool,
    const D: usize,
    const FX: bool,
>(
    job: &Job<'_>,
    source: &dyn SpeedSource,
    first: usize,
    samples: &mut [f64],
    speeds_out: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    let w = L::W;
    let seq = job.options.sequence;
    let axes = SequenceAxes::of::<ZYX>(seq);
    let count = outcomes.len();
    let chunks = count.div_ceil(w);
    let (tab, h) = (job.tableau, job.dt);
    let n_rotors = job.fleet.get(first).1.n_rotors();
    // With first-order motors the speeds are states: rows 12..12 + n of the chunk's state.
    let motor = FX && job.effects.is_some_and(|e| e.motor());
    let motor_rows = if motor { n_rotors } else { 0 };
    assert!(
        D >= 12 + motor_rows,
        "a {D}-component state holds no {motor_rows} motor speeds"
    );
    let mut out = TaskOutput::new((job, first), samples, speeds_out, motor_rows, outcomes);
    let trajectories = chunk_trajectories(first, count, w);
    let check = SampleCheck::<L>::new(seq, job.dt, job.tol);
    // Bit l of alive[c]: lane l of chunk c is a trajectory still running.
    let mut alive = [0u32; GROUP];
    // The chunks' states, and the singularity measures of their previous samples.
    let mut x = [[L::splat(0.0); D]; GROUP];
    let mut measure = [L::splat(0.0); GROUP];
    // Their middle angles (the resolution test).
    let mut eta2 = [L::splat(0.0); GROUP];
    for c in 0..chunks {
        let lanes = w.min(count - c * w);
        (alive[c], x[c]) = start::<M, L, D>(
            job,
            &axes,
            &trajectories[c],
            lanes,
            c * w,
            motor_rows,
            &mut out,
        );
    }
    let mut inputs = TaskInputs::<L, FX>::new(job, source, &trajectories[..chunks], motor_rows);
    let mut slot = 0;
    // The chunks' costs so far (with `job.cost`), and the cost's lanes.
    let mut lane_cost = job.cost.map(|sink| LaneCost::<L>::new(sink.cost));
    let mut costs = [L::splat(0.0); GROUP];
    for k in 0..=job.steps {
        if job.cancel.polled_at(k) {
            out.cancel(&alive[..chunks], w, slot);
            break;
        }
        let keep = job.record.keeps(k, job.steps);
        let last = k == job.steps;
        inputs.step(tab, k, h, last);
        // The cost's terms at this step, the same for every chunk.
        let step_cost = lane_cost.as_mut().map(|c| c.at(k, job.steps));
        let mut any_alive = false;
        for c in 0..chunks {
            if alive[c] == 0 {
                continue;
            }
            any_alive = true;
            let xc = x[c];
            let native = head(&xc);
            let trig = Trig::of_lanes::<SOLO>([xc[3], xc[4], xc[5]]);
            let m = check.measure(&trig);
            if k > 0 {
                let verdict = check.check(&native, m, (measure[c], eta2[c]), k);
                let stopped = alive[c] & verdict.failing;
                if stopped != 0 {
                    out.stop_lanes(&check, &verdict, stopped, c * w, slot);
                    alive[c] &= !stopped;
                }
                if motor {
                    // As the reference: a non-finite motor speed stops the trajectory too.
                    let stopped = alive[c] & !finite_rows(&xc, 12, motor_rows);
                    if stopped != 0 {
                        out.stop_non_finite::<L>(stopped, c * w, slot, k, job.dt);
                        alive[c] &= !stopped;
                    }
                }
            }
            measure[c] = m;
            eta2[c] = xc[4];
            if last {
                // No step follows: the last sample converts on its own.
                let q = M::q_from_native(&axes, &native, &trig);
                if let Some(cost) = &step_cost {
                    let q = if k == 0 {
                        q0_lanes(job, &trajectories[c])
                    } else {
                        q
                    };
                    costs[c] = costs[c] + cost.state(|i| q[i]);
                }
                if keep && k > 0 {
                    out.write_lanes(&q, alive[c], c * w, slot);
                    out.write_speeds(&xc, 12, alive[c], c * w, slot);
                }
                continue;
            }
            inputs.chunk(c, k);
            let inputs = &inputs;
            let (vehicle, effect) = (&inputs.vehicles[c], inputs.effects.get(c));
            // Rows 0..6 of the derivative of stage 1 (at x itself).
            let mut rates = [L::splat(0.0); 6];
            // Inlined, as every closure here: a closure left out of line would be compiled
            // without the kernel's target features.
            x[c] = tab.step_lanes(
                h,
                &xc,
                #[inline(always)]
                |i, zi| {
                    let zd = stage_derivative::<M, L, SOLO, D, FX>(
                        vehicle,
                        &job.options,
                        &axes,
                        (i, zi),
                        &trig,
                        effect,
                        inputs.commanded(i),
                        #[inline(always)]
                        |fx, zd| inputs.effect_drive(fx, c, i, zi, zd, 12),
                    );
                    if i == 0 {
                        rates.copy_from_slice(&zd[..6]);
                    }
                    zd
                },
            );
            if job.cost.is_none() && !(keep && k > 0) {
                continue;
            }
            // The sample at the step's start, FSAL-like: canonical q = (p, eta, p_dot,
            // eta_dot), and (p_dot, eta_dot) are rows 0..6 of the derivative the step's first
            // stage has just evaluated at x, with x's sines and cosines (`LaneModel`: rows 0..6
            // of every native state are (p, eta)). For N-E they are R v and W^-1 omega by the
            // very operations of `q_from_native`, for E-L and r-E-L rows 6..12 of x copied: the
            // same bits as converting, without a second R, W^-1 and 1 / det W per sample.
            // Component i of q: native row i for i < 6, rates row i - 6 after.
            let q_at = |i: usize| if i < 6 { native[i] } else { rates[i - 6] };
            if let Some(cost) = &step_cost {
                // The sample read in place, through `q_at` (no array of q).
                let state = if k == 0 {
                    let q0 = q0_lanes(job, &trajectories[c]);
                    cost.state(|i| q0[i])
                } else {
                    cost.state(q_at)
                };
                costs[c] = costs[c] + state;
                costs[c] = costs[c] + cost.input(inputs.speeds.commands(0));
            }
            // The first sample is q0 itself, written by `start`.
            if keep && k > 0 {
                // (Copied in, not `std::array::from_fn`: out of line, it would lack the
                // kernel's target features, `lanes.rs`.)
                let mut q = native;
                q[6..].copy_from_slice(&rates);
                out.write_lanes(&q, alive[c], c * w, slot);
                out.write_speeds(&xc, 12, alive[c], c * w, slot);
            }
        }
        if keep {
            slot += 1;
        }
        if !any_alive {
            break;
        }
    }
    out.finish();
    inputs.finish();
    if let Some(sink) = job.cost {
        out.put_costs(sink, first, |local| costs[local / w].to_array()[local % w]);
    }
}

/// The derivative of stage `i` of a step at `z_i` (a chunk's state `[x, u]` of `D`
/// components), the one stage of every fast-kernel step (a rollout's task, the lane stepper's
/// `stepping.rs`): stage 1 evaluates at the step's start, whose sines and cosines `trig0` are
/// at hand (the sample check's), the later stages at their own; with `FX` and `effect`, under
/// the drive of `drive_fx` (motors, drag and wind, docs/design.md section 7: it writes the
/// motor rows of the derivative), else under `plain`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn stage_derivative<
    M: LaneModel,
    L: Shuffle,
    const SOLO: bool,
    const D: usize,
    const FX: bool,
>(
    vehicle: &VehicleLanes<L>,
    options: &ModelOptions,
    axes: &SequenceAxes,
    (i, zi): (usize, &[L; D]),
    trig0: &Trig<L>,
    effect: Option<&EffectLanes<L>>,
    plain: &RotorDrive<L>,
    drive_fx: impl FnOnce(&EffectLanes<L>, &mut [L; D]) -> Drive<L>,
) -> [L; D] {
    let xi = head(zi);
    let trig = if i == 0 {
        *trig0
    } else {
        Trig::of_lanes::<SOLO>([xi[3], xi[4], xi[5]])
    };
    let mut zd = [L::splat(0.0); D];
    let xd = match effect {
        Some(fx) if FX => {
            let drive = drive_fx(fx, &mut zd);
            M::derivative::<L, true>(vehicle, options, axes, &xi, &trig, &drive, Some(fx))
        }
        _ => M::derivative::<L, false>(vehicle, options, axes, &xi, &trig, &plain.drive(), None),
    };
    zd[..12].copy_from_slice(&xd);
    zd
}

/// The drive of a stage with the effects of docs/design.md section 7, rotor `r`'s command at
/// the stage given by `command(r)` (a rollout's
/// [`TaskSpeeds::command`](super::inputs::TaskSpeeds::command), the stepper's held
/// speeds, `stepping.rs`): with first-order motors (`motor_rows` of them, the state `z`
/// holding their speeds in rows `from..`) the mixer of the motor speeds, their rates `u_dot_i
/// = (clamp(u_cmd_i) - u_i) / tau_m` (written into rows `from..` of `z_dot`) and the
/// rotor-drag sums, in one pass over the rotors ([`EffectLanes::motor_drive`]), else
/// `commanded` (the mixer of the commands) and the rotor-drag sums of the commands; then the
/// wind.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn effect_drive_of<L: Shuffle, const D: usize>(
    fx: &EffectLanes<L>,
    vehicle: &VehicleLanes<L>,
    command: impl Fn(usize) -> L,
    commanded: &RotorDrive<L>,
    z: &[L; D],
    z_dot: &mut [L; D],
    (from, motor_rows): (usize, usize),
    with_rate: bool,
    wind: [L; 3],
) -> Drive<L> {
    let mut drive = if motor_rows > 0 {
        fx.motor_drive(
            &vehicle.rotors,
            command,
            #[inline(always)]
            |r| z[from + r],
            #[inline(always)]
            |r, u_dot| z_dot[from + r] = u_dot,
            with_rate,
        )
    } else {
        let mut d = commanded.drive();
        fx.rotor_sums(command, &mut d);
        d
    };
    drive.wind = wind;
    drive
}

/// The initial states of the chunk whose lane `l` is trajectory `trajectories[l]`, in lanes
/// (canonical `q0` itself: the cost's first sample, as a stored rollout's).
#[inline(always)]
fn q0_lanes<L: Lane>(job: &Job<'_>, trajectories: &[usize; 8]) -> LaneState<L> {
    std::array::from_fn(|i| L::from_fn(|l| job.q0[trajectories[l]][i]))
}

/// Components `0..12` of a chunk's state: the model's native state.
#[inline(always)]
pub(super) fn head<L: Lane, const D: usize>(z: &[L; D]) -> LaneState<L> {
    let mut x = [L::splat(0.0); 12];
    x.copy_from_slice(&z[..12]);
    x
}

/// Bit `l` set where rows `from..from + count` of lane `l` are all finite.
#[inline(always)]
pub(super) fn finite_rows<L: Lane, const D: usize>(z: &[L; D], from: usize, count: usize) -> u32 {
    let zero = L::splat(0.0);
    let mut acc = zero;
    for i in from..from + count {
        acc = z[i].mul_add(zero, acc);
    }
    acc.abs().lt(L::splat(1.0))
}

/// Starts the chunk whose lane `l` is trajectory `trajectories[l]` of the job (the task's
/// `chunk_start + l`), `lanes` of them real: checks each `q0` as the reference does (a failing
/// one stops there), writes the first sample (`q0` itself, and the motor speeds at `t = 0`, if
/// kept), and returns the bits of the lanes that run and the chunk's state (native, then
/// `motor_rows` motor speeds).
#[inline(always)]
fn start<M: LaneModel, L: Shuffle, const D: usize>(
    job: &Job<'_>,
    axes: &SequenceAxes,
    trajectories: &[usize; 8],
    lanes: usize,
    chunk_start: usize,
    motor_rows: usize,
    out: &mut TaskOutput<'_>,
) -> (u32, [L; D]) {
    let check = SampleCheck::<f64>::new(job.options.sequence, job.dt, job.tol);
    let u0 = job.effects.map_or(&[][..], |e| e.u0);
    let mut alive = 0;
    for l in 0..lanes {
        let b = trajectories[l];
        match check.check_state(&job.q0[b], job.first + b, 0, (0.0, 0.0)) {
            Ok(_) => {
                alive |= 1 << l;
                if job.record.keeps(0, job.steps) {
                    out.write_q0(chunk_start + l, &job.q0[b]);
                    if motor_rows > 0 {
                        out.write_speeds0(
                            chunk_start + l,
                            &u0[b * motor_rows..(b + 1) * motor_rows],
                        );
                    }
                }
            }
            Err(e) => out.stop(chunk_start + l, 0, e),
        }
    }
    let q: LaneState<L> = q0_lanes(job, trajectories);
    let mut z = [L::splat(0.0); D];
    z[..12].copy_from_slice(&M::native_from_q(axes, &q));
    for r in 0..motor_rows {
        z[12 + r] = L::from_fn(|l| u0[trajectories[l] * motor_rows + r]);
    }
    (alive, z)
}

/// The stage times `t_k + c_s h` of step `k`.
#[inline(always)]
pub(super) fn stage_times(tab: &Tableau, k: usize, h: f64, out: &mut [f64; MAX_STAGES]) {
    let t = k as f64 * h;
    for s in 0..tab.stages {
        out[s] = t + tab.c[s] * h;
    }
}

/// Where a task writes: its trajectories' samples, motor speeds and outcomes.
pub(super) struct TaskOutput<'a> {
    /// `(trajectories, samples, 12)`, `per` values per trajectory.
    pub samples: &'a mut [f64],
    /// Values per trajectory.
    pub per: usize,
    /// `(trajectories, samples, rotors)` motor speeds, `per_speeds` values per trajectory (empty:
    /// not kept).
    pub speeds: &'a mut [f64],
    /// Values of `speeds` per trajectory.
    pub per_speeds: usize,
    /// Motor speeds per sample (`rotors`; 0 without first-order motors).
    pub rotors: usize,
    /// One per trajectory.
    pub outcomes: &'a mut [Result<()>],
    /// The index errors report for the task's first trajectory.
    pub first_reported: usize,
    /// The samples not yet written, when they are streamed (`stream.rs`).
    pub(super) staging: Staging,
}

impl<'a> TaskOutput<'a> {
    /// The output of `job`'s task from trajectory `first` on (its samples are streamed when
    /// the job's come to [`STREAM_BYTES`] or more).
    pub(super) fn new(
        (job, first): (&Job<'_>, usize),
        samples: &'a mut [f64],
        speeds: &'a mut [f64],
        rotors: usize,
        outcomes: &'a mut [Result<()>],
    ) -> Self {
        let per = samples.len() / outcomes.len();
        let stream = job.q0.len() * per * std::mem::size_of::<f64>() >= STREAM_BYTES;
        let first_reported = job.first + first;
        Self {
            staging: Staging::new(outcomes.len(), samples, stream),
            per,
            samples,
            per_speeds: speeds.len() / outcomes.len(),
            speeds,
            rotors,
            outcomes,
            first_reported,
        }
    }

    /// The motor speeds at `t = 0` of the task's trajectory `local` (if kept).
    pub(super) fn write_speeds0(&mut self, local: usize, u0: &[f64]) {
        if self.per_speeds > 0 {
            let o = local * self.per_speeds;
            self.speeds[o..o + u0.len()].copy_from_slice(u0);
        }
    }

    /// Sample `slot` of the motor speeds (rows `from..from + rotors` of `z`) of the lanes
    /// `alive` of a chunk (if kept).
    #[inline(always)]
    pub(super) fn write_speeds<L: Lane, const D: usize>(
        &mut self,
        z: &[L; D],
        from: usize,
        alive: u32,
        chunk_start: usize,
        slot: usize,
    ) {
        if self.per_speeds == 0 {
            return;
        }
        let n = self.rotors;
        for r in 0..n {
            let lanes = z[from + r].to_array();
            for l in 0..L::W {
                if alive & (1 << l) != 0 {
                    self.speeds[(chunk_start + l) * self.per_speeds + slot * n + r] = lanes[l];
                }
            }
        }
    }

    /// The first sample of the task's trajectory `local`: `q0` itself (not its round trip
    /// through native coordinates).
    pub(super) fn write_q0(&mut self, local: usize, q0: &State) {
        let o = local * self.per;
        self.samples[o..o + 12].copy_from_slice(q0.as_slice());
    }

    /// Sample `slot` of the lanes `alive` (bits) of a chunk in canonical `q`, lane `l` being
    /// the task's trajectory `chunk_start + l`.
    #[inline(always)]
    fn write_lanes<L: Shuffle>(
        &mut self,
        q: &LaneState<L>,
        alive: u32,
        chunk_start: usize,
        slot: usize,
    ) {
        if alive == crate::lanes::all_lanes::<L>() {
            // Every lane: an in-register transpose, one row of twelve per lane.
            let mut at = [0; 8];
            if !self.staging.on() {
                for l in 0..8 {
                    at[l] = (chunk_start + l.min(L::W - 1)) * self.per + slot * 12;
                }
                return L::to_rows12(q, self.samples, &at);
            }
            if (0..L::W).all(|l| self.staging.started(chunk_start + l)) {
                // Streamed: the rows go to the ends of their stages, whose whole lines follow.
                for l in 0..8 {
                    at[l] = self.staging.next(chunk_start + l.min(L::W - 1));
                }
                L::to_rows12(q, self.staging.buffer(), &at);
                for l in 0..L::W {
                    self.staging.staged::<L>(self.samples, chunk_start + l, 12);
                }
                return;
            }
        }
        let mut cols = [[0.0; 8]; 12];
        for i in 0..12 {
            q[i].store(&mut cols[i]);
        }
        for l in 0..L::W {
            if alive & (1 << l) != 0 {
                let mut row = [0.0; 12];
                for i in 0..12 {
                    row[i] = cols[i][l];
                }
                self.write_row::<L>(chunk_start + l, slot, &row);
            }
        }
    }

    /// Sample `slot` of the task's trajectory `local`: `row`, staged when streamed.
    #[inline(always)]
    pub(super) fn write_row<L: Shuffle>(&mut self, local: usize, slot: usize, row: &[f64; 12]) {
        let o = local * self.per + slot * 12;
        if self.staging.on() {
            self.staging.push::<L>(self.samples, local, o, row);
        } else {
            self.samples[o..o + 12].copy_from_slice(row);
        }
    }

    /// Every lane still running (bit `l` of `alive[c]`: lane `l` of chunk `c`, `w` lanes a
    /// chunk) stopped, cancelled, at sample `slot`.
    pub(super) fn cancel(&mut self, alive: &[u32], w: usize, slot: usize) {
        for (c, &bits) in alive.iter().enumerate() {
            for l in (0..w).filter(|&l| bits & (1 << l) != 0) {
                self.stop(c * w + l, slot, crate::Error::Cancelled);
            }
        }
    }

    /// Each of the task's trajectories' cost (`cost(local)` of the task's trajectory `local`,
    /// the job's `first + local`) given to `sink`, NaN for a trajectory that failed.
    pub(super) fn put_costs(&self, sink: &CostSink<'_>, first: usize, cost: impl Fn(usize) -> f64) {
        for (local, outcome) in self.outcomes.iter().enumerate() {
            sink.put(
                first + local,
                if outcome.is_ok() {
                    cost(local)
                } else {
                    f64::NAN
                },
            );
        }
    }

    /// The task's trajectories' staged samples written, the streaming stores fenced: call once,
    /// when the task ends.
    pub(super) fn finish(&mut self) {
        self.staging.finish_all(self.samples);
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::effects::Drag;
    use crate::lanes::F64x4;
    use crate::rollout::lane_models::{
        EulerLagrangeLanes, NewtonEulerLanes, RevisedEulerLagrangeLanes,
    };
    use crate::sequence::EulerSequence;
    use crate::test_common::{near_centre_state, random_vehicle_with};
    use crate::vehicle::mix;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The task forms each sample from the step's first stage (FSAL-like): rows 0..6 of a
    /// lane model's derivative at `x` are exactly rows 6..12 of `q_from_native(x)`, bit for
    /// bit, for every model, sequence and option, with and without the effects (drag on).
    #[test]
    fn stage_one_rates_are_the_sample_rates() {
        fn check<M: LaneModel>(rng: &mut ChaCha8Rng) {
            for seq in EulerSequence::ALL {
                for (gyroscopic, rotor_acceleration) in [(true, false), (false, true)] {
                    let options = ModelOptions {
                        sequence: seq,
                        gyroscopic,
                        rotor_acceleration,
                    };
                    let axes = SequenceAxes::new(seq);
                    for _ in 0..4 {
                        let n = rng.random_range(3..9);
                        let mut vehicle = random_vehicle_with(rng, n);
                        vehicle.drag = Drag {
                            linear: [0.1, 0.2, 0.3],
                            parasitic: [0.01, 0.02, 0.03],
                            rotor: [1e-4, 2e-4],
                        };
                        let body = vehicle.body().unwrap();
                        let lanes = VehicleLanes::<F64x4>::new(|_| (&body, &vehicle));
                        let fx = EffectLanes::<F64x4>::new(|_| &vehicle);
                        let q: LaneState<F64x4> = {
                            let qs: Vec<State> =
                                (0..4).map(|_| near_centre_state(rng, seq)).collect();
                            std::array::from_fn(|i| F64x4::from_fn(|l| qs[l][i]))
                        };
                        let x = M::native_from_q(&axes, &q);
                        let trig = Trig::of([x[3], x[4], x[5]]);
                        let speeds: Vec<F64x4> = (0..n)
                            .map(|_| F64x4::from_fn(|_| rng.random_range(100.0..900.0)))
                            .collect();
                        let drive = RotorDrive::of(&mix(
                            &lanes.rotors,
                            |r| speeds[r],
                            |_| F64x4::splat(0.0),
                            rotor_acceleration,
                        ));
                        let converted = M::q_from_native(&axes, &x, &trig);
                        for with_fx in [false, true] {
                            let d = |fx_on: bool| {
                                let effect = fx_on.then_some(&fx);
                                let drive_fx = |fx: &EffectLanes<F64x4>, _: &mut [F64x4; 12]| {
                                    let mut d = drive.drive();
                                    fx.rotor_sums(|r| speeds[r], &mut d);
                                    d.wind =
                                        [F64x4::splat(1.5), F64x4::splat(-0.5), F64x4::splat(0.2)];
                                    d
                                };
                                // The same call for both values of the `FX` const parameter.
                                macro_rules! stage {
                                    ($fx:literal) => {
                                        stage_derivative::<M, F64x4, false, 12, $fx>(
                                            &lanes,
                                            &options,
                                            &axes,
                                            (0, &x),
                                            &trig,
                                            effect,
                                            &drive,
                                            drive_fx,
                                        )
                                    };
                                }
                                if fx_on {
                                    stage!(true)
                                } else {
                                    stage!(false)
                                }
                            };
                            let zd = d(with_fx);
                            for i in 0..6 {
                                let (a, b) = (zd[i].to_array(), converted[6 + i].to_array());
                                for l in 0..4 {
                                    assert_eq!(
                                        a[l].to_bits(),
                                        b[l].to_bits(),
                                        "{seq} row {i} lane {l} effects {with_fx}"
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
        if !F64x4::supported() {
            eprintln!("no AVX2 + FMA on this CPU: nothing to compare");
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        check::<NewtonEulerLanes>(&mut rng);
        check::<EulerLagrangeLanes>(&mut rng);
        check::<RevisedEulerLagrangeLanes>(&mut rng);
    }
}
