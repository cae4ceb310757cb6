//! Which compiled kernel runs a rollout: the instruction set this CPU has ([`Kernel::Avx512`]:
//! 8 trajectories per vector, [`Kernel::Avx2`]: 4), the model, and whether the sequence is the
//! paper's `zyx` (its axes then compile-time constants). Each combination is one task function
//! compiled with its `#[target_feature]`s (`task.rs`), called only after the CPU was checked.

use super::inputs::{BatchSpeeds, SpeedSource};
use super::lane_models::{
    EulerLagrangeLanes, LaneModel, NewtonEulerLanes, RevisedEulerLagrangeLanes,
};
#[cfg(target_arch = "x86_64")]
use super::lane_quat;
#[cfg(target_arch = "x86_64")]
use super::schedule::run_tasks;
#[cfg(target_arch = "x86_64")]
use super::task::task;
use super::task::Job;
use super::Kernel;
use crate::error::Result;
use crate::input::InputBatch;
#[cfg(target_arch = "x86_64")]
use crate::lanes::{F64x4, F64x8, Lane};
use crate::models::ModelKind;
use crate::sequence::EulerSequence;
use crate::vehicle::MAX_MOTOR_ROTORS;
use std::sync::atomic::AtomicBool;

/// The fastest fast kernel this CPU runs, if any.
pub(super) fn best() -> Option<Kernel> {
    #[cfg(target_arch = "x86_64")]
    {
        if F64x8::supported() {
            return Some(Kernel::Avx512);
        }
        if F64x4::supported() {
            return Some(Kernel::Avx2);
        }
    }
    None
}

/// Whether this CPU runs `kernel`.
pub(super) fn supported(kernel: Kernel) -> bool {
    match kernel {
        Kernel::Auto | Kernel::Reference => true,
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => F64x8::supported(),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => F64x4::supported(),
        #[allow(unreachable_patterns)]
        _ => false,
    }
}

/// Trajectories per lane vector of `kernel`.
pub(super) fn width(kernel: Kernel) -> usize {
    match kernel {
        Kernel::Avx512 => 8,
        Kernel::Avx2 => 4,
        _ => 1,
    }
}

/// Integrates the batch of `job` with the fast `kernel` (one of [`Kernel::Avx512`],
/// [`Kernel::Avx2`], supported by this CPU), writing `samples` (`(batch, samples, 12)`), the
/// motor speeds (`(batch, samples, n_rotors)`, or empty not to keep them) and one outcome per
/// trajectory. Runs on the current rayon pool. Returns whether a held speed the kernels read
/// was not finite and `>= 0` (which only an unchecked [`HeldBatch::deferred`] batch has).
///
/// [`HeldBatch::deferred`]: crate::HeldBatch::deferred
#[allow(clippy::too_many_arguments)]
#[must_use]
pub(super) fn rollout<B: InputBatch>(
    kernel: Kernel,
    model: ModelKind,
    job: &Job<'_>,
    inputs: &B,
    n_rotors: usize,
    samples: &mut [f64],
    speeds: &mut [f64],
    outcomes: &mut [Result<()>],
) -> bool {
    let source = BatchSpeeds {
        batch: inputs,
        n_rotors,
        bad_speed: AtomicBool::new(false),
    };
    match model {
        ModelKind::NewtonEuler => {
            by_isa::<NewtonEulerLanes>(kernel, job, &source, n_rotors, samples, speeds, outcomes)
        }
        ModelKind::EulerLagrange => {
            by_isa::<EulerLagrangeLanes>(kernel, job, &source, n_rotors, samples, speeds, outcomes)
        }
        ModelKind::RevisedEulerLagrange => by_isa::<RevisedEulerLagrangeLanes>(
            kernel, job, &source, n_rotors, samples, speeds, outcomes,
        ),
        ModelKind::NewtonEulerQuat => {
            by_isa_quat(kernel, job, &source, n_rotors, samples, speeds, outcomes)
        }
    }
    source.bad_speed.into_inner()
}

/// As [`by_isa`] for `"ne-quat"` (`lane_quat.rs`): a native state of 13, with the motor speeds
/// 17 (up to 4 motors) or `13 + 16`.
fn by_isa_quat(
    kernel: Kernel,
    job: &Job<'_>,
    source: &dyn SpeedSource,
    n_rotors: usize,
    samples: &mut [f64],
    speeds: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    assert!(
        supported(kernel) && width(kernel) > 1,
        "{kernel:?} unsupported"
    );
    let motors = job
        .effects
        .map_or(0, |e| if e.motor() { n_rotors } else { 0 });
    match job.effects {
        None => isa_quat::<13, false>(kernel, job, source, samples, speeds, outcomes),
        Some(_) if motors <= 4 => {
            isa_quat::<17, true>(kernel, job, source, samples, speeds, outcomes)
        }
        Some(_) => isa_quat::<{ 13 + MAX_MOTOR_ROTORS }, true>(
            kernel, job, source, samples, speeds, outcomes,
        ),
    }
}

