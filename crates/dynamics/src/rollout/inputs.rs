//! The rotor speeds of the fast kernels' trajectories, step by step.
//!
//! A [`SpeedSource`] (a batch's [`InputBatch`] as [`BatchSpeeds`]) answers in plain doubles,
//! through `dyn`, outside the kernels' target features. A task keeps its chunks' speeds in lanes
//! ([`TaskSpeeds`]): a [`Sinusoid`](crate::Sinusoid) evaluated in lanes (`sine_lanes.rs`), any
//! other input asked rotor by rotor, at each distinct node of the tableau ([`Nodes`]; a single
//! one for inputs held over the step), then mixed into each stage's drive.

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use super::lane_models::VehicleLanes;
use super::sine_lanes::SineLanes;
use crate::input::{InputBatch, RotorInput, SineRotor};
use crate::lanes::{Lane, Shuffle};
use crate::scheme::MAX_STAGES;
use crate::vehicle::{mix, Drive};
use std::sync::atomic::{AtomicBool, Ordering};

/// Rotor speeds for the lanes of a chunk, at every stage of one step.
///
/// It writes plain doubles (lane `l` of entry `j` is `speeds[j][l]`), so that it needs no
/// vector instructions of its own: it is called through `dyn`, outside the kernels' target
/// features.
pub(super) trait SpeedSource: Sync {
    /// The same speeds for every trajectory (then only lane 0 is written).
    fn shared(&self) -> bool;
    /// `speeds[s * n + i]` (and `rates`, if `with_rate`) of rotor `i` at time `times[s]` of
    /// step `step`, lane `l < lanes` being trajectory `trajectories[l]`.
    #[allow(clippy::too_many_arguments)]
    fn ask(
        &self,
        trajectories: &[usize; 8],
        lanes: usize,
        step: usize,
        times: &[f64],
        with_rate: bool,
        speeds: &mut [[f64; 8]],
        rates: &mut [[f64; 8]],
    );
    /// Trajectory `b`'s input as per-rotor sinusoid parameters, if it is a
    /// [`Sinusoid`](crate::Sinusoid).
    fn sinusoid(&self, b: usize) -> Option<Vec<SineRotor<f64>>>;
    /// Whether trajectory `b`'s input is held over each step
    /// ([`RotorInput::held_over_step`]).
    fn held(&self, b: usize) -> bool;
    /// Trajectory `b`'s own held rows in place, row `step` at `rows[step * stride..]`
    /// ([`InputBatch::held_rows`]; `None` for a shared input or one that must be asked).
    fn held_rows(&self, b: usize) -> Option<(&[f64], usize)>;
    /// A task read a held row with a speed that is not finite and `>= 0`
    /// ([`TaskSpeeds::finish`]).
    fn saw_bad_speed(&self);
}

/// The inputs of a batch as a [`SpeedSource`].
pub(super) struct BatchSpeeds<'a, B> {
    /// One input per trajectory, or one shared.
    pub batch: &'a B,
    /// Rotors per vehicle.
    pub n_rotors: usize,
    /// Set when a task has read a bad speed ([`SpeedSource::saw_bad_speed`]).
    pub bad_speed: AtomicBool,
}

