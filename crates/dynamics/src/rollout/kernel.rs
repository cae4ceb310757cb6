//! The fast rollout kernels: `W` trajectories per lane vector, rayon over groups of them.
//!
//! Layout: a batch is cut into *tasks* of up to [`GROUP`] *chunks* of `W` trajectories
//! (structure of arrays: `x[i]` holds component `i` of `W` states). A task advances its chunks
//! step by step, so an input shared by the batch (a [`Shared`](crate::Shared) sinusoid, say) is
//! evaluated once per step for `GROUP * W` trajectories. Each task is one call of a function
//! compiled for the instruction set ([`Kernel::Avx512`]: `W = 8`, [`Kernel::Avx2`]: `W = 4`)
//! and monomorphized over the model: the scheme is a runtime tableau and the Euler sequence
//! ([`Axes`]) is data, except that the paper's `zyx` has kernels of its own with the axes as
//! constants. Each of the twelve kernels inlines its derivative once, which keeps the compile
//! time reasonable. Lanes past the end of the batch repeat its last
//! trajectory and are never recorded.
//!
//! Determinism: every lane runs the same IEEE operations in the same order, whatever its lane,
//! chunk, task, thread or instruction set, so a trajectory's samples are bit-identical alone,
//! in any batch, on any thread count and with either fast kernel.

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use rayon::prelude::*;

use super::kin::{Axes, TrigL};
use super::lane_models::{DriveL, El, LaneModel, Ne, Params, Rel, X};
use super::lanes::{all_lanes, Lane};
#[cfg(target_arch = "x86_64")]
use super::lanes::{F64x4, F64x8};
use super::{check_sample, Kernel, Record};
use crate::error::{Error, Result};
use crate::input::{InputBatch, RotorInput};
use crate::models::{ModelKind, ModelOptions, State};
use crate::scheme::Tableau;
use crate::sequence::EulerSequence;
use crate::vehicle::{RigidBody, Vehicle};

/// Chunks per task.
pub const GROUP: usize = 8;
/// Stages of the largest tableau (`ode5`).
const MAX_STAGES: usize = 6;
/// Largest per-rollout table of shared input speeds (doubles; 8 MiB).
const TABLE_MAX: usize = 1 << 20;

/// A Butcher tableau with its stage count at run time.
#[derive(Clone, Copy, Debug)]
pub struct DynTableau {
    stages: usize,
    c: [f64; MAX_STAGES],
    a: [[f64; MAX_STAGES]; MAX_STAGES],
    b: [f64; MAX_STAGES],
}

impl DynTableau {
    /// Copies `t`.
    pub fn new<const S: usize>(t: &Tableau<S>) -> Self {
        assert!(S <= MAX_STAGES);
        let mut out = Self {
            stages: S,
            c: [0.0; MAX_STAGES],
            a: [[0.0; MAX_STAGES]; MAX_STAGES],
            b: [0.0; MAX_STAGES],
        };
        out.c[..S].copy_from_slice(&t.c);
        out.b[..S].copy_from_slice(&t.b);
        for i in 0..S {
            out.a[i][..S].copy_from_slice(&t.a[i]);
        }
        out
    }
}

/// Which vehicle each trajectory flies.
#[derive(Clone, Copy, Debug)]
pub enum Fleet<'a> {
    /// One vehicle for the whole batch.
    Shared(&'a RigidBody, &'a Vehicle),
    /// Trajectory `b` flies `vehicles[b]` (rigid-body part `bodies[b]`).
    Each(&'a [RigidBody], &'a [Vehicle]),
}

impl Fleet<'_> {
    fn get(&self, b: usize) -> (&RigidBody, &Vehicle) {
        match *self {
            Fleet::Shared(body, veh) => (body, veh),
            Fleet::Each(bodies, vehicles) => (&bodies[b], &vehicles[b]),
        }
    }
}

/// Everything a rollout's tasks share.
#[derive(Clone, Copy, Debug)]
pub struct Job<'a> {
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
    pub tableau: DynTableau,
    /// Initial canonical states, one per trajectory.
    pub q0: &'a [State],
    /// The vehicles.
    pub fleet: Fleet<'a>,
    /// Index of trajectory 0 in error messages.
    pub first: usize,
}