fn isa_quat<const D: usize, const FX: bool>(
    kernel: Kernel,
    job: &Job<'_>,
    source: &dyn SpeedSource,
    samples: &mut [f64],
    speeds: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    // As `isa`: 8-wide only for batches of more than 4.
    #[cfg(target_arch = "x86_64")]
    match kernel {
        Kernel::Avx512 if outcomes.len() > 4 || !F64x4::supported() => run_tasks::<F64x8>(
            job,
            source,
            samples,
            speeds,
            outcomes,
            |job, source, first, o, s, r| {
                // SAFETY: `supported` checked the CPU's features.
                unsafe { quat_avx512::<D, FX>(job, source, first, o, s, r) }
            },
        ),
        _ => run_tasks::<F64x4>(
            job,
            source,
            samples,
            speeds,
            outcomes,
            |job, source, first, o, s, r| {
                // SAFETY: as above (AVX-512 implies AVX2 and FMA here).
                unsafe { quat_avx2::<D, FX>(job, source, first, o, s, r) }
            },
        ),
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (kernel, job, source, samples, speeds, outcomes);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
fn quat_avx512<const D: usize, const FX: bool>(
    job: &Job<'_>,
    source: &dyn SpeedSource,
    first: usize,
    samples: &mut [f64],
    speeds: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    lane_quat::task::<F64x8, D, FX>(job, source, first, samples, speeds, outcomes)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
fn quat_avx2<const D: usize, const FX: bool>(
    job: &Job<'_>,
    source: &dyn SpeedSource,
    first: usize,
    samples: &mut [f64],
    speeds: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    lane_quat::task::<F64x4, D, FX>(job, source, first, samples, speeds, outcomes)
}

/// The kernels with the effects of docs/design.md section 7 hold `[x, u]` in a state of
/// [`SMALL_MOTOR_STATE`] components for up to 4 motors with the paper's sequence (the common
/// quadrotor), of 12 with the paper's sequence and no motors (drag and wind alone), else of
/// [`MOTOR_STATE`] (any vehicle); the kernels without them, the paper's 12.
const SMALL_MOTOR_STATE: usize = 16;
/// See [`SMALL_MOTOR_STATE`].
const MOTOR_STATE: usize = 12 + MAX_MOTOR_ROTORS;

fn by_isa<M: LaneModel>(
    kernel: Kernel,
    job: &Job<'_>,
    source: &dyn SpeedSource,
    n_rotors: usize,
    samples: &mut [f64],
    speeds: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    assert!(
        supported(kernel) && width(kernel) > 1,
        "{kernel:?} unsupported"
    );
    let motors = job
        .effects
        .map_or(0, |e| if e.motor() { n_rotors } else { 0 });
    // The paper's sequence gets kernels with its axes folded in at compile time; the other
    // eleven share kernels that read them at run time.
    let zyx = job.options.sequence == EulerSequence::Zyx;
    match (job.effects.is_some(), zyx) {
        (false, true) => isa::<M, true, 12, false>(kernel, job, source, samples, speeds, outcomes),
        (false, false) => {
            isa::<M, false, 12, false>(kernel, job, source, samples, speeds, outcomes)
        }
        // Drag or wind without motors: the paper's 12 rows, no motor rows to carry.
        (true, true) if motors == 0 => {
            isa::<M, true, 12, true>(kernel, job, source, samples, speeds, outcomes)
        }
        (true, true) if motors + 12 <= SMALL_MOTOR_STATE => {
            isa::<M, true, SMALL_MOTOR_STATE, true>(kernel, job, source, samples, speeds, outcomes)
        }
        (true, true) => {
            isa::<M, true, MOTOR_STATE, true>(kernel, job, source, samples, speeds, outcomes)
        }
        (true, false) => {
            isa::<M, false, MOTOR_STATE, true>(kernel, job, source, samples, speeds, outcomes)
        }
    }
}

fn isa<M: LaneModel, const ZYX: bool, const D: usize, const FX: bool>(
    kernel: Kernel,
    job: &Job<'_>,
    source: &dyn SpeedSource,
    samples: &mut [f64],
    speeds: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    // A batch of at most 4 runs on 4-wide lanes even where 8-wide ones exist: a single
    // trajectory is bound by latency, which is lower for 256-bit division and square root.
    // The results are the same bit for bit.
    #[cfg(target_arch = "x86_64")]
    match kernel {
        Kernel::Avx512 if outcomes.len() > 4 || !F64x4::supported() => {
            run_tasks::<F64x8>(
                job,
                source,
                samples,
                speeds,
                outcomes,
                |job, source, first, o, s, r| {
                    // SAFETY: `supported` checked the CPU's features.
                    unsafe { task_avx512::<M, ZYX, D, FX>(job, source, first, o, s, r) }
                },
            )
        }
        // A single trajectory fills every lane: its three angles share one sine and cosine.
        _ if outcomes.len() == 1 => {
            run_tasks::<F64x4>(
                job,
                source,
                samples,
                speeds,
                outcomes,
                |job, source, first, o, s, r| {
                    // SAFETY: as below.
                    unsafe { task_avx2::<M, ZYX, true, D, FX>(job, source, first, o, s, r) }
                },
            )
        }
        _ => run_tasks::<F64x4>(
            job,
            source,
            samples,
            speeds,
            outcomes,
            |job, source, first, o, s, r| {
                // SAFETY: as above (AVX-512 implies AVX2 and FMA here).
                unsafe { task_avx2::<M, ZYX, false, D, FX>(job, source, first, o, s, r) }
            },
        ),
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (kernel, job, source, samples, speeds, outcomes);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
fn task_avx512<M: LaneModel, const ZYX: bool, const D: usize, const FX: bool>(
    job: &Job<'_>,
    source: &dyn SpeedSource,
    first: usize,
    samples: &mut [f64],
    speeds: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    task::<M, F64x8, ZYX, false, D, FX>(job, source, first, samples, speeds, outcomes)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
fn task_avx2<M: LaneModel, const ZYX: bool, const SOLO: bool, const D: usize, const FX: bool>(
    job: &Job<'_>,
    source: &dyn SpeedSource,
    first: usize,
    samples: &mut [f64],
    speeds: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    task::<M, F64x4, ZYX, SOLO, D, FX>(job, source, first, samples, speeds, outcomes)
}