impl<B: InputBatch> SpeedSource for BatchSpeeds<'_, B> {
    fn shared(&self) -> bool {
        self.batch.len().is_none()
    }

    fn ask(
        &self,
        trajectories: &[usize; 8],
        lanes: usize,
        step: usize,
        times: &[f64],
        with_rate: bool,
        speeds: &mut [[f64; 8]],
        rates: &mut [[f64; 8]],
    ) {
        let n = self.n_rotors;
        if self.batch.len().is_none() {
            let input = self.batch.get(0);
            for (s, &t) in times.iter().enumerate() {
                for i in 0..n {
                    speeds[s * n + i][0] = input.speed(i, step, t);
                    if with_rate {
                        rates[s * n + i][0] = input.speed_rate(i, step, t);
                    }
                }
            }
        } else {
            for (l, &b) in trajectories.iter().enumerate().take(lanes) {
                let input = self.batch.get(b);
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

    fn held(&self, b: usize) -> bool {
        self.batch.get(b).held_over_step()
    }

    fn held_rows(&self, b: usize) -> Option<(&[f64], usize)> {
        self.batch.len()?;
        self.batch.held_rows(b).map(|rows| rows.rows())
    }

    fn saw_bad_speed(&self) {
        self.bad_speed.store(true, Ordering::Relaxed);
    }

    fn sinusoid(&self, b: usize) -> Option<Vec<SineRotor<f64>>> {
        let input = self.batch.get(b);
        let s = input.as_sinusoid()?;
        let n = self.n_rotors.min(s.offset.len());
        Some((0..n).map(|i| s.rotor(i)).collect())
    }
}

/// A chunk's held rows in place ([`SpeedSource::held_rows`]): lane `l`'s row `step` is
/// `lanes[l][step * stride..]`, the stride the same for every trajectory of a batch.
struct ChunkRows<'a> {
    lanes: [&'a [f64]; 8],
    stride: usize,
    /// The shortest lane's length: a row `at..at + n` with `at + n <= len` is in every lane
    /// (one bounds check a chunk step, not one a lane).
    len: usize,
    /// A power of two of rows at most 64 bytes long: one prefetch every `per_line` steps
    /// still asks for every line of a lane (two steps of four rotors a line).
    per_line: usize,
}

/// The rotor speeds of a task's chunks, step by step.
pub(super) struct TaskSpeeds<'a, L: Shuffle> {
    source: &'a dyn SpeedSource,
    /// Per chunk, lane `l`'s trajectory.
    trajectories: &'a [[usize; 8]],
    /// Lanes per chunk.
    lanes: usize,
    n_rotors: usize,
    with_rate: bool,
    /// The input is shared by the batch.
    shared: bool,
    /// The stages' distinct nodes: the input is asked, and the drive mixed, once per node (a
    /// single node for inputs held over the step).
    nodes: Nodes,
    /// A sinusoid input, in lanes (one for a shared input, else one per chunk); any other
    /// input is asked rotor by rotor.
    sines: Vec<Option<SineLanes<L>>>,
    /// Per chunk (per-trajectory inputs only), its lanes' held rows in place, gathered into
    /// lanes straight from memory.
    rows: Vec<Option<ChunkRows<'a>>>,
    /// What the source writes (plain doubles, lane `l` of entry `j` in `asked_speeds[j][l]`).
    asked_speeds: Vec<[f64; 8]>,
    asked_rates: Vec<[f64; 8]>,
    /// `speeds[d * n_rotors + i]`: rotor `i` at node `d` of the current step.
    speeds: Vec<L>,
    rates: Vec<L>,
    /// The bitwise or of every held speed gathered ([`Shuffle::or_bits`], four operations a
    /// chunk step of four rotors where the sum of `u - |u|` it replaces took twelve): a speed
    /// that is not finite and `>= 0` has its sign bit set or its exponent bits all ones, so
    /// the or has too ([`TaskSpeeds::finish`]; the converse does not hold, `-0.0` say, which
    /// only costs the whole check that follows). The speeds of a
    /// [`HeldBatch::deferred`](crate::HeldBatch::deferred) batch are checked by this alone.
    unsound: L,
}

impl<'a, L: Shuffle> TaskSpeeds<'a, L> {
    /// The speeds of the chunks whose lane `l` is trajectory `trajectories[c][l]`, `lanes`
    /// lanes each, `n_rotors` rotors, under a tableau of nodes `c`.
    pub(super) fn new(
        source: &'a dyn SpeedSource,
        trajectories: &'a [[usize; 8]],
        lanes: usize,
        n_rotors: usize,
        c: &[f64],
        with_rate: bool,
    ) -> Self {
        let stages = c.len();
        let shared = source.shared();
        let held = trajectories
            .iter()
            .all(|chunk| (0..lanes).all(|l| source.held(chunk[l])));
        let nodes = if held { Nodes::single() } else { Nodes::new(c) };
        let sines = if shared {
            vec![source
                .sinusoid(trajectories[0][0])
                .map(|rotors| SineLanes::shared(&rotors, nodes.count))]
        } else {
            trajectories
                .iter()
                .map(|chunk| {
                    let each: Option<Vec<_>> =
                        (0..lanes).map(|l| source.sinusoid(chunk[l])).collect();
                    each.map(|each| SineLanes::per_lane(&each))
                })
                .collect()
        };
        let rows = if shared {
            Vec::new()
        } else {
            trajectories
                .iter()
                .map(|chunk| {
                    let each: Option<Vec<(&[f64], usize)>> =
                        (0..lanes).map(|l| source.held_rows(chunk[l])).collect();
                    let each = each?;
                    let stride = each[0].1;
                    assert!(each.iter().all(|e| e.1 == stride), "one stride a batch");
                    Some(ChunkRows {
                        lanes: std::array::from_fn(|l| each[l.min(lanes - 1)].0),
                        stride,
                        len: each.iter().map(|e| e.0.len()).min().unwrap_or(0),
                        per_line: (8 / stride.max(1)).max(1),
                    })
                })
                .collect()
        };
        let entries = stages * n_rotors;
        let rate_entries = if with_rate { entries } else { 0 };
        Self {
            source,
            trajectories,
            lanes,
            n_rotors,
            with_rate,
            shared,
            nodes,
            sines,
            rows,
            asked_speeds: vec![[0.0; 8]; entries],
            asked_rates: vec![[0.0; 8]; rate_entries],
            speeds: vec![L::splat(0.0); entries],
            rates: vec![L::splat(0.0); rate_entries],
            unsound: L::splat(0.0),
        }
    }

    /// Tells the source whether a bad speed was read: call once, when the task ends.
    #[inline(always)]
    pub(super) fn finish(&self) {
        let suspect = |bits: u64| bits >> 63 == 1 || (bits >> 52) & 0x7ff == 0x7ff;
        if self.unsound.to_array()[..L::W]
            .iter()
            .any(|s| suspect(s.to_bits()))
        {
            self.source.saw_bad_speed();
        }
    }

    /// Evaluates the speeds of chunk `chunk` (any chunk, if shared) during step `step`, whose
    /// stage times are `times`.
    #[inline(always)]
    pub(super) fn evaluate(&mut self, chunk: usize, step: usize, times: &[f64]) {
        let n = self.n_rotors;
        // Held rows first: they need no stage times and have no sinusoid (those took about 17
        // instructions a chunk step on this path; callgrind, `benches/RESULTS.md` session 13).
        if let Some(Some(ChunkRows {
            lanes: rows,
            stride,
            len,
            per_line,
        })) = self.rows.get(chunk)
        {
            // Held rows (a single node, zero rates): lane l's row `step` is `n` doubles in
            // place at `step * stride`; the rows `PREFETCH_STEPS` ahead are asked for now, a
            // line at a time (each lane of a trajectory-major batch is a stream of its own,
            // more than the hardware prefetcher follows; a time-major one's steps are pages
            // apart).
            let speeds = &mut self.speeds;
            let (at, ahead) = (step * stride, (step + PREFETCH_STEPS) * stride);
            let fetch = step & (per_line - 1) == 0;
            if n == 4 {
                // One bounds check for every lane (the general path below slices each row).
                assert!(at + 4 <= *len, "held row {step} out of its input");
                // Four rotors: each lane's row straight into the lanes (an in-register
                // transpose, `Shuffle::from_rows4`), no trip through `asked_speeds`.
                // (Rows `W..` stay unread: on 4-wide lanes `from_rows4` takes four.)
                let mut four = [&[0.0; 4]; 8];
                for l in 0..L::W {
                    let data = rows[l];
                    if fetch {
                        prefetch(data, ahead);
                    }
                    // SAFETY: `at + 4 <= len <= data.len()` (asserted above).
                    four[l] = unsafe { &*data.as_ptr().add(at).cast::<[f64; 4]>() };
                }
                let [s0, s1, s2, s3] = L::from_rows4(four);
                (speeds[0], speeds[1], speeds[2], speeds[3]) = (s0, s1, s2, s3);
                self.unsound = self.unsound.or_bits(s0.or_bits(s1).or_bits(s2.or_bits(s3)));
                return;
            }
            let asked = &mut self.asked_speeds;
            for l in 0..L::W {
                let data = rows[l];
                if fetch {
                    prefetch(data, ahead);
                }
                let row = &data[at..at + n];
                for i in 0..n {
                    asked[i][l] = row[i];
                }
            }
            for i in 0..n {
                speeds[i] = L::load(&asked[i]);
                self.unsound = self.unsound.or_bits(speeds[i]);
            }
            return;
        }
        let with_rate = self.with_rate;
        let (speeds, rates) = (&mut self.speeds, &mut self.rates);
        let mut at = [0.0; MAX_STAGES];
        for d in 0..self.nodes.count {
            at[d] = times[self.nodes.first[d]];
        }
        let times = &at[..self.nodes.count];
        if let Some(sine) = &mut self.sines[if self.shared { 0 } else { chunk }] {
            return sine.eval(n, times, with_rate, speeds, rates);
        }
        let (asked, asked_rates) = (&mut self.asked_speeds, &mut self.asked_rates);
        self.source.ask(
            &self.trajectories[chunk],
            self.lanes,
            step,
            times,
            with_rate,
            asked,
            asked_rates,
        );
        let count = times.len() * n;
        for (to, from) in [(speeds, asked), (rates, asked_rates)] {
            for j in 0..from.len().min(count) {
                to[j] = if self.shared {
                    L::splat(from[j][0])
                } else {
                    L::load(&from[j])
                };
            }
        }
    }

    /// Rotor `rotor`'s speed (the command) at stage `stage`, from the speeds last evaluated.
    #[inline(always)]
    pub(super) fn command(&self, stage: usize, rotor: usize) -> L {
        self.speeds[self.nodes.node[stage] * self.n_rotors + rotor]
    }

    /// Every rotor's speed (the commands) at stage `stage`, from the speeds last evaluated.
    #[inline(always)]
    pub(super) fn commands(&self, stage: usize) -> &[L] {
        let d = self.nodes.node[stage] * self.n_rotors;
        &self.speeds[d..d + self.n_rotors]
    }

    /// Stage `stage`'s node: its drive is `drives[node(stage)]` of [`TaskSpeeds::mix`].
    #[inline(always)]
    pub(super) fn node(&self, stage: usize) -> usize {
        self.nodes.node[stage]
    }

    /// The drive at each distinct node (`drives[d]`, node `d`; stage `s` reads
    /// `drives[node(s)]`) through `vehicle`'s mixer, from the speeds last evaluated: one mix a
    /// node, and no copies for the stages that share one (every stage, for held inputs).
    #[inline(always)]
    pub(super) fn mix(&self, vehicle: &VehicleLanes<L>, drives: &mut [RotorDrive<L>]) {
        let n = self.n_rotors;
        let (speeds, rates) = (&self.speeds, &self.rates);
        if let (1, Ok(rotors), Some(Ok(speeds))) = (
            self.nodes.count,
            <&[_; 4]>::try_from(&vehicle.rotors[..]),
            speeds.get(..4).map(<&[L; 4]>::try_from),
        ) {
            // One node, four rotors (a held input to a quadrotor): the sizes constants, so
            // that the mixer unrolls with no bounds checks. The same operations.
            drives[0] = RotorDrive::of(&mix(
                rotors,
                #[inline(always)]
                |r| speeds[r],
                #[inline(always)]
                |r| rates[r],
                self.with_rate,
            ));
            return;
        }
        for node in 0..self.nodes.count {
            let d = node * n;
            // Inlined: a closure left out of line would lack the kernel's target features.
            drives[node] = RotorDrive::of(&mix(
                &vehicle.rotors,
                #[inline(always)]
                |r| speeds[d + r],
                #[inline(always)]
                |r| rates[d + r],
                self.with_rate,
            ));
        }
    }
}

/// How many steps ahead [`TaskSpeeds::evaluate`] prefetches held per-trajectory rows.
const PREFETCH_STEPS: usize = 16;

/// Asks the processor to fetch `data[at]`'s cache line (if `at` is past the end of `data`,
/// whatever line that address is in: a prefetch only hints the cache).
#[inline(always)]
fn prefetch(data: &[f64], at: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: a prefetch reads nothing and never faults, whatever the address (computed
        // without dereferencing it, by `wrapping_add`); SSE, which it needs, is baseline on
        // x86_64.
        unsafe {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            _mm_prefetch::<_MM_HINT_T0>(data.as_ptr().wrapping_add(at).cast::<i8>());
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (data, at);
}

/// What the mixer makes of the commanded speeds, as the kernels keep it per stage: the
/// [`Drive`] of the paper's models without the fields of the effects (wind, rotor-drag sums),
/// which a kernel without effects never reads. Keeping them here would store and copy 16 more
/// vectors per stage for nothing (docs/design.md section 7: the ideal kernels carry none of the
/// effects); [`RotorDrive::drive`] restores the full drive with those fields zero, which the
/// compiler then drops where they are not read.
#[derive(Clone, Copy, Debug)]
pub(super) struct RotorDrive<L> {
    thrust: L,
    torque: [L; 3],
    spin: L,
    spin_rate: L,
}

impl<L: Lane> RotorDrive<L> {
    /// No thrust, moment or spin.
    pub(super) fn zero() -> Self {
        Self::of(&Drive::zero())
    }

    /// The rotor part of `d`.
    #[inline(always)]
    pub(super) fn of(d: &Drive<L>) -> Self {
        Self {
            thrust: d.thrust,
            torque: d.torque,
            spin: d.spin,
            spin_rate: d.spin_rate,
        }
    }

    /// The drive, its other fields zero.
    #[inline(always)]
    pub(super) fn drive(&self) -> Drive<L> {
        Drive {
            thrust: self.thrust,
            torque: self.torque,
            spin: self.spin,
            spin_rate: self.spin_rate,
            ..Drive::zero()
        }
    }
}

/// The distinct nodes `c_s` of a tableau: stages at the same node (`ode4`'s two midpoints)
/// have the same input, evaluated once.
#[derive(Clone, Copy, Debug)]
pub(super) struct Nodes {
    /// Stage `s` is at node `node[s]` (distinct nodes numbered in order).
    pub node: [usize; MAX_STAGES],
    /// The first stage at node `d`.
    pub first: [usize; MAX_STAGES],
    /// Number of distinct nodes.
    pub count: usize,
}

impl Nodes {
    /// Of the nodes `c`.
    pub(super) fn new(c: &[f64]) -> Self {
        let (mut node, mut first, mut count) = ([0; MAX_STAGES], [0; MAX_STAGES], 0);
        for s in 0..c.len() {
            match (0..s).find(|&r| c[r].to_bits() == c[s].to_bits()) {
                Some(r) => node[s] = node[r],
                None => {
                    node[s] = count;
                    first[count] = s;
                    count += 1;
                }
            }
        }
        Self { node, first, count }
    }

    /// Every stage at one node: an input held over the step.
    pub(super) fn single() -> Self {
        Self {
            node: [0; MAX_STAGES],
            first: [0; MAX_STAGES],
            count: 1,
        }
    }

    /// Whether stage `s` repeats an earlier stage's node.
    #[inline(always)]
    pub(super) fn repeats(&self, s: usize) -> Option<usize> {
        let f = self.first[self.node[s]];
        (f != s).then_some(f)
    }
}
