//! How the fast kernels cut a batch into tasks and share them out over the rayon pool.
//!
//! A task is up to [`GROUP`] chunks of `W` trajectories (one lane vector each). Fewer, larger
//! tasks evaluate a shared input (and mix a shared vehicle's drive) for more trajectories at once;
//! two tasks per thread or more keep the threads busy; and a task writes at most [`STREAMS`]
//! memory streams.

use rayon::prelude::*;

use super::inputs::SpeedSource;
use super::task::Job;
use super::Record;
use crate::error::Result;
use crate::lanes::Lane;

/// Chunks per task.
pub(super) const GROUP: usize = 8;
/// Memory streams per task (measured on the machine of `benches/RESULTS.md`, B = 8192 stored,
/// AVX-512: 16 of them 63 M steps/s, 32: 71 M, 64: 45 M; with per-trajectory held inputs
/// stored, 64 streams 30-34 M, 32 streams 37-40 M). Read streams alone do not count: with
/// nothing stored (record final, `cost=`) the per-trajectory inputs were as fast from a
/// cache-hot row as from the array and with no software prefetch as with it (session 7,
/// `benches/RESULTS.md`), so those tasks take [`GROUP`] chunks as a shared input's do.
const STREAMS: usize = 32;

/// One task, compiled for an instruction set: trajectories `first ..` of the job, their
/// samples, motor speeds and outcomes.
pub(super) type TaskFn =
    fn(&Job<'_>, &dyn SpeedSource, usize, &mut [f64], &mut [f64], &mut [Result<()>]);

/// Runs the tasks of `job` over `L`-wide chunks: `samples` is `(batch, samples, 12)`, `speeds`
/// `(batch, samples, n_rotors)` or empty, one outcome per trajectory.
pub(super) fn run_tasks<L: Lane>(
    job: &Job<'_>,
    source: &dyn SpeedSource,
    samples: &mut [f64],
    speeds: &mut [f64],
    outcomes: &mut [Result<()>],
    task: TaskFn,
) {
    let batch = outcomes.len();
    if batch == 0 {
        return;
    }
    let per = samples.len() / batch;
    let per_speeds = speeds.len() / batch;
    // Two tasks per thread or more (a task evaluates a shared input once per step for all its
    // chunks, so fewer, larger tasks cost less), at most GROUP chunks each, and at most STREAMS
    // memory streams: a stored trajectory is an output stream, a per-trajectory input beside
    // it an input stream, and more streams than the hardware prefetcher follows make every
    // access wait for its cache line (input streams alone measured no limit, see STREAMS).
    let threads = if super::sequential() {
        1
    } else {
        rayon::current_num_threads().max(1)
    };
    let stored = usize::from(job.record != Record::Final);
    let streams = stored * (1 + usize::from(!source.shared()));
    let most = match streams {
        0 => GROUP,
        s => (STREAMS / (s * L::W)).clamp(1, GROUP),
    };
    let group = (batch / (L::W * 2 * threads)).clamp(1, most);
    let n = group * L::W;
    if batch <= n {
        // One task: run it here rather than hand it to the pool and wait.
        return task(job, source, 0, samples, speeds, outcomes);
    }
    let tasks = batch.div_ceil(n);
    // Each task's motor speeds (empty slices when they are not kept).
    let mut speed_parts: Vec<&mut [f64]> = if per_speeds == 0 {
        (0..tasks).map(|_| <&mut [f64]>::default()).collect()
    } else {
        speeds.chunks_mut(n * per_speeds).collect()
    };
    if threads == 1 {
        for (t, ((o, s), r)) in samples
            .chunks_mut(n * per)
            .zip(speed_parts.iter_mut())
            .zip(outcomes.chunks_mut(n))
            .enumerate()
        {
            task(job, source, t * n, o, s, r);
        }
        return;
    }
    samples
        .par_chunks_mut(n * per)
        .zip(speed_parts.par_iter_mut())
        .zip(outcomes.par_chunks_mut(n))
        .enumerate()
        .for_each(|(t, ((o, s), r))| task(job, source, t * n, o, s, r));
}
