//! The stateful stepper's engine on the fast kernels ([`crate::stepper`]): the batch's native
//! states stay in structure-of-arrays lanes between calls (one [`Chunk`] of `W` trajectories
//! per lane vector, as a rollout task holds them), advanced by the same tableau step, the same
//! per-lane model derivative, the same vectorized sines and cosines, the same mixer and the
//! same sample checks as a rollout's task (`task.rs`). A rollout with held per-trajectory
//! inputs mixes each step's speeds into one drive per chunk and repeats it over the stages;
//! so does a call here, once per call (the speeds are held over its steps). Every lane runs the
//! same IEEE operations in the same order as in a rollout, so `N` steps in any number of calls
//! are bit-identical to a fast-kernel rollout of the same held rows (and so, the fast kernels
//! being bit-identical across lanes, batch sizes and instruction sets, whatever the batch).
//!
//! Layout: chunk `c` holds trajectories `c W .. c W + W`; the lanes past the end of the batch
//! repeat its last trajectory and are never read. AVX-512 (8 lanes) for batches of more than
//! 4 where the CPU has it, else AVX2 + FMA (4 lanes); a single trajectory fills the 4 lanes
//! and evaluates its three angles' sines and cosines in one vector (`SOLO`), as a rollout of
//! one trajectory does. Every operation on lanes runs inside a function compiled with its
//! instruction set's `#[target_feature]`s, called only on a CPU that has them.

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

use super::failure::SampleCheck;
use super::kinematics::SequenceAxes;
use super::lane_models::{
    EulerLagrangeLanes, LaneModel, LaneState, NewtonEulerLanes, RevisedEulerLagrangeLanes,
    VehicleLanes,
};
use super::Kernel;
use crate::lanes::{F64x4, F64x8, Lane, Shuffle};
use crate::models::{ModelKind, ModelOptions, State};
use crate::scheme::Tableau;
use crate::sequence::{EulerSequence, Trig};
use crate::stepper::Status;
use crate::vehicle::{mix, RigidBody, Vehicle};

/// Chunks per parallel work item (a call of steps is short: fewer, larger items).
const CHUNKS_PER_ITEM: usize = 16;
/// Batches at least this large step in parallel on rayon's pool.
const PARALLEL_BATCH: usize = 256;

/// The settings every call uses.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Settings {
    pub model: ModelKind,
    pub options: ModelOptions,
    pub dt: f64,
    pub tol: f64,
    pub tableau: &'static Tableau,
}

/// `W` trajectories in lanes.
#[derive(Clone, Debug)]
struct Chunk<L: Lane> {
    /// Native states.
    x: LaneState<L>,
    /// Their sines and cosines (stage 1 of the next step, and `q`).
    trig: Trig<L>,
    /// Singularity measure and middle angle of the last sample (the next check's previous).
    measure: L,
    eta2: L,
    /// Bit `l`: lane `l` is a trajectory still running.
    alive: u32,
    /// Steps taken since each lane's reset.
    step: [usize; 8],
    status: [Status; 8],
    /// Per-trajectory vehicles (`None`: the shared one).
    vehicle: Option<VehicleLanes<L>>,
}

#[derive(Clone, Debug)]
struct Lanes<L: Lane> {
    chunks: Vec<Chunk<L>>,
    shared: Box<VehicleLanes<L>>,
}

#[derive(Clone, Debug)]
enum Isa {
    /// 4 lanes; `solo`: a single trajectory in every lane.
    X4(Lanes<F64x4>, bool),
    X8(Lanes<F64x8>),
}

/// A batch of trajectories in lanes (see the [module docs](self)).
#[derive(Clone, Debug)]
pub(crate) struct LaneStepper {
    settings: Settings,
    batch: usize,
    n_rotors: usize,
    isa: Isa,
    /// Each trajectory's `q0`, its `q` until it steps (a rollout's first sample is `q0` itself).
    q0: Vec<State>,
}

/// Which kernel a lane stepper of `batch` trajectories would run with `kernel` (resolved), if
/// any: the stepper takes the reference path otherwise.
pub(crate) fn lane_kernel(kernel: Kernel, model: ModelKind, batch: usize) -> Option<Kernel> {
    if !model.has_euler_singularity() || batch == 0 {
        return None;
    }
    match kernel.resolve() {
        Kernel::Avx512 if batch > 4 => Some(Kernel::Avx512),
        Kernel::Avx512 | Kernel::Avx2 if F64x4::supported() => Some(Kernel::Avx2),
        _ => None,
    }
}

