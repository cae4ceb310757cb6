//! The checks every sample passes, in both engines, and what a failing trajectory leaves
//! behind.
//!
//! A sample (a native or canonical state: both hold `eta` in rows 3..6) fails when
//!
//! - one of its components is not finite ([`Error::NonFinite`]), or
//! - its middle angle is within the singularity tolerance of its singular value,
//!   `|m| <= sin(tol)`, or has crossed it since the previous sample (`m` changed sign)
//!   ([`Error::Singularity`]). `m` is the singularity measure
//!   ([`EulerSequence::singularity_measure`]: `cos(eta2)` for Tait-Bryan sequences,
//!   `sin(eta2)` for proper Euler ones) and `asin(min(|m|, 1))` the distance the error
//!   reports (zero when crossed), or
//! - it ends a step that did not resolve the dynamics near the singularity (the resolution
//!   criterion of docs/design.md section 4): the step changed the middle angle by at least
//!   `|m|` of the previous sample, the sine of its distance from the singular value,
//!   `|eta2_{k+1} - eta2_k| >= |m(eta2_k)|` ([`Error::Unresolved`]; not tested at `q0`).
//!
//! The trajectory stops at that sample: its outcome is the error, its samples are NaN from that
//! one on. The reference path checks each sample as one `f64` lane (`m` from the C library's
//! sine or cosine); the fast kernels check a chunk of trajectories lane by lane (`m` from the
//! sines and cosines the step computes anyway), and their first samples, `q0`, one by one as the
//! reference does.

use std::f64::consts::FRAC_PI_2;

use super::task::TaskOutput;
use crate::error::{Error, Result};
use crate::lanes::{all_lanes, Lane};
use crate::models::State;
use crate::sequence::{EulerSequence, Trig};

/// The checks of one rollout's samples (its sequence, step and singularity tolerance), for one
/// state (`f64`) or one state per vector lane.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SampleCheck<L> {
    sequence: EulerSequence,
    dt: f64,
    /// `sin(tol)`: `|m| <= sin(tol)` is `asin(min(|m|, 1)) <= tol` (infinite when
    /// `tol >= pi/2`: every angle is within it).
    sin_tolerance: L,
}

/// What [`SampleCheck::check`] found at one sample, lane by lane.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SampleVerdict<L> {
    /// Lanes that fail (bit `l` for lane `l`).
    pub failing: u32,
    /// Lanes with a non-finite component (a subset of `failing`).
    pub non_finite: u32,
    /// The step the sample ends (0 for `q0`).
    pub step: usize,
    /// The middle angle.
    pub eta2: L,
    /// Its singularity measure `m`.
    pub measure: L,
    /// The previous sample's (zero at the first sample: nothing to cross).
    pub previous: L,
    /// The previous sample's middle angle.
    pub previous_eta2: L,
}

impl<L: Lane> SampleCheck<L> {
    /// The checks of a rollout under `sequence` with step `dt` (s) and singularity tolerance
    /// `tolerance` (rad).
    pub(crate) fn new(sequence: EulerSequence, dt: f64, tolerance: f64) -> Self {
        Self {
            sequence,
            dt,
            sin_tolerance: L::splat(if tolerance < FRAC_PI_2 {
                tolerance.sin()
            } else {
                f64::INFINITY
            }),
        }
    }

    /// The singularity measure from the sines and cosines of the angles.
    #[inline(always)]
    pub(crate) fn measure(&self, trig: &Trig<L>) -> L {
        if self.sequence.is_proper() {
            trig.s[1]
        } else {
            trig.c[1]
        }
    }

    /// Checks the sample `x` ending step `step`, whose singularity measure is `measure`, the
    /// previous sample's measure and middle angle `previous` and `previous_eta2` (ignored for
    /// the first sample, `step = 0`).
    #[inline(always)]
    pub(crate) fn check(
        &self,
        x: &[L; 12],
        measure: L,
        (previous, previous_eta2): (L, L),
        step: usize,
    ) -> SampleVerdict<L> {
        let finite = finite_lanes(x);
        let regular = self.sin_tolerance.lt(measure.abs());
        let crossed = (previous * measure).lt(L::splat(0.0));
        let all = all_lanes::<L>();
        let resolved = if step == 0 {
            all
        } else {
            (x[4] - previous_eta2).abs().lt(previous.abs())
        };
        SampleVerdict {
            failing: (!finite | !regular | crossed | !resolved) & all,
            non_finite: !finite & all,
            step,
            eta2: x[4],
            measure,
            previous,
            previous_eta2,
        }
    }

