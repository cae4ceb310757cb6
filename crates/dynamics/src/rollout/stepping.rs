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
//! With the effects of docs/design.md section 7 (first-order motors, drag, a constant wind per
//! trajectory) a chunk's state is `[x, u]` as in a rollout's task: the motor speeds are states,
//! integrated with `x` by the same tableau, through the same `effect_drive_of` and per-lane
//! model derivative (`task.rs`, `lane_effects.rs`), so the motor speeds too are bit-identical
//! to a rollout's (`return_rotor_speeds`). A rollout's wind may vary in time; the stepper's is
//! constant per trajectory (the wind of a step is that of the call: enough for stepping).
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
use super::inputs::RotorDrive;
use super::kinematics::{SequenceAxes, Vec3};
use super::lane_effects::EffectLanes;
use super::lane_models::{
    EulerLagrangeLanes, LaneModel, LaneState, NewtonEulerLanes, RevisedEulerLagrangeLanes,
    VehicleLanes,
};
use super::task::{effect_drive_of, finite_rows, head, stage_derivative};
use super::Kernel;
use crate::lanes::{F64x4, F64x8, Lane, Shuffle};
use crate::models::{ModelKind, ModelOptions, State};
use crate::scheme::Tableau;
use crate::sequence::{EulerSequence, Trig};
use crate::stepper::Status;
use crate::vehicle::{mix, RigidBody, Vehicle, MAX_MOTOR_ROTORS};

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

/// The state of a chunk with the effects and up to 4 motors (the common quadrotor), as a
/// rollout's task holds it; [`MOTOR_STATE`] for more. (The tableau works component by
/// component: the padding changes no bit of the others.)
const SMALL_MOTOR_STATE: usize = 16;
/// See [`SMALL_MOTOR_STATE`].
const MOTOR_STATE: usize = 12 + MAX_MOTOR_ROTORS;

/// The effects of docs/design.md section 7 a lane stepper carries.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Effects<'a> {
    /// Motors, drag or wind anywhere in the batch: the kernels with the effects (as a
    /// rollout's `Job::effects`), else the paper's models alone.
    pub on: bool,
    /// First-order motors (every trajectory's, or none): the motor speeds are states.
    pub motor: bool,
    /// The constant wind of each trajectory (world frame, m/s), or empty for calm.
    pub winds: &'a [[f64; 3]],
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
    /// Their motor and drag parameters (`None`: the shared vehicle's).
    effects: Option<EffectLanes<L>>,
    /// With first-order motors: the motor speeds, rad/s (the first `n_rotors`).
    u: [L; MAX_MOTOR_ROTORS],
    /// The constant wind, world frame, m/s (zero: calm).
    wind: Vec3<L>,
}