/// Calls `$body` with `$m` the lane model of `$model` (an Euler-angle model).
macro_rules! with_model {
    ($model:expr, |$m:ident| $body:expr) => {
        match $model {
            ModelKind::NewtonEuler => {
                type $m = NewtonEulerLanes;
                $body
            }
            ModelKind::EulerLagrange => {
                type $m = EulerLagrangeLanes;
                $body
            }
            ModelKind::RevisedEulerLagrange => {
                type $m = RevisedEulerLagrangeLanes;
                $body
            }
            ModelKind::NewtonEulerQuat => unreachable!("no lane kernel integrates 'ne-quat'"),
        }
    };
}

impl LaneStepper {
    /// `q0.len()` trajectories on `kernel` (from [`lane_kernel`]), all started from `q0`
    /// (finite), flying `vehicle(b)`; `fleet`: whether the vehicles differ per trajectory.
    pub(crate) fn new<'a>(
        settings: Settings,
        kernel: Kernel,
        q0: &[State],
        vehicle: &dyn Fn(usize) -> (&'a RigidBody, &'a Vehicle),
        fleet: bool,
    ) -> Self {
        let batch = q0.len();
        let n_rotors = vehicle(0).1.n_rotors();
        fn lanes<'a, L: Lane>(
            batch: usize,
            vehicle: &dyn Fn(usize) -> (&'a RigidBody, &'a Vehicle),
            fleet: bool,
        ) -> Lanes<L> {
            let chunk = |c: usize| Chunk {
                x: [L::splat(0.0); 12],
                trig: Trig {
                    c: [L::splat(1.0); 3],
                    s: [L::splat(0.0); 3],
                },
                measure: L::splat(0.0),
                eta2: L::splat(0.0),
                alive: 0,
                step: [0; 8],
                status: [Status::Ok; 8],
                vehicle: fleet
                    .then(|| VehicleLanes::new(|l| vehicle((c * L::W + l).min(batch - 1)))),
            };
            Lanes {
                chunks: (0..batch.div_ceil(L::W)).map(chunk).collect(),
                shared: Box::new(VehicleLanes::new(|_| vehicle(0))),
            }
        }
        let isa = match kernel {
            Kernel::Avx512 => Isa::X8(lanes(batch, vehicle, fleet)),
            _ => Isa::X4(lanes(batch, vehicle, fleet), batch == 1),
        };
        let mut s = Self {
            settings,
            batch,
            n_rotors,
            isa,
            q0: q0.to_vec(),
        };
        s.reset(&vec![true; batch], q0);
        s
    }

    pub(crate) fn batch(&self) -> usize {
        self.batch
    }

    /// Restarts the trajectories `b` with `mask[b]` from `q0[b]` (checked finite by the
    /// caller), as a rollout starts them.
    pub(crate) fn reset(&mut self, mask: &[bool], q0: &[State]) {
        let (s, batch) = (&self.settings, self.batch);
        for b in (0..batch).filter(|&b| mask[b]) {
            self.q0[b] = q0[b];
        }
        with_model!(s.model, |M| match &mut self.isa {
            // SAFETY: `lane_kernel` chose the instruction set this CPU has.
            Isa::X8(lanes) => unsafe { reset_x8::<M>(s, lanes, mask, q0, batch) },
            Isa::X4(lanes, _) => unsafe { reset_x4::<M>(s, lanes, mask, q0, batch) },
        })
    }

    /// Replaces the vehicles of the trajectories `b` with `mask[b]` by `vehicle(b)`.
    pub(crate) fn set_vehicles<'a>(
        &mut self,
        mask: &[bool],
        vehicle: &dyn Fn(usize) -> (&'a RigidBody, &'a Vehicle),
    ) {
        fn set<'a, L: Lane>(
            lanes: &mut Lanes<L>,
            batch: usize,
            mask: &[bool],
            vehicle: &dyn Fn(usize) -> (&'a RigidBody, &'a Vehicle),
        ) {
            let w = L::W;
            for (c, chunk) in lanes.chunks.iter_mut().enumerate() {
                let range = c * w..((c + 1) * w).min(batch);
                if range.clone().any(|b| mask[b]) {
                    chunk.vehicle =
                        Some(VehicleLanes::new(|l| vehicle((c * w + l).min(batch - 1))));
                }
            }
        }
        match &mut self.isa {
            Isa::X8(lanes) => set(lanes, self.batch, mask, vehicle),
            Isa::X4(lanes, _) => set(lanes, self.batch, mask, vehicle),
        }
    }

    /// Advances every running trajectory `steps` steps, trajectory `b` under the speeds
    /// `u[b n .. b n + n]` held (checked by the caller).
    pub(crate) fn step(&mut self, u: &[f64], steps: usize) {
        if steps == 0 {
            return;
        }
        let (s, batch, n) = (&self.settings, self.batch, self.n_rotors);
        let zyx = s.options.sequence == EulerSequence::Zyx;
        let parallel = batch >= PARALLEL_BATCH && !super::sequential();
        macro_rules! run {
            ($lanes:expr, $f:ident) => {{
                let shared = &$lanes.shared;
                let go = |first: usize, chunks: &mut [Chunk<_>]| {
                    // SAFETY: `lane_kernel` chose the instruction set this CPU has.
                    with_model!(s.model, |M| unsafe {
                        if zyx {
                            $f::<M, true>(s, shared, chunks, first, u, n, batch, steps)
                        } else {
                            $f::<M, false>(s, shared, chunks, first, u, n, batch, steps)
                        }
                    })
                };
                if parallel {
                    $lanes
                        .chunks
                        .par_chunks_mut(CHUNKS_PER_ITEM)
                        .enumerate()
                        .for_each(|(i, cs)| go(i * CHUNKS_PER_ITEM, cs));
                } else {
                    go(0, &mut $lanes.chunks);
                }
            }};
        }
        match &mut self.isa {
            Isa::X8(lanes) => run!(lanes, step_x8),
            Isa::X4(lanes, true) => run!(lanes, step_x4_solo),
            Isa::X4(lanes, false) => run!(lanes, step_x4),
        }
    }

    /// Canonical `q` of every trajectory into `out` (`(batch, 12)`; NaN rows for stopped ones).
    pub(crate) fn read_q(&self, out: &mut [f64]) {
        let s = &self.settings;
        with_model!(s.model, |M| match &self.isa {
            // SAFETY: as in `reset`.
            Isa::X8(lanes) => unsafe { read_q_x8::<M>(s, lanes, &self.q0, out) },
            Isa::X4(lanes, _) => unsafe { read_q_x4::<M>(s, lanes, &self.q0, out) },
        })
    }

    /// Steps taken and status of trajectory `b`.
    pub(crate) fn trajectory(&self, b: usize) -> (usize, Status) {
        match &self.isa {
            Isa::X8(lanes) => {
                let c = &lanes.chunks[b / 8];
                (c.step[b % 8], c.status[b % 8])
            }
            Isa::X4(lanes, _) => {
                let c = &lanes.chunks[b / 4];
                (c.step[b % 4], c.status[b % 4])
            }
        }
    }
}