/// Rotor speeds for the lanes of a chunk, at every stage of one step.
///
/// It writes plain doubles (lane `l` of entry `j` is `speeds[j][l]`), so that it needs no
/// vector instructions of its own: it is called through `dyn`, outside the kernels' target
/// features.
trait LaneSource: Sync {
    /// The same speeds for every trajectory (then only lane 0 is written).
    fn shared(&self) -> bool;
    /// `speeds[s * n + i]` (and `rates`, if `with_rate`) for rotor `i` at stage time
    /// `times[s]` of step `step`, lane `l < w` being trajectory `lanes[l]`.
    #[allow(clippy::too_many_arguments)]
    fn fill(
        &self,
        lanes: &[usize; 8],
        w: usize,
        step: usize,
        times: &[f64],
        with_rate: bool,
        speeds: &mut [[f64; 8]],
        rates: &mut [[f64; 8]],
    );
}

struct Source<'a, B>(&'a B, usize);

impl<B: InputBatch> LaneSource for Source<'_, B> {
    fn shared(&self) -> bool {
        self.0.len().is_none()
    }

    fn fill(
        &self,
        lanes: &[usize; 8],
        w: usize,
        step: usize,
        times: &[f64],
        with_rate: bool,
        speeds: &mut [[f64; 8]],
        rates: &mut [[f64; 8]],
    ) {
        let n = self.1;
        if self.0.len().is_none() {
            let input = self.0.get(0);
            for (s, &t) in times.iter().enumerate() {
                if s > 0 && t == times[s - 1] {
                    // Equal stage times (ode4's two midpoints): the same speeds.
                    speeds.copy_within((s - 1) * n..s * n, s * n);
                    if with_rate {
                        rates.copy_within((s - 1) * n..s * n, s * n);
                    }
                    continue;
                }
                for i in 0..n {
                    speeds[s * n + i][0] = input.speed(i, step, t);
                    if with_rate {
                        rates[s * n + i][0] = input.speed_rate(i, step, t);
                    }
                }
            }
        } else {
            for (l, &b) in lanes.iter().enumerate().take(w) {
                let input = self.0.get(b);
                for (s, &t) in times.iter().enumerate() {
                    for i in 0..n {
                        speeds[s * n + i][l] = input.speed(i, step, t);
                        if with_rate {
                            rates[s * n + i][l] = input.speed_rate(i, step, t);
                        }
                    }
                }
            }
        }
    }
}