#[derive(Clone, Debug)]
struct Lanes<L: Lane> {
    chunks: Vec<Chunk<L>>,
    shared: Box<VehicleLanes<L>>,
    shared_effects: Box<EffectLanes<L>>,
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
    /// The kernels with the effects ([`Effects::on`]).
    fx: bool,
    /// First-order motors: the chunks' `u` are states.
    motor: bool,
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
    /// (finite), flying `vehicle(b)` with `effects`; `fleet`: whether the vehicles differ per
    /// trajectory. With motors, set their speeds ([`LaneStepper::set_rotor_speeds`]) before
    /// the first step.
    pub(crate) fn new<'a>(
        settings: Settings,
        kernel: Kernel,
        q0: &[State],
        vehicle: &dyn Fn(usize) -> (&'a RigidBody, &'a Vehicle),
        fleet: bool,
        effects: &Effects<'_>,
    ) -> Self {
        let batch = q0.len();
        let n_rotors = vehicle(0).1.n_rotors();
        fn lanes<'a, L: Lane>(
            batch: usize,
            vehicle: &dyn Fn(usize) -> (&'a RigidBody, &'a Vehicle),
            fleet: bool,
            winds: &[[f64; 3]],
        ) -> Lanes<L> {
            let b_of = |c: usize, l: usize| (c * L::W + l).min(batch - 1);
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
                vehicle: fleet.then(|| VehicleLanes::new(|l| vehicle(b_of(c, l)))),
                effects: fleet.then(|| EffectLanes::new(|l| vehicle(b_of(c, l)).1)),
                u: [L::splat(0.0); MAX_MOTOR_ROTORS],
                wind: std::array::from_fn(|j| {
                    L::from_fn(|l| winds.get(b_of(c, l)).map_or(0.0, |w| w[j]))
                }),
            };
            Lanes {
                chunks: (0..batch.div_ceil(L::W)).map(chunk).collect(),
                shared: Box::new(VehicleLanes::new(|_| vehicle(0))),
                shared_effects: Box::new(EffectLanes::new(|_| vehicle(0).1)),
            }
        }
        let winds = effects.winds;
        let isa = match kernel {
            Kernel::Avx512 => Isa::X8(lanes(batch, vehicle, fleet, winds)),
            _ => Isa::X4(lanes(batch, vehicle, fleet, winds), batch == 1),
        };
        let mut s = Self {
            settings,
            batch,
            n_rotors,
            fx: effects.on,
            motor: effects.motor,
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

    /// Replaces the vehicles of the trajectories `b` with `mask[b]` by `vehicle(b)` (`fx`:
    /// whether the batch now has motors, drag or wind; the motors, first-order or not, stay).
    pub(crate) fn set_vehicles<'a>(
        &mut self,
        mask: &[bool],
        vehicle: &dyn Fn(usize) -> (&'a RigidBody, &'a Vehicle),
        fx: bool,
    ) {
        self.fx = fx;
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
                    let b_of = |l: usize| (c * w + l).min(batch - 1);
                    chunk.vehicle = Some(VehicleLanes::new(|l| vehicle(b_of(l))));
                    chunk.effects = Some(EffectLanes::new(|l| vehicle(b_of(l)).1));
                }
            }
        }
        match &mut self.isa {
            Isa::X8(lanes) => set(lanes, self.batch, mask, vehicle),
            Isa::X4(lanes, _) => set(lanes, self.batch, mask, vehicle),
        }
    }

    /// Sets the motor speeds of the trajectories `b` with `mask[b]` to `rows[b n .. b n + n]`
    /// (rad/s, checked by the caller; the other rows are ignored).
    pub(crate) fn set_rotor_speeds(&mut self, mask: &[bool], rows: &[f64]) {
        fn set<L: Lane>(lanes: &mut Lanes<L>, batch: usize, n: usize, mask: &[bool], rows: &[f64]) {
            let w = L::W;
            for (c, chunk) in lanes.chunks.iter_mut().enumerate() {
                let b_of = |l: usize| (c * w + l).min(batch - 1);
                let bits = (0..w).fold(0u32, |a, l| a | (u32::from(mask[b_of(l)]) << l));
                if bits == 0 {
                    continue;
                }
                for r in 0..n {
                    let new = L::from_fn(|l| rows[b_of(l) * n + r]);
                    chunk.u[r] = blend(bits, new, chunk.u[r]);
                }
            }
        }
        let (batch, n) = (self.batch, self.n_rotors);
        match &mut self.isa {
            Isa::X8(lanes) => set(lanes, batch, n, mask, rows),
            Isa::X4(lanes, _) => set(lanes, batch, n, mask, rows),
        }
    }

    /// The motor speeds of every trajectory into `out` (`(batch, n_rotors)`; NaN rows for
    /// stopped trajectories).
    pub(crate) fn read_rotor_speeds(&self, out: &mut [f64]) {
        fn read<L: Lane>(lanes: &Lanes<L>, batch: usize, n: usize, out: &mut [f64]) {
            let w = L::W;
            for (c, chunk) in lanes.chunks.iter().enumerate() {
                for r in 0..n {
                    let u = chunk.u[r].to_array();
                    for l in 0..w.min(batch - c * w) {
                        let alive = chunk.alive & (1 << l) != 0;
                        out[(c * w + l) * n + r] = if alive { u[l] } else { f64::NAN };
                    }
                }
            }
        }
        match &self.isa {
            Isa::X8(lanes) => read(lanes, self.batch, self.n_rotors, out),
            Isa::X4(lanes, _) => read(lanes, self.batch, self.n_rotors, out),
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
        let motor_rows = if self.motor { n } else { 0 };
        let call = Call {
            u,
            n,
            batch,
            steps,
            motor_rows,
        };
        // The state of a chunk (as `dispatch.rs` picks a rollout's): `x` alone without the
        // effects, `[x, u]` with them.
        let (fx, small) = (self.fx, motor_rows <= SMALL_MOTOR_STATE - 12);
        macro_rules! run {
            ($lanes:expr, $f:ident, $solo:literal) => {{
                let (shared, shared_fx) = (&*$lanes.shared, &*$lanes.shared_effects);
                let go = |first: usize, chunks: &mut [Chunk<_>]| {
                    let v = (shared, shared_fx);
                    // SAFETY: `lane_kernel` chose the instruction set this CPU has.
                    with_model!(s.model, |M| unsafe {
                        match (zyx, fx, small) {
                            (true, false, _) => {
                                $f::<M, true, $solo, 12, false>(s, v, chunks, first, &call)
                            }
                            (false, false, _) => {
                                $f::<M, false, $solo, 12, false>(s, v, chunks, first, &call)
                            }
                            (true, true, true) => $f::<M, true, $solo, SMALL_MOTOR_STATE, true>(
                                s, v, chunks, first, &call,
                            ),
                            (false, true, true) => $f::<M, false, $solo, SMALL_MOTOR_STATE, true>(
                                s, v, chunks, first, &call,
                            ),
                            (true, true, false) => {
                                $f::<M, true, $solo, MOTOR_STATE, true>(s, v, chunks, first, &call)
                            }
                            (false, true, false) => {
                                $f::<M, false, $solo, MOTOR_STATE, true>(s, v, chunks, first, &call)
                            }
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
            Isa::X8(lanes) => run!(lanes, step_x8, false),
            Isa::X4(lanes, true) => run!(lanes, step_x4, true),
            Isa::X4(lanes, false) => run!(lanes, step_x4, false),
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
    let axes = SequenceAxes::new(s.options.sequence);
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

/// What one call steps: trajectory `b` under the speeds `u[b n .. b n + n]` held over `steps`
/// steps, of a batch of `batch`; `motor_rows`: the motor speeds in the state (`n` with
/// first-order motors, else 0).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Call<'a> {
    u: &'a [f64],
    n: usize,
    batch: usize,
    steps: usize,
    motor_rows: usize,
}

/// `steps` steps of the chunks `chunks` (the batch's chunks `first ..`), as a rollout's task
/// advances them (`task::task`) under held per-trajectory speeds: the state `[x, u]` of `D`
/// components, `FX` the kernel with the effects (docs/design.md section 7, as the task's
/// `FX`), `shared` the shared vehicle and its effect parameters.
#[inline(always)]
fn step_lanes<
    M: LaneModel,
    L: Shuffle,
    const ZYX: bool,
    const SOLO: bool,
    const D: usize,
    const FX: bool,
>(
    s: &Settings,
    shared: (&VehicleLanes<L>, &EffectLanes<L>),
    chunks: &mut [Chunk<L>],
    first: usize,
    call: &Call<'_>,
) {
    let w = L::W;
    let Call {
        u,
        n,
        batch,
        steps,
        motor_rows,
    } = *call;
    assert!(D >= 12 + motor_rows && (FX || D == 12));
    let axes = SequenceAxes::of::<ZYX>(s.options.sequence);
    let check = SampleCheck::<L>::new(s.options.sequence, s.dt, s.tol);
    let (tab, h, opts) = (s.tableau, s.dt, &s.options);
    let with_rate = opts.rotor_acceleration;
    for (i, chunk) in chunks.iter_mut().enumerate() {
        if chunk.alive == 0 {
            continue;
        }
        let c = first + i;
        let vehicle = chunk.vehicle.as_ref().unwrap_or(shared.0);
        let effect = chunk.effects.as_ref().unwrap_or(shared.1);
        // The held commands in lanes.
        let mut command = [L::splat(0.0); MAX_MOTOR_ROTORS];
        for r in 0..n {
            command[r] = L::from_fn(|l| u[(c * w + l).min(batch - 1) * n + r]);
        }
        // Mixed once: every stage of every step has this drive (without motors; with them
        // each stage mixes the motor speeds of its state, as a rollout's task).
        let commanded = if motor_rows > 0 {
            RotorDrive::zero()
        } else {
            RotorDrive::of(&mix(
                &vehicle.rotors,
                #[inline(always)]
                |r| command[r],
                #[inline(always)]
                |_| L::splat(0.0),
                with_rate,
            ))
        };
        let mut z = [L::splat(0.0); D];
        z[..12].copy_from_slice(&chunk.x);
        z[12..12 + motor_rows].copy_from_slice(&chunk.u[..motor_rows]);
        let mut trig = chunk.trig;
        let (mut measure, mut eta2) = (chunk.measure, chunk.eta2);
        let mut alive = chunk.alive;
        let mut taken = steps;
        let wind = chunk.wind;
        for k in 0..steps {
            let t0 = trig;
            z = tab.step_lanes(
                h,
                &z,
                #[inline(always)]
                |i, zi| {
                    stage_derivative::<M, L, SOLO, D, FX>(
                        vehicle,
                        opts,
                        &axes,
                        (i, zi),
                        &t0,
                        Some(effect),
                        &commanded,
                        #[inline(always)]
                        |fx, zd| {
                            effect_drive_of(
                                fx,
                                vehicle,
                                #[inline(always)]
                                |r| command[r],
                                &commanded,
                                zi,
                                zd,
                                (12, motor_rows),
                                with_rate,
                                wind,
                            )
                        },
                    )
                },
            );
            let x = head(&z);
            trig = Trig::of_lanes::<SOLO>([x[3], x[4], x[5]]);
            let m = check.measure(&trig);
            let verdict = check.check(&x, m, (measure, eta2), 1);
            let mut stopped = alive & verdict.failing;
            // As a rollout: a non-finite motor speed stops the trajectory too.
            let motor_failing = if motor_rows > 0 {
                alive & !verdict.failing & !finite_rows(&z, 12, motor_rows)
            } else {
                0
            };
            stopped |= motor_failing;
            if stopped != 0 {
                for l in (0..w).filter(|&l| stopped & (1 << l) != 0) {
                    let step = chunk.step[l] + k + 1;
                    chunk.step[l] = step;
                    let non_finite = (verdict.non_finite | motor_failing) & (1 << l) != 0;
                    chunk.status[l] = if non_finite {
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
        chunk.x = head(&z);
        chunk.u[..motor_rows].copy_from_slice(&z[12..12 + motor_rows]);
        (chunk.trig, chunk.measure, chunk.eta2) = (trig, measure, eta2);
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
    let axes = SequenceAxes::new(s.options.sequence);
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

// One step loop (`step_lanes`) per instruction set: `SOLO` (a single trajectory in every lane)
// is a parameter of the 4-lane one; the 8-lane one never has it.

#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
fn step_x8<M: LaneModel, const ZYX: bool, const SOLO: bool, const D: usize, const FX: bool>(
    s: &Settings,
    shared: (&VehicleLanes<F64x8>, &EffectLanes<F64x8>),
    chunks: &mut [Chunk<F64x8>],
    first: usize,
    call: &Call<'_>,
) {
    step_lanes::<M, F64x8, ZYX, false, D, FX>(s, shared, chunks, first, call)
}

#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
fn step_x4<M: LaneModel, const ZYX: bool, const SOLO: bool, const D: usize, const FX: bool>(
    s: &Settings,
    shared: (&VehicleLanes<F64x4>, &EffectLanes<F64x4>),
    chunks: &mut [Chunk<F64x4>],
    first: usize,
    call: &Call<'_>,
) {
    step_lanes::<M, F64x4, ZYX, SOLO, D, FX>(s, shared, chunks, first, call)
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