fn axes_of<const ZYX: bool>(options: &ModelOptions) -> SequenceAxes {
    if ZYX {
        const { SequenceAxes::new(EulerSequence::Zyx) }
    } else {
        SequenceAxes::new(options.sequence)
    }
}

/// Lane `l` of `new` where bit `l` of `mask` is set, else of `old`.
#[inline(always)]
fn blend<L: Lane>(mask: u32, new: L, old: L) -> L {
    let (n, o) = (new.to_array(), old.to_array());
    L::from_fn(|l| if mask & (1 << l) != 0 { n[l] } else { o[l] })
}

/// Reset, as a rollout's task starts its chunks (`task::start`): the native state of `q0` in
/// lanes, the sines and cosines and singularity measure of the first sample from the vector
/// `sin_cos`, and `q0` checked one by one as the reference does.
#[inline(always)]
fn reset_lanes<M: LaneModel, L: Shuffle>(
    s: &Settings,
    lanes: &mut Lanes<L>,
    mask: &[bool],
    q0: &[State],
    batch: usize,
) {
    let w = L::W;
    let axes = axes_of::<false>(&s.options);
    let check = SampleCheck::<L>::new(s.options.sequence, s.dt, s.tol);
    let check1 = SampleCheck::<f64>::new(s.options.sequence, s.dt, s.tol);
    for (c, chunk) in lanes.chunks.iter_mut().enumerate() {
        let b_of = |l: usize| (c * w + l).min(batch - 1);
        let mut bits = 0u32;
        for l in 0..w {
            if c * w + l < batch && mask[c * w + l] {
                bits |= 1 << l;
            }
        }
        // The tail lanes follow the last trajectory.
        if (c + 1) * w > batch && mask[batch - 1] {
            for l in (batch - c * w)..w {
                bits |= 1 << l;
            }
        }
        if bits == 0 {
            continue;
        }
        let q: LaneState<L> = std::array::from_fn(|i| L::from_fn(|l| q0[b_of(l)][i]));
        let x = M::native_from_q(&axes, &q);
        let trig = Trig::of([x[3], x[4], x[5]]);
        let measure = check.measure(&trig);
        for i in 0..12 {
            chunk.x[i] = blend(bits, x[i], chunk.x[i]);
        }
        for i in 0..3 {
            chunk.trig.c[i] = blend(bits, trig.c[i], chunk.trig.c[i]);
            chunk.trig.s[i] = blend(bits, trig.s[i], chunk.trig.s[i]);
        }
        chunk.measure = blend(bits, measure, chunk.measure);
        chunk.eta2 = blend(bits, x[4], chunk.eta2);
        for l in (0..w).filter(|&l| bits & (1 << l) != 0 && c * w + l < batch) {
            let b = c * w + l;
            chunk.step[l] = 0;
            match check1.check_state(&q0[b], b, 0, (0.0, 0.0)) {
                Ok(_) => {
                    chunk.status[l] = Status::Ok;
                    chunk.alive |= 1 << l;
                }
                Err(e) => {
                    chunk.status[l] = Status::of(&e);
                    chunk.alive &= !(1 << l);
                }
            }
        }
    }
}

