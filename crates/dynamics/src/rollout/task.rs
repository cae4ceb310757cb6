//! One task of the fast kernels: up to [`GROUP`] chunks of `W` trajectories, advanced step by
//! step.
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

use super::failure::SampleCheck;
use super::inputs::{SpeedSource, TaskSpeeds};
use super::kinematics::SequenceAxes;
use super::lane_models::{LaneModel, LaneState, VehicleLanes};
use super::schedule::GROUP;
use super::Record;
use crate::error::Result;
use crate::lanes::{Lane, Shuffle};
use crate::models::{ModelOptions, State};
use crate::scheme::{Tableau, MAX_STAGES};
use crate::sequence::{EulerSequence, Trig};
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
    /// A cost accumulated per trajectory at every sample (`cost.rs`), or none.
    pub cost: Option<&'a super::cost::CostSink<'a>>,
}

/// One task: the job's trajectories `first .. first + outcomes.len()` (at most `GROUP * W`),
/// writing their `samples` (`(trajectories, samples, 12)`) and `outcomes`; `SOLO`: a single
/// trajectory (in every lane).
#[inline(always)]
pub(super) fn task<M: LaneModel, L: Shuffle, const ZYX: bool, const SOLO: bool>(
    job: &Job<'_>,
    source: &dyn SpeedSource,
    first: usize,
    samples: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    let w = L::W;
    let seq = job.options.sequence;
    let axes = if ZYX {
        const { SequenceAxes::new(EulerSequence::Zyx) }
    } else {
        SequenceAxes::new(seq)
    };
    let count = outcomes.len();
    let chunks = count.div_ceil(w);
    let (tab, h) = (job.tableau, job.dt);
    let mut out = TaskOutput::new(samples, outcomes, job.first + first);
    // Lane l of chunk c is trajectory trajectories[c][l] (index in the job), the tail
    // repeating the last one.
    let trajectories: [[usize; 8]; GROUP] =
        std::array::from_fn(|c| std::array::from_fn(|l| first + (c * w + l).min(count - 1)));
    let vehicles: Vec<VehicleLanes<L>> = (0..chunks)
        .map(|c| VehicleLanes::new(|l| job.fleet.get(trajectories[c][l])))
        .collect();
    let check = SampleCheck::<L>::new(seq, job.dt, job.tol);
    // Bit l of alive[c]: lane l of chunk c is a trajectory still running.
    let mut alive = [0u32; GROUP];
    // The chunks' native states, and the singularity measures of their previous samples.
    let mut x = [[L::splat(0.0); 12]; GROUP];
    let mut measure = [L::splat(0.0); GROUP];
    // Their middle angles (the resolution test).
    let mut eta2 = [L::splat(0.0); GROUP];
    for c in 0..chunks {
        let lanes = w.min(count - c * w);
        (alive[c], x[c]) = start::<M, L>(job, &axes, &trajectories[c], lanes, c * w, &mut out);
    }
    let shared = source.shared();
    let n_rotors = job.fleet.get(first).1.n_rotors();
    let with_rate = job.options.rotor_acceleration;
    let nodes = &tab.c[..tab.stages];
    let chunk_trajectories = &trajectories[..chunks];
    let mut speeds = TaskSpeeds::new(source, chunk_trajectories, w, n_rotors, nodes, with_rate);
    // With a shared input and a shared vehicle, every chunk has the same drive: mixed once.
    let same_drive = shared && matches!(job.fleet, Fleet::Shared(..));
    // (Evaluating a shared input a step ahead, off the chain of the step, measured no faster.)
    let mut drives = [Drive::zero(); MAX_STAGES];
    let drives = &mut drives[..tab.stages];
    let mut times = [0.0; MAX_STAGES];
    let mut slot = 0;
    // The chunks' costs so far (with `job.cost`).
    let mut costs = [L::splat(0.0); GROUP];
    for k in 0..=job.steps {
        if job.cancel.polled_at(k) {
            for c in 0..chunks {
                for l in (0..w).filter(|&l| alive[c] & (1 << l) != 0) {
                    out.stop(c * w + l, slot, crate::Error::Cancelled);
                }
            }
            break;
        }
        let keep = job.record.keeps(k, job.steps);
        let last = k == job.steps;
        stage_times(tab, k, h, &mut times);
        let times = &times[..tab.stages];
        if shared && !last {
            speeds.evaluate(0, k, times);
            if same_drive {
                speeds.mix(&vehicles[0], drives);
            }
        }
        let mut any_alive = false;
        for c in 0..chunks {
            if alive[c] == 0 {
                continue;
            }
            any_alive = true;
            let xc = x[c];
            let trig = Trig::of_lanes::<SOLO>([xc[3], xc[4], xc[5]]);
            let m = check.measure(&trig);
            if k > 0 {
                let verdict = check.check(&xc, m, (measure[c], eta2[c]), k);
                let stopped = alive[c] & verdict.failing;
                if stopped != 0 {
                    out.stop_lanes(&check, &verdict, stopped, c * w, slot);
                    alive[c] &= !stopped;
                }
            }
            measure[c] = m;
            eta2[c] = xc[4];
            if let Some(sink) = job.cost {
                let q = if k == 0 {
                    std::array::from_fn(|i| L::from_fn(|l| job.q0[trajectories[c][l]][i]))
                } else {
                    M::q_from_native(&axes, &xc, &trig)
                };
                costs[c] = costs[c] + sink.cost.state(k, job.steps, &q);
            }
            // The first sample is q0 itself, written by `start`.
            if keep && k > 0 {
                out.write_lanes(&M::q_from_native(&axes, &xc, &trig), alive[c], c * w, slot);
            }
            if last {
                continue;
            }
            if !shared {
                speeds.evaluate(c, k, times);
            }
            if !same_drive {
                speeds.mix(&vehicles[c], drives);
            }
            if let Some(sink) = job.cost {
                costs[c] = costs[c] + sink.cost.input(|r| speeds.first_node(r));
            }
            let vehicle = &vehicles[c];
            // Inlined, as every closure here: a closure left out of line would be compiled
            // without the kernel's target features.
            x[c] = tab.step_lanes(
                h,
                &xc,
                #[inline(always)]
                |i, xi| {
                    // Stage 1 evaluates at x itself, whose sines and cosines are at hand.
                    let trig = if i == 0 {
                        trig
                    } else {
                        Trig::of_lanes::<SOLO>([xi[3], xi[4], xi[5]])
                    };
                    M::derivative(vehicle, &job.options, &axes, xi, &trig, &drives[i])
                },
            );
        }
        if keep {
            slot += 1;
        }
        if !any_alive {
            break;
        }
    }
    if let Some(sink) = job.cost {
        for c in 0..chunks {
            let a = costs[c].to_array();
            for l in 0..w.min(count - c * w) {
                let local = c * w + l;
                let ok = out.outcomes[local].is_ok();
                sink.put(first + local, if ok { a[l] } else { f64::NAN });
            }
        }
    }
}