/// The fastest fast kernel this CPU runs, if any.
pub fn best() -> Option<Kernel> {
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
pub fn supported(kernel: Kernel) -> bool {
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
pub fn width(kernel: Kernel) -> usize {
    match kernel {
        Kernel::Avx512 => 8,
        Kernel::Avx2 => 4,
        _ => 1,
    }
}

/// Integrates the batch of `job` with the fast `kernel` (one of [`Kernel::Avx512`],
/// [`Kernel::Avx2`], supported by this CPU), writing `out` (`(batch, samples, 12)`) and one
/// outcome per trajectory. Runs on the current rayon pool.
pub fn rollout<B: InputBatch>(
    kernel: Kernel,
    model: ModelKind,
    job: &Job<'_>,
    inputs: &B,
    n_rotors: usize,
    out: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    let src = Source(inputs, n_rotors);
    match model {
        ModelKind::NewtonEuler => by_isa::<Ne, B>(kernel, job, &src, out, outcomes),
        ModelKind::EulerLagrange => by_isa::<El, B>(kernel, job, &src, out, outcomes),
        ModelKind::RevisedEulerLagrange => by_isa::<Rel, B>(kernel, job, &src, out, outcomes),
    }
}

fn by_isa<M: LaneModel, B: InputBatch>(
    kernel: Kernel,
    job: &Job<'_>,
    src: &Source<'_, B>,
    out: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    assert!(
        supported(kernel) && width(kernel) > 1,
        "{kernel:?} unsupported"
    );
    // The paper's sequence gets kernels with its axes folded in at compile time; the other
    // eleven share kernels that read them at run time.
    if job.options.sequence == EulerSequence::Zyx {
        isa::<M, B, true>(kernel, job, src, out, outcomes)
    } else {
        isa::<M, B, false>(kernel, job, src, out, outcomes)
    }
}

fn isa<M: LaneModel, B: InputBatch, const ZYX: bool>(
    kernel: Kernel,
    job: &Job<'_>,
    src: &Source<'_, B>,
    out: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    // A batch of at most 4 runs on 4-wide lanes even where 8-wide ones exist: a single
    // trajectory is bound by latency, which is lower for 256-bit division and square root.
    // The results are the same bit for bit.
    #[cfg(target_arch = "x86_64")]
    match kernel {
        Kernel::Avx512 if outcomes.len() > 4 || !F64x4::supported() => {
            parallel::<F64x8>(job, src, out, outcomes, |job, src, first, o, r, t| {
                // SAFETY: `supported` checked the CPU's features.
                unsafe { task_avx512::<M, ZYX>(job, src, first, o, r, t) }
            })
        }
        _ => parallel::<F64x4>(job, src, out, outcomes, |job, src, first, o, r, t| {
            // SAFETY: as above (AVX-512 implies AVX2 and FMA here).
            unsafe { task_avx2::<M, ZYX>(job, src, first, o, r, t) }
        }),
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (kernel, job, src, out, outcomes);
}

type TaskFn =
    fn(&Job<'_>, &dyn LaneSource, usize, &mut [f64], &mut [Result<()>], Option<&InputTable>);

/// A shared input's speeds for every step (as `f64` bits); `ready` steps are complete (the
/// table could be filled by one thread while another integrates).
struct InputTable {
    speeds: Vec<AtomicU64>,
    rates: Vec<AtomicU64>,
    ready: AtomicUsize,
}

fn parallel<L: Lane>(
    job: &Job<'_>,
    src: &dyn LaneSource,
    out: &mut [f64],
    outcomes: &mut [Result<()>],
    task: TaskFn,
) {
    let batch = outcomes.len();
    if batch == 0 {
        return;
    }
    let per = out.len() / batch;
    // Enough tasks to balance the pool, at most GROUP chunks each.
    let threads = rayon::current_num_threads().max(1);
    let group = (batch / (L::W * 4 * threads)).clamp(1, GROUP);
    let n = group * L::W;
    if batch <= n {
        // One task: run it here rather than hand it to the pool and wait. It is bound by
        // latency, and evaluating a shared input (sines) between its steps would lengthen its
        // chain: while the table stays small, every step's speeds are evaluated up front.
        let entries = job.tableau.stages * job.fleet.get(0).1.n_rotors();
        let rate_entries = if job.options.rotor_acceleration {
            entries
        } else {
            0
        };
        if src.shared() && job.steps.saturating_mul(entries + rate_entries) <= TABLE_MAX {
            let atomics = |len: usize| (0..len).map(|_| AtomicU64::new(0)).collect::<Vec<_>>();
            let table = InputTable {
                speeds: atomics(job.steps * entries),
                rates: atomics(job.steps * rate_entries),
                ready: AtomicUsize::new(0),
            };
            let lanes = [0; 8];
            // Sequentially, on this thread: handing the producer to another thread of the pool
            // measured slower when the cores are shared (other pools spinning, the GIL's owner).
            input_table(src, job, &lanes, L::W, entries, rate_entries, &table);
            task(job, src, 0, out, outcomes, Some(&table));
            return;
        }
        return task(job, src, 0, out, outcomes, None);
    }
    out.par_chunks_mut(n * per)
        .zip(outcomes.par_chunks_mut(n))
        .enumerate()
        .for_each(|(t, (o, r))| task(job, src, t * n, o, r, None));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
fn task_avx512<M: LaneModel, const ZYX: bool>(
    job: &Job<'_>,
    src: &dyn LaneSource,
    first: usize,
    out: &mut [f64],
    res: &mut [Result<()>],
    table: Option<&InputTable>,
) {
    task::<M, F64x8, ZYX>(job, src, first, out, res, table)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
fn task_avx2<M: LaneModel, const ZYX: bool>(
    job: &Job<'_>,
    src: &dyn LaneSource,
    first: usize,
    out: &mut [f64],
    res: &mut [Result<()>],
    table: Option<&InputTable>,
) {
    task::<M, F64x4, ZYX>(job, src, first, out, res, table)
}

/// One task: trajectories `first .. first + res.len()` (at most `GROUP * W`).
#[inline(always)]
fn task<M: LaneModel, L: Lane, const ZYX: bool>(
    job: &Job<'_>,
    src: &dyn LaneSource,
    first: usize,
    out: &mut [f64],
    res: &mut [Result<()>],
    table: Option<&InputTable>,
) {
    let w = L::W;
    let seq = job.options.sequence;
    let ax = if ZYX {
        const { Axes::new(EulerSequence::Zyx) }
    } else {
        Axes::new(seq)
    };
    let count = res.len();
    let per = out.len() / count;
    let chunks = count.div_ceil(w);
    let tab = &job.tableau;
    let (h, n) = (job.dt, job.fleet.get(first).1.n_rotors());
    let with_rate = job.options.rotor_acceleration;
    // Lane -> trajectory (global index), the tail repeating the last one.
    let lanes: [[usize; 8]; GROUP] =
        std::array::from_fn(|c| std::array::from_fn(|l| first + (c * w + l).min(count - 1)));
    let params: Vec<Params<L>> = (0..chunks)
        .map(|c| Params::new(|l| job.fleet.get(lanes[c][l])))
        .collect();
    // Bit l of alive[c]: lane l of chunk c is a trajectory still running.
    let mut alive = [0u32; GROUP];
    let mut x = [[L::splat(0.0); 12]; GROUP];
    let mut measure = [L::splat(0.0); GROUP];
    // `|m| <= sin(tol)` is `asin(min(|m|, 1)) <= tol`.
    let sin_tol = L::splat(if job.tol < std::f64::consts::FRAC_PI_2 {
        job.tol.sin()
    } else {
        f64::INFINITY
    });
    let proper = seq.is_proper();
    for c in 0..chunks {
        let q: X<L> = std::array::from_fn(|i| L::from_fn(|l| job.q0[lanes[c][l]][i]));
        for l in 0..w.min(count - c * w) {
            let b = lanes[c][l];
            match check_sample(seq, &job.q0[b], job.first + b, 0, job.dt, job.tol, None) {
                Ok(_) => alive[c] |= 1 << l,
                Err(e) => {
                    res[c * w + l] = Err(e);
                    out[(c * w + l) * per..(c * w + l + 1) * per].fill(f64::NAN);
                }
            }
        }
        x[c] = M::native_from_q(&ax, &q);
    }
    let shared = src.shared();
    let entries = tab.stages * n;
    let rate_entries = if with_rate { entries } else { 0 };
    // Raw speeds (two buffers: a shared input is evaluated one step ahead, so that its
    // evaluation overlaps the integration instead of delaying it) and their lanes.
    let mut raw = [vec![[0.0; 8]; entries], vec![[0.0; 8]; entries]];
    let mut raw_rates = [vec![[0.0; 8]; rate_entries], vec![[0.0; 8]; rate_entries]];
    let mut speeds = vec![L::splat(0.0); entries];
    let mut rates = vec![L::splat(0.0); rate_entries];
    let stage_times = |k: usize, out: &mut [f64; MAX_STAGES]| {
        let t = k as f64 * h;
        for (s, ts) in out[..tab.stages].iter_mut().enumerate() {
            *ts = t + tab.c[s] * h;
        }
    };
    let mut times = [0.0; MAX_STAGES];
    let mut next_times = [0.0; MAX_STAGES];
    if shared && job.steps > 0 && table.is_none() {
        stage_times(0, &mut times);
        src.fill(
            &lanes[0],
            w,
            0,
            &times[..tab.stages],
            with_rate,
            &mut raw[0],
            &mut raw_rates[0],
        );
    }
    // A single task under a shared input may read its speeds from a table (see `parallel`).
    let table_mode = table.is_some();
    let mut cur = 0;
    let mut slot = 0;
    for k in 0..=job.steps {
        let keep = job.record.keeps(k, job.steps);
        let last = k == job.steps;
        stage_times(k, &mut times);
        let times = &times[..tab.stages];
        if table_mode && !last {
            let t = table.expect("table mode");
            while t.ready.load(Ordering::Acquire) <= k {
                std::hint::spin_loop();
            }
            for j in 0..entries {
                let bits = t.speeds[k * entries + j].load(Ordering::Relaxed);
                speeds[j] = L::splat(f64::from_bits(bits));
            }
            for j in 0..rate_entries {
                let bits = t.rates[k * rate_entries + j].load(Ordering::Relaxed);
                rates[j] = L::splat(f64::from_bits(bits));
            }
        } else if shared && !last {
            for j in 0..entries {
                speeds[j] = L::splat(raw[cur][j][0]);
            }
            for j in 0..rate_entries {
                rates[j] = L::splat(raw_rates[cur][j][0]);
            }
            cur = 1 - cur;
        }
        // Otherwise a shared input's next step is evaluated in the middle of this step's first
        // chunk (so that the out-of-order core overlaps it with the integration).
        let mut prefetch = shared && !table_mode && k + 1 < job.steps;
        let mut any_alive = false;
        for c in 0..chunks {
            if alive[c] == 0 {
                continue;
            }
            any_alive = true;
            let xc = x[c];
            let trig = TrigL::new([xc[3], xc[4], xc[5]]);
            let m = if proper { trig.s[1] } else { trig.c[1] };
            if k > 0 {
                let mut finite = all_lanes::<L>();
                for xi in &xc {
                    finite &= xi.finite();
                }
                let regular = sin_tol.lt(m.abs());
                let crossed = (measure[c] * m).lt(L::splat(0.0));
                let bad = alive[c] & (!finite | !regular | crossed);
                if bad != 0 {
                    fail(
                        job,
                        bad,
                        finite,
                        &xc,
                        m,
                        measure[c],
                        k,
                        slot,
                        per,
                        c,
                        &lanes[c],
                        first,
                        &mut alive[c],
                        out,
                        res,
                    );
                }
            }
            measure[c] = m;
            if keep && k == 0 {
                // The first sample is q0 itself (not its round trip through native coordinates).
                for l in 0..w {
                    if alive[c] & (1 << l) != 0 {
                        let o = (c * w + l) * per;
                        out[o..o + 12].copy_from_slice(job.q0[lanes[c][l]].as_slice());
                    }
                }
            } else if keep {
                let q = M::q_from_native(&ax, &xc, &trig);
                let mut cols = [[0.0; 8]; 12];
                for i in 0..12 {
                    q[i].store(&mut cols[i]);
                }
                for l in 0..w {
                    if alive[c] & (1 << l) != 0 {
                        let o = (c * w + l) * per + slot * 12;
                        let row = &mut out[o..o + 12];
                        for i in 0..12 {
                            row[i] = cols[i][l];
                        }
                    }
                }
            }
            if last {
                continue;
            }
            if !shared {
                src.fill(
                    &lanes[c],
                    w,
                    k,
                    times,
                    with_rate,
                    &mut raw[0],
                    &mut raw_rates[0],
                );
                for j in 0..entries {
                    speeds[j] = L::load(&raw[0][j]);
                }
                for j in 0..rate_entries {
                    rates[j] = L::load(&raw_rates[0][j]);
                }
            }
            let mut between = || {
                if prefetch {
                    prefetch = false;
                    stage_times(k + 1, &mut next_times);
                    let (r, rr) = (&mut raw[cur], &mut raw_rates[cur]);
                    src.fill(
                        &lanes[0],
                        w,
                        k + 1,
                        &next_times[..tab.stages],
                        with_rate,
                        r,
                        rr,
                    );
                }
            };
            x[c] = step::<M, L>(
                job,
                tab,
                &params[c],
                &ax,
                &xc,
                &trig,
                &speeds,
                &rates,
                n,
                with_rate,
                &mut between,
            );
        }
        if keep {
            slot += 1;
        }
        if !any_alive {
            break;
        }
    }
}

/// Shared-input speeds (lane 0) of every step and stage, `table[k * entries + s * n + i]` (as
/// `f64` bits), step by step, publishing the number of steps written in `ready`.
#[allow(clippy::too_many_arguments)]
fn input_table(
    src: &dyn LaneSource,
    job: &Job<'_>,
    lanes: &[usize; 8],
    w: usize,
    entries: usize,
    rate_entries: usize,
    table: &InputTable,
) {
    let tab = &job.tableau;
    let with_rate = rate_entries > 0;
    let mut raw = vec![[0.0; 8]; entries];
    let mut raw_rates = vec![[0.0; 8]; rate_entries];
    let mut times = [0.0; MAX_STAGES];
    for k in 0..job.steps {
        let t0 = k as f64 * job.dt;
        for (s, ts) in times[..tab.stages].iter_mut().enumerate() {
            *ts = t0 + tab.c[s] * job.dt;
        }
        src.fill(
            lanes,
            w,
            k,
            &times[..tab.stages],
            with_rate,
            &mut raw,
            &mut raw_rates,
        );
        for (x, y) in table.speeds[k * entries..(k + 1) * entries]
            .iter()
            .zip(&raw)
        {
            x.store(y[0].to_bits(), Ordering::Relaxed);
        }
        for (x, y) in table.rates[k * rate_entries..(k + 1) * rate_entries]
            .iter()
            .zip(&raw_rates)
        {
            x.store(y[0].to_bits(), Ordering::Relaxed);
        }
        table.ready.store(k + 1, Ordering::Release);
    }
}

/// One Runge-Kutta step of a chunk, as `Tableau::step`: `trig0` are the sines and cosines of
/// `x` (stage 1 evaluates at `x` itself).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn step<M: LaneModel, L: Lane>(
    job: &Job<'_>,
    tab: &DynTableau,
    p: &Params<L>,
    ax: &Axes,
    x: &X<L>,
    trig0: &TrigL<L>,
    speeds: &[L],
    rates: &[L],
    n: usize,
    with_rate: bool,
    between: &mut impl FnMut(),
) -> X<L> {
    let h = job.dt;
    // Stage derivatives; stage i reads only the ones before it, all written.
    let mut ks = [MaybeUninit::<X<L>>::uninit(); MAX_STAGES];
    let mut out = *x;
    for i in 0..tab.stages {
        let mut xi = *x;
        for j in 0..i {
            let aij = tab.a[i][j];
            if aij != 0.0 {
                let f = L::splat(h * aij);
                // SAFETY: ks[j], j < i, was written at stage j.
                let kj = unsafe { ks[j].assume_init_ref() };
                for m in 0..12 {
                    xi[m] = kj[m].mul_add(f, xi[m]);
                }
            }
        }
        let trig = if i == 0 {
            *trig0
        } else {
            TrigL::new([xi[3], xi[4], xi[5]])
        };
        let rate = if with_rate {
            &rates[i * n..(i + 1) * n]
        } else {
            &[]
        };
        let d = DriveL::mix(p, &speeds[i * n..(i + 1) * n], rate, with_rate);
        let k = M::derivative(p, &job.options, ax, &xi, &trig, &d);
        let bi = tab.b[i];
        if bi != 0.0 {
            let f = L::splat(h * bi);
            for m in 0..12 {
                out[m] = k[m].mul_add(f, out[m]);
            }
        }
        ks[i].write(k);
        if i == 0 {
            between();
        }
    }
    out
}

/// Stops the lanes `bad` (bits) of chunk `c` at step `k`: the error of `check_sample`, NaN
/// samples from `slot` on.
#[cold]
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn fail<L: Lane>(
    job: &Job<'_>,
    bad: u32,
    finite: u32,
    x: &X<L>,
    m: L,
    previous: L,
    k: usize,
    slot: usize,
    per: usize,
    c: usize,
    lanes: &[usize; 8],
    first: usize,
    alive: &mut u32,
    out: &mut [f64],
    res: &mut [Result<()>],
) {
    let time = k as f64 * job.dt;
    let (m, previous, eta2) = (m.to_array(), previous.to_array(), x[4].to_array());
    for l in (0..L::W).filter(|&l| bad & (1 << l) != 0) {
        let trajectory = job.first + lanes[l];
        let err = if finite & (1 << l) == 0 {
            Error::NonFinite {
                trajectory,
                step: k,
                time,
            }
        } else {
            let crossed = previous[l] * m[l] < 0.0;
            Error::Singularity {
                trajectory,
                step: k,
                time,
                angle: eta2[l],
                distance: if crossed {
                    0.0
                } else {
                    m[l].abs().min(1.0).asin()
                },
            }
        };
        let local = lanes[l] - first;
        debug_assert_eq!(local, c * L::W + l);
        res[local] = Err(err);
        *alive &= !(1 << l);
        out[local * per + slot * 12..(local + 1) * per].fill(f64::NAN);
    }
}