/// `steps` steps of the chunks `chunks` (the batch's chunks `first ..`), as a rollout's task
/// advances them (`task::task`) under held per-trajectory speeds.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn step_lanes<M: LaneModel, L: Shuffle, const ZYX: bool, const SOLO: bool>(
    s: &Settings,
    shared: &VehicleLanes<L>,
    chunks: &mut [Chunk<L>],
    first: usize,
    u: &[f64],
    n: usize,
    batch: usize,
    steps: usize,
) {
    let w = L::W;
    let axes = axes_of::<ZYX>(&s.options);
    let check = SampleCheck::<L>::new(s.options.sequence, s.dt, s.tol);
    let (tab, h, opts) = (s.tableau, s.dt, &s.options);
    for (i, chunk) in chunks.iter_mut().enumerate() {
        if chunk.alive == 0 {
            continue;
        }
        let c = first + i;
        let vehicle = chunk.vehicle.as_ref().unwrap_or(shared);
        // The held speeds in lanes, mixed once: every stage of every step has this drive.
        let drive = mix(
            &vehicle.rotors,
            #[inline(always)]
            |r| L::from_fn(|l| u[(c * w + l).min(batch - 1) * n + r]),
            #[inline(always)]
            |_| L::splat(0.0),
            opts.rotor_acceleration,
        );
        let (mut x, mut trig) = (chunk.x, chunk.trig);
        let (mut measure, mut eta2) = (chunk.measure, chunk.eta2);
        let mut alive = chunk.alive;
        let mut taken = steps;
        for k in 0..steps {
            let t0 = trig;
            x = tab.step_lanes(
                h,
                &x,
                #[inline(always)]
                |i, xi| {
                    let trig = if i == 0 {
                        t0
                    } else {
                        Trig::of_lanes::<SOLO>([xi[3], xi[4], xi[5]])
                    };
                    M::derivative::<L, false>(vehicle, opts, &axes, xi, &trig, &drive, None)
                },
            );
            trig = Trig::of_lanes::<SOLO>([x[3], x[4], x[5]]);
            let m = check.measure(&trig);
            let verdict = check.check(&x, m, (measure, eta2), 1);
            let stopped = alive & verdict.failing;
            if stopped != 0 {
                for l in (0..w).filter(|&l| stopped & (1 << l) != 0) {
                    let step = chunk.step[l] + k + 1;
                    chunk.step[l] = step;
                    chunk.status[l] = if verdict.non_finite & (1 << l) != 0 {
                        Status::NonFinite { step }
                    } else {
                        Status::Singular { step }
                    };
                }
                alive &= !stopped;
                if alive == 0 {
                    taken = k + 1;
                    break;
                }
            }
            measure = m;
            eta2 = x[4];
        }
        for l in (0..w).filter(|&l| alive & (1 << l) != 0) {
            chunk.step[l] += taken;
        }
        (chunk.x, chunk.trig, chunk.measure, chunk.eta2) = (x, trig, measure, eta2);
        chunk.alive = alive;
    }
}

