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
//! `ne-quat` has its own chunks (`Isa::Q4`, `Q8`: a native state of 13, `[p, quat, v, omega]`)
//! and step loop (`step_quat_lanes`), made of `lane_quat.rs`'s derivative and renormalization
//! as a rollout's `lane_quat::task`, so its native states are bit-identical to a fast `ne-quat`
//! rollout's; it forms no canonical `q` while stepping: a read converts (the reference's
//! conversion, lane by lane, the angles continued from each trajectory's last read; see
//! `stepper.rs`). `LaneStepper::step` with an output writes `q` in the same parallel pass as
//! the step (each chunk's rows right after it steps), instead of a second, single-threaded one.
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
use super::kinematics::{mat_vec, unit, Kinematics, SequenceAxes, Vec3};
use super::lane_effects::EffectLanes;
use super::lane_models::{
    EulerLagrangeLanes, LaneModel, LaneState, NewtonEulerLanes, RevisedEulerLagrangeLanes,
    VehicleLanes,
};
use super::lane_quat::{self, NATIVE};
use super::task::{effect_drive_of, finite_rows, head, stage_derivative};
use super::Kernel;
use crate::lanes::{F64x4, F64x8, Lane, Shuffle};
use crate::models::{ModelKind, ModelOptions, NewtonEulerQuat, QuatState, State};
use crate::scheme::Tableau;
use crate::sequence::{EulerSequence, Trig};
use crate::stepper::Status;
use crate::vehicle::{mix, RigidBody, Vehicle, MAX_MOTOR_ROTORS};
use nalgebra::Vector3;

/// Chunks per parallel work item (a call of steps is short: fewer, larger items).
const CHUNKS_PER_ITEM: usize = 16;
/// Batches at least this large step in parallel on rayon's pool. A caller steps with work of
/// its own between calls (a policy, an env's bookkeeping), and by then the pool's threads are
/// asleep: waking them cost 40-90 us a call on this project's 2-core VM (B = 1024 ne-quat
/// `ode3`: 20 us a step back to back on both cores, 90-110 us after 200 us of caller work;
/// README, "Step by step"), more than splitting a step below a few thousand rows saves.
const PARALLEL_BATCH: usize = 4096;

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