/// Starts the chunk whose lane `l` is trajectory `trajectories[l]` of the job (the task's
/// `chunk_start + l`), `lanes` of them real: checks each `q0` as the reference does (a failing
/// one stops there), writes the first sample (`q0` itself, if kept), and returns the bits of the
/// lanes that run and the chunk's native state.
#[inline(always)]
fn start<M: LaneModel, L: Shuffle>(
    job: &Job<'_>,
    axes: &SequenceAxes,
    trajectories: &[usize; 8],
    lanes: usize,
    chunk_start: usize,
    out: &mut TaskOutput<'_>,
) -> (u32, LaneState<L>) {
    let check = SampleCheck::<f64>::new(job.options.sequence, job.dt, job.tol);
    let mut alive = 0;
    for l in 0..lanes {
        let b = trajectories[l];
        match check.check_state(&job.q0[b], job.first + b, 0, (0.0, 0.0)) {
            Ok(_) => {
                alive |= 1 << l;
                if job.record.keeps(0, job.steps) {
                    out.write_q0(chunk_start + l, &job.q0[b]);
                }
            }
            Err(e) => out.stop(chunk_start + l, 0, e),
        }
    }
    let q: LaneState<L> = std::array::from_fn(|i| L::from_fn(|l| job.q0[trajectories[l]][i]));
    (alive, M::native_from_q(axes, &q))
}

/// The stage times `t_k + c_s h` of step `k`.
#[inline(always)]
fn stage_times(tab: &Tableau, k: usize, h: f64, out: &mut [f64; MAX_STAGES]) {
    let t = k as f64 * h;
    for s in 0..tab.stages {
        out[s] = t + tab.c[s] * h;
    }
}

/// Where a task writes: its trajectories' samples and outcomes.
pub(super) struct TaskOutput<'a> {
    /// `(trajectories, samples, 12)`, `per` values per trajectory.
    pub samples: &'a mut [f64],
    /// Values per trajectory.
    pub per: usize,
    /// One per trajectory.
    pub outcomes: &'a mut [Result<()>],
    /// The index errors report for the task's first trajectory.
    pub first_reported: usize,
}

impl<'a> TaskOutput<'a> {
    fn new(samples: &'a mut [f64], outcomes: &'a mut [Result<()>], first_reported: usize) -> Self {
        Self {
            per: samples.len() / outcomes.len(),
            samples,
            outcomes,
            first_reported,
        }
    }

    /// The first sample of the task's trajectory `local`: `q0` itself (not its round trip
    /// through native coordinates).
    fn write_q0(&mut self, local: usize, q0: &State) {
        let o = local * self.per;
        self.samples[o..o + 12].copy_from_slice(q0.as_slice());
    }

    /// Sample `slot` of the lanes `alive` (bits) of a chunk in canonical `q`, lane `l` being
    /// the task's trajectory `chunk_start + l`.
    #[inline(always)]
    fn write_lanes<L: Lane>(
        &mut self,
        q: &LaneState<L>,
        alive: u32,
        chunk_start: usize,
        slot: usize,
    ) {
        let mut cols = [[0.0; 8]; 12];
        for i in 0..12 {
            q[i].store(&mut cols[i]);
        }
        for l in 0..L::W {
            if alive & (1 << l) != 0 {
                let o = (chunk_start + l) * self.per + slot * 12;
                let row = &mut self.samples[o..o + 12];
                for i in 0..12 {
                    row[i] = cols[i][l];
                }
            }
        }
    }
}