/// Canonical `q` of the chunks into `out` (`(batch, 12)`): `q0` itself before the first step,
/// NaN for stopped trajectories.
#[inline(always)]
fn read_q_lanes<M: LaneModel, L: Shuffle>(
    s: &Settings,
    lanes: &Lanes<L>,
    q0: &[State],
    out: &mut [f64],
) {
    let w = L::W;
    let batch = q0.len();
    let axes = axes_of::<false>(&s.options);
    for (c, chunk) in lanes.chunks.iter().enumerate() {
        let q = M::q_from_native(&axes, &chunk.x, &chunk.trig);
        let mut cols = [[0.0; 8]; 12];
        for i in 0..12 {
            q[i].store(&mut cols[i]);
        }
        for l in 0..w.min(batch - c * w) {
            let b = c * w + l;
            let row = &mut out[b * 12..b * 12 + 12];
            if chunk.alive & (1 << l) == 0 {
                row.fill(f64::NAN);
            } else if chunk.step[l] == 0 {
                row.copy_from_slice(q0[b].as_slice());
            } else {
                for i in 0..12 {
                    row[i] = cols[i][l];
                }
            }
        }
    }
}

// The functions compiled per instruction set: every lane operation runs inside one.

#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
#[allow(clippy::too_many_arguments)]
fn step_x8<M: LaneModel, const ZYX: bool>(
    s: &Settings,
    shared: &VehicleLanes<F64x8>,
    chunks: &mut [Chunk<F64x8>],
    first: usize,
    u: &[f64],
    n: usize,
    batch: usize,
    steps: usize,
) {
    step_lanes::<M, F64x8, ZYX, false>(s, shared, chunks, first, u, n, batch, steps)
}

#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
#[allow(clippy::too_many_arguments)]
fn step_x4<M: LaneModel, const ZYX: bool>(
    s: &Settings,
    shared: &VehicleLanes<F64x4>,
    chunks: &mut [Chunk<F64x4>],
    first: usize,
    u: &[f64],
    n: usize,
    batch: usize,
    steps: usize,
) {
    step_lanes::<M, F64x4, ZYX, false>(s, shared, chunks, first, u, n, batch, steps)
}

#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
#[allow(clippy::too_many_arguments)]
fn step_x4_solo<M: LaneModel, const ZYX: bool>(
    s: &Settings,
    shared: &VehicleLanes<F64x4>,
    chunks: &mut [Chunk<F64x4>],
    first: usize,
    u: &[f64],
    n: usize,
    batch: usize,
    steps: usize,
) {
    step_lanes::<M, F64x4, ZYX, true>(s, shared, chunks, first, u, n, batch, steps)
}

#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
fn reset_x8<M: LaneModel>(
    s: &Settings,
    lanes: &mut Lanes<F64x8>,
    mask: &[bool],
    q0: &[State],
    batch: usize,
) {
    reset_lanes::<M, F64x8>(s, lanes, mask, q0, batch)
}

#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
fn reset_x4<M: LaneModel>(
    s: &Settings,
    lanes: &mut Lanes<F64x4>,
    mask: &[bool],
    q0: &[State],
    batch: usize,
) {
    reset_lanes::<M, F64x4>(s, lanes, mask, q0, batch)
}

#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
fn read_q_x8<M: LaneModel>(s: &Settings, lanes: &Lanes<F64x8>, q0: &[State], out: &mut [f64]) {
    read_q_lanes::<M, F64x8>(s, lanes, q0, out)
}

#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
fn read_q_x4<M: LaneModel>(s: &Settings, lanes: &Lanes<F64x4>, q0: &[State], out: &mut [f64]) {
    read_q_lanes::<M, F64x4>(s, lanes, q0, out)
}