/// `W` trajectories in lanes, of a native state of `N` components (12 for the Euler-angle
/// models, 13 for `ne-quat`).
#[derive(Clone, Debug)]
struct Chunk<L: Lane, const N: usize = 12> {
    /// Native states.
    x: [L; N],
    /// Their sines and cosines (stage 1 of the next step, and `q`; unused by `ne-quat`).
    trig: Trig<L>,
    /// Singularity measure and middle angle of the last sample (the next check's previous;
    /// unused by `ne-quat`).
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
struct Lanes<L: Lane, const N: usize = 12> {
    chunks: Vec<Chunk<L, N>>,
    shared: Box<VehicleLanes<L>>,
    shared_effects: Box<EffectLanes<L>>,
}

#[derive(Clone, Debug)]
enum Isa {
    /// 4 lanes; `solo`: a single trajectory in every lane.
    X4(Lanes<F64x4>, bool),
    X8(Lanes<F64x8>),
    /// `ne-quat` (`lane_quat.rs`) on 4 and 8 lanes.
    Q4(Lanes<F64x4, NATIVE>),
    Q8(Lanes<F64x8, NATIVE>),
}

/// Calls `$f!(lanes)` with the lanes of any instruction set and model (code generic over them).
macro_rules! each_isa {
    ($isa:expr, |$lanes:ident| $body:expr) => {
        match $isa {
            Isa::X4($lanes, _) => $body,
            Isa::X8($lanes) => $body,
            Isa::Q4($lanes) => $body,
            Isa::Q8($lanes) => $body,
        }
    };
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
    /// `ne-quat`: each trajectory's angles at its last conversion to canonical `q` (a read of
    /// `q`, or `q0` at its reset), from which the next read continues them (module docs of
    /// `stepper.rs`); empty for the Euler-angle models.
    hints: Vec<Vector3<f64>>,
    /// `ne-quat`'s conversions (they need the sequence only).
    quat: NewtonEulerQuat,
}

/// Which kernel a lane stepper of `batch` trajectories would run with `kernel` (resolved), if
/// any (every model has lanes; `ne-quat`'s as its rollouts pick them, `dispatch.rs`): the
/// stepper takes the reference path otherwise.
pub(crate) fn lane_kernel(kernel: Kernel, batch: usize) -> Option<Kernel> {
    if batch == 0 {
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
            ModelKind::NewtonEulerQuat => unreachable!("'ne-quat' has its own lanes (Isa::Q4, Q8)"),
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
        fn lanes<'a, L: Lane, const N: usize>(
            batch: usize,
            vehicle: &dyn Fn(usize) -> (&'a RigidBody, &'a Vehicle),
            fleet: bool,
            winds: &[[f64; 3]],
        ) -> Lanes<L, N> {
            let b_of = |c: usize, l: usize| (c * L::W + l).min(batch - 1);
            let chunk = |c: usize| Chunk {
                x: [L::splat(0.0); N],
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
        let quat = settings.model == ModelKind::NewtonEulerQuat;
        let isa = match (kernel, quat) {
            (Kernel::Avx512, false) => Isa::X8(lanes(batch, vehicle, fleet, winds)),
            (_, false) => Isa::X4(lanes(batch, vehicle, fleet, winds), batch == 1),
            (Kernel::Avx512, true) => Isa::Q8(lanes(batch, vehicle, fleet, winds)),
            (_, true) => Isa::Q4(lanes(batch, vehicle, fleet, winds)),
        };
        let mut s = Self {
            settings,
            batch,
            n_rotors,
            fx: effects.on,
            motor: effects.motor,
            isa,
            q0: q0.to_vec(),
            hints: if quat {
                vec![Vector3::zeros(); batch]
            } else {
                Vec::new()
            },
            quat: NewtonEulerQuat::new(*vehicle(0).0, settings.options),
        };
        s.reset(&vec![true; batch], &|b| q0[b]);
        s
    }

    pub(crate) fn batch(&self) -> usize {
        self.batch
    }

    /// Restarts the trajectories `b` with `mask[b]` from `q0_of(b)` (checked finite by the
    /// caller; called for those only), as a rollout starts them.
    pub(crate) fn reset(&mut self, mask: &[bool], q0_of: &dyn Fn(usize) -> State) {
        let (s, batch) = (&self.settings, self.batch);
        // Only the masked rows are read (and converted below, chunk by chunk).
        for b in (0..batch).filter(|&b| mask[b]) {
            self.q0[b] = q0_of(b);
            if let Some(h) = self.hints.get_mut(b) {
                *h = self.q0[b].fixed_rows::<3>(3).into_owned();
            }
        }
        let q0 = &self.q0[..];
        match &mut self.isa {
            // `ne-quat`: the reference's conversion, trajectory by trajectory, of the masked
            // rows only (as a rollout's `lane_quat::task` starts its lanes).
            Isa::Q4(lanes) => reset_quat(&self.quat, lanes, mask, q0, batch),
            Isa::Q8(lanes) => reset_quat(&self.quat, lanes, mask, q0, batch),
            isa => with_model!(s.model, |M| match isa {
                // SAFETY: `lane_kernel` chose the instruction set this CPU has.
                Isa::X8(lanes) => unsafe { reset_x8::<M>(s, lanes, mask, q0, batch) },
                Isa::X4(lanes, _) => unsafe { reset_x4::<M>(s, lanes, mask, q0, batch) },
                Isa::Q4(_) | Isa::Q8(_) => unreachable!("matched above"),
            }),
        }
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
        fn set<'a, L: Lane, const N: usize>(
            lanes: &mut Lanes<L, N>,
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
        let batch = self.batch;
        each_isa!(&mut self.isa, |lanes| set(lanes, batch, mask, vehicle))
    }

    /// Sets the motor speeds of the trajectories `b` with `mask[b]` to `rows[b n .. b n + n]`
    /// (rad/s, checked by the caller; the other rows are ignored).
    pub(crate) fn set_rotor_speeds(&mut self, mask: &[bool], rows: &[f64]) {
        fn set<L: Lane, const N: usize>(
            lanes: &mut Lanes<L, N>,
            batch: usize,
            n: usize,
            mask: &[bool],
            rows: &[f64],
        ) {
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
        each_isa!(&mut self.isa, |lanes| set(lanes, batch, n, mask, rows))
    }

    /// The motor speeds of every trajectory into `out` (`(batch, n_rotors)`; NaN rows for
    /// stopped trajectories).
    pub(crate) fn read_rotor_speeds(&self, out: &mut [f64]) {
        fn read<L: Lane, const N: usize>(
            lanes: &Lanes<L, N>,
            batch: usize,
            n: usize,
            out: &mut [f64],
        ) {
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
        let (batch, n) = (self.batch, self.n_rotors);
        each_isa!(&self.isa, |lanes| read(lanes, batch, n, out))
    }

    /// Advances every running trajectory `steps` steps, trajectory `b` under the speeds
    /// `u[b n .. b n + n]` held (checked by the caller); with `q_out` (`(batch, 12)`) also
    /// writes the new canonical `q` there as [`LaneStepper::read_q`] would, in the same pass
    /// over the chunks (each chunk's `q` formed while its state is at hand, on every thread).
    pub(crate) fn step(&mut self, u: &[f64], steps: usize, q_out: Option<&mut [f64]>) {
        if steps == 0 {
            if let Some(out) = q_out {
                self.read_q(out);
            }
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
            rows: None,
            q0: &[],
        };
        // The state of a chunk (as `dispatch.rs` picks a rollout's): `x` alone without the
        // effects, `[x, u]` with them.
        let (fx, small) = (self.fx, motor_rows <= SMALL_MOTOR_STATE - 12);
        let (q0, quat, hints) = (&self.q0[..], &self.quat, &mut self.hints);
        // Rows of `q_out` per work item (`CHUNKS_PER_ITEM` chunks of `W` trajectories).
        let rows_per_item = |w: usize| CHUNKS_PER_ITEM * w * 12;
        macro_rules! run {
            ($lanes:expr, $f:ident, $solo:literal) => {{
                let (shared, shared_fx) = (&*$lanes.shared, &*$lanes.shared_effects);
                let go = |first: usize, chunks: &mut [Chunk<_>], rows: Option<&mut [f64]>| {
                    let v = (shared, shared_fx);
                    let call = Call { rows, q0, ..call };
                    // SAFETY: `lane_kernel` chose the instruction set this CPU has.
                    with_model!(s.model, |M| unsafe {
                        match (zyx, fx, small) {
                            (true, false, _) => {
                                $f::<M, true, $solo, 12, false>(s, v, chunks, first, call)
                            }
                            (false, false, _) => {
                                $f::<M, false, $solo, 12, false>(s, v, chunks, first, call)
                            }
                            (true, true, true) => $f::<M, true, $solo, SMALL_MOTOR_STATE, true>(
                                s, v, chunks, first, call,
                            ),
                            (false, true, true) => $f::<M, false, $solo, SMALL_MOTOR_STATE, true>(
                                s, v, chunks, first, call,
                            ),
                            (true, true, false) => {
                                $f::<M, true, $solo, MOTOR_STATE, true>(s, v, chunks, first, call)
                            }
                            (false, true, false) => {
                                $f::<M, false, $solo, MOTOR_STATE, true>(s, v, chunks, first, call)
                            }
                        }
                    })
                };
                let w = lane_width(&$lanes);
                match (parallel, q_out) {
                    (true, None) => $lanes
                        .chunks
                        .par_chunks_mut(CHUNKS_PER_ITEM)
                        .enumerate()
                        .for_each(|(i, cs)| go(i * CHUNKS_PER_ITEM, cs, None)),
                    (true, Some(out)) => $lanes
                        .chunks
                        .par_chunks_mut(CHUNKS_PER_ITEM)
                        .zip(out.par_chunks_mut(rows_per_item(w)))
                        .enumerate()
                        .for_each(|(i, (cs, rows))| go(i * CHUNKS_PER_ITEM, cs, Some(rows))),
                    (false, out) => go(0, &mut $lanes.chunks, out),
                }
            }};
        }
        // `ne-quat`: its own step loop (`step_quat_lanes`), a state of 13, 17 or 13 + 16.
        macro_rules! run_quat {
            ($lanes:expr, $f:ident) => {{
                let (shared, shared_fx) = (&*$lanes.shared, &*$lanes.shared_effects);
                let go = |first: usize,
                          chunks: &mut [Chunk<_, NATIVE>],
                          rows: Option<&mut [f64]>,
                          hints: &mut [Vector3<f64>]| {
                    let v = (shared, shared_fx);
                    let qo = QuatOut { model: quat, hints };
                    let call = Call { rows, q0, ..call };
                    // SAFETY: `lane_kernel` chose the instruction set this CPU has.
                    unsafe {
                        match (fx, motor_rows <= 4) {
                            (false, _) => $f::<NATIVE, false>(s, v, chunks, first, call, qo),
                            (true, true) => {
                                $f::<{ NATIVE + 4 }, true>(s, v, chunks, first, call, qo)
                            }
                            (true, false) => $f::<{ NATIVE + MAX_MOTOR_ROTORS }, true>(
                                s, v, chunks, first, call, qo,
                            ),
                        }
                    }
                };
                let w = lane_width(&$lanes);
                match (parallel, q_out) {
                    (true, None) => $lanes
                        .chunks
                        .par_chunks_mut(CHUNKS_PER_ITEM)
                        .enumerate()
                        .for_each(|(i, cs)| go(i * CHUNKS_PER_ITEM, cs, None, &mut [])),
                    (true, Some(out)) => $lanes
                        .chunks
                        .par_chunks_mut(CHUNKS_PER_ITEM)
                        .zip(out.par_chunks_mut(rows_per_item(w)))
                        .zip(hints.par_chunks_mut(CHUNKS_PER_ITEM * w))
                        .enumerate()
                        .for_each(|(i, ((cs, rows), h))| {
                            go(i * CHUNKS_PER_ITEM, cs, Some(rows), h)
                        }),
                    (false, out) => {
                        let h = if out.is_some() {
                            &mut hints[..]
                        } else {
                            &mut []
                        };
                        go(0, &mut $lanes.chunks, out, h)
                    }
                }
            }};
        }
        match &mut self.isa {
            Isa::X8(lanes) => run!(lanes, step_x8, false),
            Isa::X4(lanes, true) => run!(lanes, step_x4, true),
            Isa::X4(lanes, false) => run!(lanes, step_x4, false),
            Isa::Q8(lanes) => run_quat!(lanes, step_quat_x8),
            Isa::Q4(lanes) => run_quat!(lanes, step_quat_x4),
        }
    }

    /// Canonical `q` of every trajectory into `out` (`(batch, 12)`; NaN rows for stopped ones).
    /// `ne-quat`: converted here, the angles continued from each trajectory's last conversion
    /// (which this one becomes).
    pub(crate) fn read_q(&mut self, out: &mut [f64]) {
        let s = &self.settings;
        match &self.isa {
            Isa::Q4(lanes) => read_q_quat(&self.quat, lanes, &self.q0, &mut self.hints, out),
            Isa::Q8(lanes) => read_q_quat(&self.quat, lanes, &self.q0, &mut self.hints, out),
            isa => with_model!(s.model, |M| match isa {
                // SAFETY: as in `reset`.
                Isa::X8(lanes) => unsafe { read_q_x8::<M>(s, lanes, &self.q0, out) },
                Isa::X4(lanes, _) => unsafe { read_q_x4::<M>(s, lanes, &self.q0, out) },
                Isa::Q4(_) | Isa::Q8(_) => unreachable!("matched above"),
            }),
        }
    }

    /// The frame rows of every trajectory into `out` (`(batch, 18)`, [`crate::stepper::FRAME`];
    /// NaN rows for stopped ones), from the native states in lanes.
    pub(crate) fn read_frame(&self, out: &mut [f64]) {
        let s = &self.settings;
        match &self.isa {
            // SAFETY: as in `reset`.
            Isa::X8(lanes) => unsafe { read_frame_x8(s, lanes, self.batch, out) },
            Isa::X4(lanes, _) => unsafe { read_frame_x4(s, lanes, self.batch, out) },
            Isa::Q8(lanes) => unsafe { read_frame_quat_x8(lanes, self.batch, out) },
            Isa::Q4(lanes) => unsafe { read_frame_quat_x4(lanes, self.batch, out) },
        }
    }

    /// Steps taken and status of trajectory `b`.
    pub(crate) fn trajectory(&self, b: usize) -> (usize, Status) {
        fn of<L: Lane, const N: usize>(lanes: &Lanes<L, N>, b: usize) -> (usize, Status) {
            let c = &lanes.chunks[b / L::W];
            (c.step[b % L::W], c.status[b % L::W])
        }
        each_isa!(&self.isa, |lanes| of(lanes, b))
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
#[derive(Debug)]
pub(crate) struct Call<'a, 'o> {
    u: &'a [f64],
    n: usize,
    batch: usize,
    steps: usize,
    motor_rows: usize,
    /// The fused read (`LaneStepper::step` with `q_out`): the `q` rows of the work item's
    /// trajectories (from its first chunk's), written after its chunks step.
    rows: Option<&'o mut [f64]>,
    /// Every trajectory's `q0` (a row before the first step).
    q0: &'a [State],
}

/// `ne-quat`'s conversions in a fused read: the model and the work item's trajectories'
/// hints (from its first chunk's; empty without a read).
pub(crate) struct QuatOut<'a, 'o> {
    model: &'a NewtonEulerQuat,
    hints: &'o mut [Vector3<f64>],
}

/// The lanes of a chunk.
fn lane_width<L: Lane, const N: usize>(_: &Lanes<L, N>) -> usize {
    L::W
}

/// The rotor speeds a call holds, in lanes, for the chunk whose lanes are the trajectories
/// `first ..` (`u` row-major `(batch, n)`; lanes past the batch repeat its last row), and their
/// drive mixed once without motors (every stage of every step has it); with motors (`motor`)
/// each stage mixes the motor speeds of its state, as a rollout's task does, and the drive
/// returned is zero.
#[inline(always)]
fn held_commands<L: Lane>(
    vehicle: &VehicleLanes<L>,
    u: &[f64],
    (first, batch, n): (usize, usize, usize),
    motor: bool,
    with_rate: bool,
) -> ([L; MAX_MOTOR_ROTORS], RotorDrive<L>) {
    let mut command = [L::splat(0.0); MAX_MOTOR_ROTORS];
    for r in 0..n {
        command[r] = L::from_fn(|l| u[(first + l).min(batch - 1) * n + r]);
    }
    let commanded = if motor {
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
    (command, commanded)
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
    call: Call<'_, '_>,
) {
    let w = L::W;
    let Call {
        u,
        n,
        batch,
        steps,
        motor_rows,
        mut rows,
        q0,
    } = call;
    assert!(D >= 12 + motor_rows && (FX || D == 12));
    let axes = SequenceAxes::of::<ZYX>(s.options.sequence);
    let check = SampleCheck::<L>::new(s.options.sequence, s.dt, s.tol);
    let (tab, h, opts) = (s.tableau, s.dt, &s.options);
    let with_rate = opts.rotor_acceleration;
    for (i, chunk) in chunks.iter_mut().enumerate() {
        let c = first + i;
        if chunk.alive == 0 {
            if let Some(rows) = rows.as_deref_mut() {
                write_q_rows::<M, L>(&axes, chunk, c, q0, &mut rows[i * w * 12..]);
            }
            continue;
        }
        let vehicle = chunk.vehicle.as_ref().unwrap_or(shared.0);
        let effect = chunk.effects.as_ref().unwrap_or(shared.1);
        let (command, commanded) =
            held_commands(vehicle, u, (c * w, batch, n), motor_rows > 0, with_rate);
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
        if let Some(rows) = rows.as_deref_mut() {
            write_q_rows::<M, L>(&axes, chunk, c, q0, &mut rows[i * w * 12..]);
        }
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
    let axes = SequenceAxes::new(s.options.sequence);
    for (c, chunk) in lanes.chunks.iter().enumerate() {
        write_q_rows::<M, L>(&axes, chunk, c, q0, &mut out[c * w * 12..]);
    }
}

/// Chunk `c`'s canonical `q` into `rows` (from its first trajectory's row on): `q0` itself
/// before the first step, NaN for stopped trajectories.
#[inline(always)]
fn write_q_rows<M: LaneModel, L: Shuffle>(
    axes: &SequenceAxes,
    chunk: &Chunk<L>,
    c: usize,
    q0: &[State],
    rows: &mut [f64],
) {
    let w = L::W;
    let batch = q0.len();
    let q = M::q_from_native(axes, &chunk.x, &chunk.trig);
    let mut cols = [[0.0; 8]; 12];
    for i in 0..12 {
        q[i].store(&mut cols[i]);
    }
    for l in 0..w.min(batch - c * w) {
        let b = c * w + l;
        let row = &mut rows[l * 12..l * 12 + 12];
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

/// The frame rows of the chunks into `out` (`(batch, 18)`, `Stepper::read_frame`): `p`,
/// `v_world`, `R` row-major, `omega_body`; `R = R(eta)` from the chunk's sines and cosines,
/// `v_world = R v_body` (N-E, eq. 10) or `p_dot` (the Euler-Lagrange models' state), `omega`
/// N-E's state or `W(eta) eta_dot` (eq. 9). NaN for stopped trajectories.
#[inline(always)]
fn read_frame_lanes<L: Shuffle>(s: &Settings, lanes: &Lanes<L>, batch: usize, out: &mut [f64]) {
    const F: usize = crate::stepper::FRAME;
    let axes = SequenceAxes::new(s.options.sequence);
    let ne = s.model == ModelKind::NewtonEuler;
    for (c, chunk) in lanes.chunks.iter().enumerate() {
        let x = &chunk.x;
        let k = Kinematics::new(&axes, &chunk.trig);
        let r = [k.r_mul(unit(0)), k.r_mul(unit(1)), k.r_mul(unit(2))];
        let (a, b) = ([x[6], x[7], x[8]], [x[9], x[10], x[11]]);
        let (v, omega) = if ne {
            (k.r_mul(a), b)
        } else {
            (a, k.w_mul(&b))
        };
        let mut f = [L::splat(0.0); F];
        f[..3].copy_from_slice(&x[..3]);
        f[3..6].copy_from_slice(&v);
        for i in 0..3 {
            for j in 0..3 {
                // Row i, column j: component i of column j.
                f[6 + 3 * i + j] = r[j][i];
            }
        }
        f[15..18].copy_from_slice(&omega);
        write_frame_rows(&f, chunk, c, batch, out);
    }
}

/// `ne-quat`'s reset, as a rollout's `lane_quat::task` starts its lanes: the native state of
/// each masked `q0` by the reference's conversion ([`NewtonEulerQuat::native_from_q`]), only
/// for the masked trajectories (the tail lanes repeat the last one).
fn reset_quat<L: Lane>(
    model: &NewtonEulerQuat,
    lanes: &mut Lanes<L, NATIVE>,
    mask: &[bool],
    q0: &[State],
    batch: usize,
) {
    let w = L::W;
    for (c, chunk) in lanes.chunks.iter_mut().enumerate() {
        let b_of = |l: usize| (c * w + l).min(batch - 1);
        let bits = (0..w).fold(0u32, |a, l| a | (u32::from(mask[b_of(l)]) << l));
        if bits == 0 {
            continue;
        }
        let mut cols = [[0.0f64; 8]; NATIVE];
        let mut last = None;
        for l in (0..w).filter(|&l| bits & (1 << l) != 0) {
            let b = b_of(l);
            let x = match last {
                Some((lb, x)) if lb == b => x,
                _ => model.native_from_q(&q0[b]),
            };
            last = Some((b, x));
            for i in 0..NATIVE {
                cols[i][l] = x[i];
            }
        }
        for i in 0..NATIVE {
            chunk.x[i] = blend(bits, L::from_fn(|l| cols[i][l]), chunk.x[i]);
        }
        for l in (0..w).filter(|&l| bits & (1 << l) != 0 && c * w + l < batch) {
            chunk.step[l] = 0;
            chunk.status[l] = Status::Ok;
            chunk.alive |= 1 << l;
        }
    }
}

/// `steps` steps of `ne-quat`'s chunks, as a rollout's `lane_quat::task` advances them under
/// held per-trajectory speeds: the same tableau step, derivative ([`lane_quat::derivative`]),
/// drive (mixed once per call; with the effects `effect_drive_of`, as `step_lanes`), the
/// quaternion renormalized after each step ([`lane_quat::renormalize`]) and only finiteness
/// checked. No canonical `q` is formed here: [`read_q_quat`] converts when `q` is read.
#[inline(always)]
fn step_quat_lanes<L: Shuffle, const D: usize, const FX: bool>(
    s: &Settings,
    shared: (&VehicleLanes<L>, &EffectLanes<L>),
    chunks: &mut [Chunk<L, NATIVE>],
    first: usize,
    call: Call<'_, '_>,
    out: QuatOut<'_, '_>,
) {
    let w = L::W;
    let Call {
        u,
        n,
        batch,
        steps,
        motor_rows,
        mut rows,
        q0,
    } = call;
    let QuatOut { model, hints } = out;
    assert!(D >= NATIVE + motor_rows && (FX || D == NATIVE));
    let (tab, h, opts) = (s.tableau, s.dt, &s.options);
    let with_rate = opts.rotor_acceleration;
    for (i, chunk) in chunks.iter_mut().enumerate() {
        let c = first + i;
        if chunk.alive == 0 {
            if let Some(rows) = rows.as_deref_mut() {
                let (r, h) = (&mut rows[i * w * 12..], &mut hints[i * w..]);
                quat_q_rows(model, chunk, c, q0, h, r);
            }
            continue;
        }
        let vehicle = chunk.vehicle.as_ref().unwrap_or(shared.0);
        let effect = chunk.effects.as_ref().unwrap_or(shared.1);
        let (command, commanded) =
            held_commands(vehicle, u, (c * w, batch, n), motor_rows > 0, with_rate);
        let mut z = [L::splat(0.0); D];
        z[..NATIVE].copy_from_slice(&chunk.x);
        z[NATIVE..NATIVE + motor_rows].copy_from_slice(&chunk.u[..motor_rows]);
        let mut alive = chunk.alive;
        let mut taken = steps;
        let wind = chunk.wind;
        for k in 0..steps {
            z = tab.step_lanes(
                h,
                &z,
                #[inline(always)]
                |_, zi| {
                    let mut zd = [L::splat(0.0); D];
                    let xd = if FX {
                        let drive = effect_drive_of(
                            effect,
                            vehicle,
                            #[inline(always)]
                            |r| command[r],
                            &commanded,
                            zi,
                            &mut zd,
                            (NATIVE, motor_rows),
                            with_rate,
                            wind,
                        );
                        lane_quat::derivative::<L, true>(vehicle, opts, zi, &drive, Some(effect))
                    } else {
                        lane_quat::derivative::<L, false>(
                            vehicle,
                            opts,
                            zi,
                            &commanded.drive(),
                            None,
                        )
                    };
                    zd[..NATIVE].copy_from_slice(&xd);
                    zd
                },
            );
            lane_quat::renormalize(&mut z);
            let stopped = alive & !finite_rows(&z, 0, NATIVE + motor_rows);
            if stopped != 0 {
                for l in (0..w).filter(|&l| stopped & (1 << l) != 0) {
                    let step = chunk.step[l] + k + 1;
                    chunk.step[l] = step;
                    chunk.status[l] = Status::NonFinite { step };
                }
                alive &= !stopped;
                if alive == 0 {
                    taken = k + 1;
                    break;
                }
            }
        }
        for l in (0..w).filter(|&l| alive & (1 << l) != 0) {
            chunk.step[l] += taken;
        }
        chunk.x.copy_from_slice(&z[..NATIVE]);
        chunk.u[..motor_rows].copy_from_slice(&z[NATIVE..NATIVE + motor_rows]);
        chunk.alive = alive;
        if let Some(rows) = rows.as_deref_mut() {
            let (r, h) = (&mut rows[i * w * 12..], &mut hints[i * w..]);
            quat_q_rows(model, chunk, c, q0, h, r);
        }
    }
}

/// `ne-quat`'s canonical `q` into `out` (`(batch, 12)`): `q0` itself before the first step,
/// NaN for stopped trajectories, else the reference's conversion
/// ([`NewtonEulerQuat::q_from_native`]) with the angles continued from `hints` (each
/// trajectory's angles at its last conversion), which become the new ones. In parallel for
/// large batches.
fn read_q_quat<L: Lane>(
    model: &NewtonEulerQuat,
    lanes: &Lanes<L, NATIVE>,
    q0: &[State],
    hints: &mut [Vector3<f64>],
    out: &mut [f64],
) {
    let w = L::W;
    let batch = q0.len();
    let one = |c: usize, chunk: &Chunk<L, NATIVE>, hints: &mut [Vector3<f64>], rows: &mut [f64]| {
        quat_q_rows(model, chunk, c, q0, hints, rows)
    };
    let items = lanes
        .chunks
        .iter()
        .zip(hints.chunks_mut(w))
        .zip(out.chunks_mut(w * 12))
        .enumerate();
    if batch >= PARALLEL_BATCH && !super::sequential() {
        lanes
            .chunks
            .par_iter()
            .zip(hints.par_chunks_mut(w))
            .zip(out.par_chunks_mut(w * 12))
            .enumerate()
            .with_min_len(CHUNKS_PER_ITEM)
            .for_each(|(c, ((chunk, h), rows))| one(c, chunk, h, rows));
    } else {
        items.for_each(|(c, ((chunk, h), rows))| one(c, chunk, h, rows));
    }
}

/// `ne-quat`'s chunk `c`: its canonical `q` into `rows` and the new angles into `hints` (both
/// from its first trajectory's on), as [`read_q_quat`].
#[inline(always)]
fn quat_q_rows<L: Lane>(
    model: &NewtonEulerQuat,
    chunk: &Chunk<L, NATIVE>,
    c: usize,
    q0: &[State],
    hints: &mut [Vector3<f64>],
    rows: &mut [f64],
) {
    let w = L::W;
    let batch = q0.len();
    let cols: [[f64; 8]; NATIVE] = std::array::from_fn(|i| chunk.x[i].to_array());
    for l in 0..w.min(batch - c * w) {
        let b = c * w + l;
        let row = &mut rows[l * 12..l * 12 + 12];
        if chunk.alive & (1 << l) == 0 {
            row.fill(f64::NAN);
        } else if chunk.step[l] == 0 {
            row.copy_from_slice(q0[b].as_slice());
        } else {
            let native = QuatState::from_fn(|i, _| cols[i][l]);
            let q = model.q_from_native(&native, &hints[l]);
            hints[l] = q.fixed_rows::<3>(3).into_owned();
            row.copy_from_slice(q.as_slice());
        }
    }
}

/// A chunk's frame rows `f` (`Stepper::read_frame`) into `out`, NaN for stopped lanes.
#[inline(always)]
fn write_frame_rows<L: Lane, const N: usize>(
    f: &[L; crate::stepper::FRAME],
    chunk: &Chunk<L, N>,
    c: usize,
    batch: usize,
    out: &mut [f64],
) {
    const F: usize = crate::stepper::FRAME;
    let w = L::W;
    let mut cols = [[0.0; 8]; F];
    for i in 0..F {
        f[i].store(&mut cols[i]);
    }
    for l in 0..w.min(batch - c * w) {
        let b = c * w + l;
        let row = &mut out[b * F..(b + 1) * F];
        if chunk.alive & (1 << l) == 0 {
            row.fill(f64::NAN);
        } else {
            for i in 0..F {
                row[i] = cols[i][l];
            }
        }
    }
}

/// `ne-quat`'s frame rows: `R` of the normalized quaternion (`lane_quat::rotation`, as its
/// derivative), `v_world = R v_body`, `omega_body` the state's; no Euler angles.
#[inline(always)]
fn read_frame_quat_lanes<L: Lane>(lanes: &Lanes<L, NATIVE>, batch: usize, out: &mut [f64]) {
    const F: usize = crate::stepper::FRAME;
    for (c, chunk) in lanes.chunks.iter().enumerate() {
        let x = &chunk.x;
        let r = lane_quat::rotation([x[3], x[4], x[5], x[6]]);
        let v = mat_vec(&r, &[x[7], x[8], x[9]]);
        let mut f = [L::splat(0.0); F];
        f[..3].copy_from_slice(&x[..3]);
        f[3..6].copy_from_slice(&v);
        for i in 0..3 {
            for j in 0..3 {
                f[6 + 3 * i + j] = r[j][i];
            }
        }
        f[15..18].copy_from_slice(&x[10..13]);
        write_frame_rows(&f, chunk, c, batch, out);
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
    call: Call<'_, '_>,
) {
    step_lanes::<M, F64x8, ZYX, false, D, FX>(s, shared, chunks, first, call)
}

#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
fn step_x4<M: LaneModel, const ZYX: bool, const SOLO: bool, const D: usize, const FX: bool>(
    s: &Settings,
    shared: (&VehicleLanes<F64x4>, &EffectLanes<F64x4>),
    chunks: &mut [Chunk<F64x4>],
    first: usize,
    call: Call<'_, '_>,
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

#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
fn read_frame_x8(s: &Settings, lanes: &Lanes<F64x8>, batch: usize, out: &mut [f64]) {
    read_frame_lanes::<F64x8>(s, lanes, batch, out)
}

#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
fn read_frame_x4(s: &Settings, lanes: &Lanes<F64x4>, batch: usize, out: &mut [f64]) {
    read_frame_lanes::<F64x4>(s, lanes, batch, out)
}

#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
fn step_quat_x8<const D: usize, const FX: bool>(
    s: &Settings,
    shared: (&VehicleLanes<F64x8>, &EffectLanes<F64x8>),
    chunks: &mut [Chunk<F64x8, NATIVE>],
    first: usize,
    call: Call<'_, '_>,
    out: QuatOut<'_, '_>,
) {
    step_quat_lanes::<F64x8, D, FX>(s, shared, chunks, first, call, out)
}

#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
fn step_quat_x4<const D: usize, const FX: bool>(
    s: &Settings,
    shared: (&VehicleLanes<F64x4>, &EffectLanes<F64x4>),
    chunks: &mut [Chunk<F64x4, NATIVE>],
    first: usize,
    call: Call<'_, '_>,
    out: QuatOut<'_, '_>,
) {
    step_quat_lanes::<F64x4, D, FX>(s, shared, chunks, first, call, out)
}

#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
fn read_frame_quat_x8(lanes: &Lanes<F64x8, NATIVE>, batch: usize, out: &mut [f64]) {
    read_frame_quat_lanes::<F64x8>(lanes, batch, out)
}

#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
fn read_frame_quat_x4(lanes: &Lanes<F64x4, NATIVE>, batch: usize, out: &mut [f64]) {
    read_frame_quat_lanes::<F64x4>(lanes, batch, out)
}
