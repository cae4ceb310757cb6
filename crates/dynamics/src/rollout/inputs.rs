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
use crate::lanes::Shuffle;
use crate::scheme::MAX_STAGES;
use crate::vehicle::{mix, Drive};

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
}

/// The inputs of a batch as a [`SpeedSource`].
pub(super) struct BatchSpeeds<'a, B> {
    /// One input per trajectory, or one shared.
    pub batch: &'a B,
    /// Rotors per vehicle.
    pub n_rotors: usize,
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

    fn sinusoid(&self, b: usize) -> Option<Vec<SineRotor<f64>>> {
        let input = self.batch.get(b);
        let s = input.as_sinusoid()?;
        let n = self.n_rotors.min(s.offset.len());
        Some((0..n).map(|i| s.rotor(i)).collect())
    }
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
    /// What the source writes (plain doubles, lane `l` of entry `j` in `asked_speeds[j][l]`).
    asked_speeds: Vec<[f64; 8]>,
    asked_rates: Vec<[f64; 8]>,
    /// `speeds[d * n_rotors + i]`: rotor `i` at node `d` of the current step.
    speeds: Vec<L>,
    rates: Vec<L>,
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
            asked_speeds: vec![[0.0; 8]; entries],
            asked_rates: vec![[0.0; 8]; rate_entries],
            speeds: vec![L::splat(0.0); entries],
            rates: vec![L::splat(0.0); rate_entries],
        }
    }

    /// Evaluates the speeds of chunk `chunk` (any chunk, if shared) during step `step`, whose
    /// stage times are `times`.
    #[inline(always)]
    pub(super) fn evaluate(&mut self, chunk: usize, step: usize, times: &[f64]) {
        let (n, with_rate) = (self.n_rotors, self.with_rate);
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

    /// Rotor `r`'s speed at the first node (the start of the step), as last evaluated.
    #[inline(always)]
    pub(super) fn first_node(&self, r: usize) -> L {
        self.speeds[r]
    }

    /// The drive of each stage through `vehicle`'s mixer, from the speeds last evaluated.
    #[inline(always)]
    pub(super) fn mix(&self, vehicle: &VehicleLanes<L>, drives: &mut [Drive<L>]) {
        let n = self.n_rotors;
        let (speeds, rates) = (&self.speeds, &self.rates);
        for i in 0..drives.len() {
            if let Some(f) = self.nodes.repeats(i) {
                drives[i] = drives[f];
                continue;
            }
            let d = self.nodes.node[i] * n;
            // Inlined: a closure left out of line would lack the kernel's target features.
            drives[i] = mix(
                &vehicle.rotors,
                #[inline(always)]
                |r| speeds[d + r],
                #[inline(always)]
                |r| rates[d + r],
                self.with_rate,
            );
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