    /// The error of lane `l` of a failing sample, reported as trajectory `trajectory`.
    #[cold]
    pub(crate) fn error(&self, v: &SampleVerdict<L>, l: usize, trajectory: usize) -> Error {
        let (step, time) = (v.step, v.step as f64 * self.dt);
        if v.non_finite & (1 << l) != 0 {
            return Error::NonFinite {
                trajectory,
                step,
                time,
            };
        }
        let (m, previous) = (v.measure.to_array()[l], v.previous.to_array()[l]);
        let crossed = previous * m < 0.0;
        let regular = self.sin_tolerance.to_array()[l] < m.abs();
        if regular && !crossed {
            // Finite, regular and not crossed: the step was not resolved.
            let (eta2, before) = (v.eta2.to_array()[l], v.previous_eta2.to_array()[l]);
            return Error::Unresolved {
                trajectory,
                step,
                time,
                angle: eta2,
                change: eta2 - before,
                distance: previous.abs().min(1.0).asin(),
            };
        }
        Error::Singularity {
            trajectory,
            step,
            time,
            angle: v.eta2.to_array()[l],
            distance: if crossed {
                0.0
            } else {
                m.abs().min(1.0).asin()
            },
        }
    }
}

impl SampleCheck<f64> {
    /// Checks one state of trajectory `trajectory` (`m` from the C library), ending step `step`
    /// after a sample of measure and middle angle `previous` (ignored for the first). Its
    /// measure and middle angle (the next check's `previous`), or the error.
    #[inline(always)]
    pub(crate) fn check_state(
        &self,
        x: &State,
        trajectory: usize,
        step: usize,
        previous: (f64, f64),
    ) -> Result<(f64, f64)> {
        let x: &[f64; 12] = x.as_ref();
        let measure = self.sequence.singularity_measure(x[4]);
        let v = self.check(x, measure, previous, step);
        if v.failing != 0 {
            return Err(self.error(&v, 0, trajectory));
        }
        Ok((measure, x[4]))
    }
}

/// Bit `l` set where every component of lane `l` is finite: `0 x` is zero for a finite `x`,
/// NaN otherwise, and NaN survives the sum.
#[inline(always)]
// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#[allow(clippy::needless_range_loop)]
fn finite_lanes<L: Lane>(x: &[L; 12]) -> u32 {
    let zero = L::splat(0.0);
    let mut acc = x[0] * zero;
    for i in 1..12 {
        acc = x[i].mul_add(zero, acc);
    }
    acc.abs().lt(L::splat(1.0))
}

impl TaskOutput<'_> {
    /// Stops the task's trajectory `local` with `error`: its samples (and motor speeds) NaN
    /// from `slot` on.
    pub(super) fn stop(&mut self, local: usize, slot: usize, error: Error) {
        self.outcomes[local] = Err(error);
        self.staging.finish(self.samples, local);
        let per = self.per;
        self.samples[local * per + slot * 12..(local + 1) * per].fill(f64::NAN);
        let (per, n) = (self.per_speeds, self.rotors);
        if per > 0 {
            self.speeds[local * per + slot * n..(local + 1) * per].fill(f64::NAN);
        }
    }

    /// Stops the lanes `lanes` (bits) of the chunk whose lane `l` holds the task's trajectory
    /// `chunk_start + l` at sample `slot`, ending step `step`, as non-finite (a motor speed
    /// that is not finite).
    #[cold]
    #[inline(never)]
    pub(super) fn stop_non_finite<L: Lane>(
        &mut self,
        lanes: u32,
        chunk_start: usize,
        slot: usize,
        step: usize,
        dt: f64,
    ) {
        for l in (0..L::W).filter(|&l| lanes & (1 << l) != 0) {
            let local = chunk_start + l;
            let error = Error::NonFinite {
                trajectory: self.first_reported + local,
                step,
                time: step as f64 * dt,
            };
            self.stop(local, slot, error);
        }
    }

    /// Stops the lanes `lanes` (bits, a subset of `verdict.failing`) of the chunk whose lane
    /// `l` holds the task's trajectory `chunk_start + l`, at sample `slot`.
    #[cold]
    #[inline(never)]
    pub(super) fn stop_lanes<L: Lane>(
        &mut self,
        check: &SampleCheck<L>,
        verdict: &SampleVerdict<L>,
        lanes: u32,
        chunk_start: usize,
        slot: usize,
    ) {
        for l in (0..L::W).filter(|&l| lanes & (1 << l) != 0) {
            let local = chunk_start + l;
            let error = check.error(verdict, l, self.first_reported + local);
            self.stop(local, slot, error);
        }
    }
}
