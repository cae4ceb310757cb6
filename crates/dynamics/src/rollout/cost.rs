//! A quadratic tracking cost accumulated inside the rollout, one number per trajectory, the
//! trajectories not stored: the output sink beside "store every sample" and "final state only"
//! for sampling model-predictive control (MPPI, issue 13).
//!
//! For a rollout of `N` steps with samples `q_0 .. q_N` (canonical, `q_0` the initial state)
//! and rotor speeds `u_k` at the start of step `k` (the held row `k`; for a sinusoid, its value
//! at `t_k`),
//!
//! ```text
//! J = sum_{k=0}^{N-1} [ e_k^T Q e_k + (u_k - u_ref)^T R (u_k - u_ref) ] + e_N^T Q_N e_N,
//! e_k = q_k - r_k,
//! ```
//!
//! `r_k` row `k` of a sampled reference `(N + 1, 12)` or one `(12,)` row for every sample,
//! `Q`, `Q_N` `(12, 12)`, `R` `(n, n)` (full or diagonal), `u_ref` `(n,)` (the cost is on the
//! deviation from a nominal input, e.g. hover, not on `u` itself: rotor speeds are hundreds of
//! rad/s at hover). No `dt` factor. The angle errors are plain differences (no wrapping).
//!
//! Both engines accumulate the same sums in the same order, written once over [`Lane`]: the
//! fast kernels per lane inside the task's step loop (`task.rs`), the reference path from each
//! trajectory's samples (one trajectory's samples at a time, never the batch's). A trajectory
//! that fails costs NaN (its outcome holds the error).

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};
use crate::lanes::Lane;

/// `sum_i (w(i) e(i)) e(i)` for `i = 0..n` in order: every diagonal form of this module (the
/// weights' own, [`LaneCost`]'s), written once, so the same operations in the same order give the
/// same bits wherever it runs.
#[inline(always)]
fn diagonal_form<L: Lane>(n: usize, w: impl Fn(usize) -> L, e: impl Fn(usize) -> L) -> L {
    let mut acc = L::splat(0.0);
    for i in 0..n {
        let e = e(i);
        acc = (w(i) * e).mul_add(e, acc);
    }
    acc
}

/// A weight matrix `W` (`n x n`, row-major), applied as `e^T W e`.
#[derive(Clone, Debug, PartialEq)]
pub struct Weights {
    n: usize,
    w: Vec<f64>,
    /// Every off-diagonal entry is zero: `sum_i W_ii e_i^2`.
    diagonal: bool,
}

impl Weights {
    /// `n x n` row-major `w` (finite), named `name` in errors.
    pub fn new(name: &str, n: usize, w: Vec<f64>) -> Result<Self> {
        if w.len() != n * n {
            return Err(Error::shape(
                name,
                format!("({n}, {n})"),
                format!("{} values", w.len()),
            ));
        }
        if let Some(i) = w.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                format!("{name}[{}, {}]", i / n, i % n),
                "a finite number",
                w[i],
            ));
        }
        let diagonal = (0..n * n).all(|i| i / n == i % n || w[i] == 0.0);
        Ok(Self { n, w, diagonal })
    }

    /// `diag(d)`.
    pub fn diagonal(name: &str, d: &[f64]) -> Result<Self> {
        let n = d.len();
        let mut w = vec![0.0; n * n];
        for i in 0..n {
            w[i * n + i] = d[i];
        }
        Self::new(name, n, w)
    }

    /// `e^T W e` for `e_i = a(i) - b[i]`, `W` 12 x 12 (`Q`, `Q_N`): [`Weights::quad`]'s sums in
    /// its order (the same bits), with the size a constant, so that the loops unroll and the
    /// sample's twelve lanes can stay in registers. The cost's terms measured 13-19 CPU-ns per
    /// trajectory step (a tenth of the step); this form gained 4-8 % of a `cost=` rollout in
    /// one interleaved run at load 6, within that run's noise (`benches/RESULTS.md`).
    #[inline(always)]
    fn quad12<L: Lane>(&self, a: &[L; 12], b: &[f64; 12]) -> L {
        let w: &[f64; 144] = self.w[..144].try_into().expect("a 12 x 12 weight");
        if self.diagonal {
            return diagonal_form(
                12,
                #[inline(always)]
                |i| L::splat(w[i * 12 + i]),
                #[inline(always)]
                |i| a[i] - L::splat(b[i]),
            );
        }
        let mut acc = L::splat(0.0);
        let e: [L; 12] = std::array::from_fn(|i| a[i] - L::splat(b[i]));
        for i in 0..12 {
            let mut row = L::splat(0.0);
            for j in 0..12 {
                row = L::splat(w[i * 12 + j]).mul_add(e[j], row);
            }
            acc = e[i].mul_add(row, acc);
        }
        acc
    }

    /// `e^T W e` for `e_i = a(i) - b[i]`.
    #[inline(always)]
    fn quad<L: Lane>(&self, a: impl Fn(usize) -> L, b: &[f64]) -> L {
        let n = self.n;
        if self.diagonal {
            return diagonal_form(
                n,
                #[inline(always)]
                |i| L::splat(self.w[i * n + i]),
                #[inline(always)]
                |i| a(i) - L::splat(b[i]),
            );
        }
        let mut acc = L::splat(0.0);
        for i in 0..n {
            let ei = a(i) - L::splat(b[i]);
            let mut row = L::splat(0.0);
            for j in 0..n {
                let ej = a(j) - L::splat(b[j]);
                row = L::splat(self.w[i * n + j]).mul_add(ej, row);
            }
            acc = ei.mul_add(row, acc);
        }
        acc
    }
}

/// The cost of the module docs.
#[derive(Clone, Debug, PartialEq)]
pub struct QuadraticCost {
    q: Weights,
    q_final: Weights,
    r: Weights,
    /// `(rows, 12)` row-major, `rows` 1 (shared by every sample) or `N + 1`.
    reference: Vec<f64>,
    /// `(n,)`.
    u_ref: Vec<f64>,
}

impl QuadraticCost {
    /// `Q` and `Q_N` (12 x 12), `R` (n x n), the reference (`rows * 12` values, rows 1 or
    /// `N + 1`, finite) and `u_ref` (`n` finite values).
    pub fn new(
        q: Weights,
        q_final: Weights,
        r: Weights,
        reference: Vec<f64>,
        u_ref: Vec<f64>,
    ) -> Result<Self> {
        for (name, w) in [("Q", &q), ("Q_final", &q_final)] {
            if w.n != 12 {
                return Err(Error::shape(name, "(12, 12)", format!("({0}, {0})", w.n)));
            }
        }
        if u_ref.len() != r.n {
            return Err(Error::shape(
                "u_ref",
                format!("({},) (as R)", r.n),
                format!("({},)", u_ref.len()),
            ));
        }
        if reference.is_empty() || !reference.len().is_multiple_of(12) {
            return Err(Error::shape(
                "reference",
                "(12,) or (N + 1, 12)",
                format!("{} values", reference.len()),
            ));
        }
        for (name, v, w) in [("reference", &reference, 12), ("u_ref", &u_ref, r.n)] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::invalid(
                    format!("{name}[{}, {}]", i / w.max(1), i % w.max(1)),
                    "a finite number",
                    v[i],
                ));
            }
        }
        Ok(Self {
            q,
            q_final,
            r,
            reference,
            u_ref,
        })
    }

    /// Checks it against a rollout of `steps` steps of a vehicle with `n_rotors` rotors.
    pub(crate) fn check(&self, steps: usize, n_rotors: usize) -> Result<()> {
        let rows = self.reference.len() / 12;
        if rows != 1 && Some(rows) != steps.checked_add(1) {
            return Err(Error::shape(
                "reference",
                format!(
                    "(12,) or ({}, 12) (steps + 1 samples)",
                    steps.saturating_add(1)
                ),
                format!("({rows}, 12)"),
            ));
        }
        if self.r.n != n_rotors {
            return Err(Error::shape(
                "R",
                format!("({n_rotors}, {n_rotors}) (the vehicle has {n_rotors} rotors)"),
                format!("({0}, {0})", self.r.n),
            ));
        }
        Ok(())
    }

    /// `e_k^T Q e_k` of sample `k` of `steps` (`Q_N` at `k = steps`).
    #[inline(always)]
    pub(crate) fn state<L: Lane>(&self, k: usize, steps: usize, q: &[L; 12]) -> L {
        let w = if k == steps { &self.q_final } else { &self.q };
        w.quad12(q, self.reference_row(k))
    }

    /// `r_k`: row `k` of a sampled reference, or its one row.
    #[inline(always)]
    fn reference_row(&self, k: usize) -> &[f64; 12] {
        let r = if self.reference.len() == 12 { 0 } else { k };
        self.reference[r * 12..r * 12 + 12]
            .try_into()
            .expect("12 values")
    }

    /// `(u - u_ref)^T R (u - u_ref)`.
    #[inline(always)]
    pub(crate) fn input<L: Lane>(&self, u: impl Fn(usize) -> L) -> L {
        self.r.quad(u, &self.u_ref)
    }

    /// The cost of one stored trajectory: `samples` `(steps + 1, 12)`, `u(k, i)` rotor `i`'s
    /// speed at the start of step `k` (the reference path's sum, in the kernels' order).
    pub(crate) fn of_samples(
        &self,
        samples: &[f64],
        steps: usize,
        u: impl Fn(usize, usize) -> f64,
    ) -> f64 {
        let mut acc = 0.0;
        for k in 0..=steps {
            let q: &[f64; 12] = samples[k * 12..k * 12 + 12].try_into().expect("12 values");
            acc += self.state(k, steps, q);
            if k < steps {
                acc += self.input(|i| u(k, i));
            }
        }
        acc
    }
}

/// A [`QuadraticCost`] for one task of the fast kernels: with diagonal weights its diagonals,
/// references and `u_ref` splat into lanes once (the common MPPI cost), so that each sample's
/// terms are a subtraction, a multiplication and a fused multiply-add per component, reading
/// lanes, instead of splatting every weight and reference value at every sample (which measured
/// 60 instructions a trajectory step on the AVX2 kernel, a tenth of the step). The same sums in
/// the same order as [`QuadraticCost::state`] and [`QuadraticCost::input`]: the same bits.
#[derive(Debug)]
pub(crate) struct LaneCost<'a, L: Lane> {
    cost: &'a QuadraticCost,
    /// `Some` when `Q`, `Q_N` and `R` are all diagonal.
    splat: Option<Splat<L>>,
}

/// The splat diagonals of a cost with diagonal weights.
#[derive(Debug)]
struct Splat<L: Lane> {
    q: [L; 12],
    q_final: [L; 12],
    /// The reference row of the current step ([`LaneCost::at`]): the one row for every sample,
    /// or a sampled reference's row `k` at step `k`.
    reference: [L; 12],
    /// The reference is sampled: one row a step.
    sampled: bool,
    r: Vec<L>,
    u_ref: Vec<L>,
}

impl<'a, L: Lane> LaneCost<'a, L> {
    pub(crate) fn new(cost: &'a QuadraticCost) -> Self {
        let diagonal = |w: &Weights| -> [L; 12] { std::array::from_fn(|i| L::splat(w.w[i * 13])) };
        let splat = (cost.q.diagonal && cost.q_final.diagonal && cost.r.diagonal).then(|| {
            let n = cost.r.n;
            let r0 = cost.reference_row(0);
            Splat {
                q: diagonal(&cost.q),
                q_final: diagonal(&cost.q_final),
                reference: std::array::from_fn(|i| L::splat(r0[i])),
                sampled: cost.reference.len() != 12,
                r: (0..n).map(|i| L::splat(cost.r.w[i * n + i])).collect(),
                u_ref: cost.u_ref.iter().map(|&u| L::splat(u)).collect(),
            }
        });
        Self { cost, splat }
    }

    /// The cost's terms at step `k` of `steps`, for every chunk of the task: what depends on
    /// the step alone (the weights, the reference row) chosen once a step, not once a chunk
    /// (it was 10 instructions a chunk step on the AVX2 kernel, callgrind, `benches/RESULTS.md`
    /// session 13).
    #[inline(always)]
    pub(crate) fn at(&mut self, k: usize, steps: usize) -> StepCost<'_, L> {
        let cost = self.cost;
        let Some(s) = &mut self.splat else {
            return StepCost::General { cost, k, steps };
        };
        if s.sampled {
            // (The one row of an unsampled reference is splat once, in `new`.)
            let b = cost.reference_row(k);
            for i in 0..12 {
                s.reference[i] = L::splat(b[i]);
            }
        }
        StepCost::Diagonal {
            w: if k == steps { &s.q_final } else { &s.q },
            reference: &s.reference,
            r: &s.r,
            u_ref: &s.u_ref,
        }
    }
}

/// A [`LaneCost`] at one step ([`LaneCost::at`]).
#[derive(Debug)]
pub(crate) enum StepCost<'c, L: Lane> {
    /// Diagonal weights, splat: the state's (`Q`, or `Q_N` at the last sample) and the input's.
    Diagonal {
        w: &'c [L; 12],
        reference: &'c [L; 12],
        r: &'c [L],
        u_ref: &'c [L],
    },
    /// Any weights: the cost's own sums.
    General {
        cost: &'c QuadraticCost,
        k: usize,
        steps: usize,
    },
}

impl<L: Lane> StepCost<'_, L> {
    /// [`QuadraticCost::state`] of the sample whose component `i` is `q(i)` (read where it is,
    /// not copied into an array of its own first).
    #[inline(always)]
    pub(crate) fn state(&self, q: impl Fn(usize) -> L) -> L {
        match self {
            Self::Diagonal { w, reference, .. } => diagonal_form(
                12,
                #[inline(always)]
                |i| w[i],
                #[inline(always)]
                |i| q(i) - reference[i],
            ),
            Self::General { cost, k, steps } => {
                // (A loop, not `std::array::from_fn`: out of line, it would lack the kernel's
                // target features, `lanes.rs`.)
                let mut sample = [L::splat(0.0); 12];
                for i in 0..12 {
                    sample[i] = q(i);
                }
                cost.state(*k, *steps, &sample)
            }
        }
    }

    /// [`QuadraticCost::input`] of the speeds `u` (one lane vector a rotor).
    #[inline(always)]
    pub(crate) fn input(&self, u: &[L]) -> L {
        match self {
            Self::Diagonal { r, u_ref, .. } => {
                // Every slice as long as `u`, so that the loop indexes with no bounds checks
                // (with them, its indexing, range and compare lines were 59 instructions a
                // chunk step on the AVX2 kernel, a third of what the cost adds; callgrind,
                // `benches/RESULTS.md`).
                let n = u.len();
                let (r, u_ref) = (&r[..n], &u_ref[..n]);
                diagonal_form(
                    n,
                    #[inline(always)]
                    |i| r[i],
                    #[inline(always)]
                    |i| u[i] - u_ref[i],
                )
            }
            Self::General { cost, .. } => cost.input(
                #[inline(always)]
                |i| u[i],
            ),
        }
    }
}

/// Where a cost rollout's tasks write: one cost per trajectory (the bits of an `f64`).
#[derive(Debug)]
pub(crate) struct CostSink<'a> {
    pub cost: &'a QuadraticCost,
    pub out: &'a [AtomicU64],
}

impl CostSink<'_> {
    /// Trajectory `b` (index in the job) costs `value`.
    #[inline]
    pub(crate) fn put(&self, b: usize, value: f64) {
        self.out[b].store(value.to_bits(), Ordering::Relaxed);
    }
}

/// `batch` zeroed cost slots.
pub(crate) fn slots(batch: usize) -> Vec<AtomicU64> {
    (0..batch).map(|_| AtomicU64::new(0)).collect()
}

/// The slots' values.
pub(crate) fn values(slots: Vec<AtomicU64>) -> Vec<f64> {
    slots
        .into_iter()
        .map(|a| f64::from_bits(a.into_inner()))
        .collect()
}

impl super::Simulator {
    /// The reference path of a cost rollout for trajectory `b`: its samples (this trajectory's
    /// only) on the reference path (`reference_into`: a cost rollout runs there only when the
    /// simulator's kernel is the reference), summed by
    /// [`QuadraticCost::of_samples`]; the final state into `last` (12 values).
    pub(super) fn rollout_cost_into<I: crate::input::RotorInput>(
        &self,
        q0: &crate::models::State,
        input: &I,
        steps: usize,
        b: usize,
        last: &mut [f64],
        sink: &CostSink<'_>,
    ) -> Result<()> {
        let all = super::Simulator {
            config: super::SimConfig {
                record: super::Record::All,
                ..self.config
            },
            ..self.clone()
        };
        let mut samples = super::memory::zeroed(1, all.samples(steps)?)?;
        let result = all.reference_into(q0, input, steps, b, &mut samples);
        let dt = self.config.dt;
        let value = match result {
            Ok(()) => sink
                .cost
                .of_samples(&samples, steps, |k, i| input.speed(i, k, k as f64 * dt)),
            Err(_) => f64::NAN,
        };
        sink.put(b, value);
        last.copy_from_slice(&samples[steps * 12..]);
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A task's splat form of a cost is the cost's own sums: bit for bit, with diagonal and full
    /// weights, one reference row and a sampled reference, on doubles and (where the CPU has
    /// them) on lanes, the last sample weighed by `Q_N`.
    #[test]
    fn lane_cost_is_the_cost_bit_for_bit() {
        fn same<L: Lane>(cost: &QuadraticCost, steps: usize, q: &[L; 12], u: &[L; 4]) {
            let mut lanes = LaneCost::<L>::new(cost);
            for k in [0, 1, steps] {
                let a = lanes.at(k, steps).state(|i| q[i]);
                let b = cost.state(k, steps, q);
                assert_eq!(
                    a.to_array().map(f64::to_bits),
                    b.to_array().map(f64::to_bits),
                    "state {k}"
                );
            }
            let (a, b) = (lanes.at(0, steps).input(u), cost.input(|i| u[i]));
            assert_eq!(
                a.to_array().map(f64::to_bits),
                b.to_array().map(f64::to_bits),
                "input"
            );
        }
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let steps = 5;
        let mut r = |lo: f64, hi: f64, n: usize| -> Vec<f64> {
            (0..n).map(|_| rng.random_range(lo..hi)).collect()
        };
        let (d, dn, dr) = (r(0.0, 3.0, 12), r(0.0, 3.0, 12), r(0.0, 1e-2, 4));
        let full: Vec<f64> = (0..144)
            .map(|k| {
                if k % 13 == 0 {
                    2.0
                } else {
                    0.01 * (k % 7) as f64
                }
            })
            .collect();
        let (one, sampled, u_ref) = (
            r(-1.0, 1.0, 12),
            r(-1.0, 1.0, 12 * (steps + 1)),
            r(500.0, 700.0, 4),
        );
        let (qs, us) = (r(-5.0, 5.0, 12 * 8), r(400.0, 800.0, 4 * 8));
        for full_q in [false, true] {
            for reference in [&one, &sampled] {
                let q = if full_q {
                    Weights::new("Q", 12, full.clone()).unwrap()
                } else {
                    Weights::diagonal("Q", &d).unwrap()
                };
                let cost = QuadraticCost::new(
                    q,
                    Weights::diagonal("Q_final", &dn).unwrap(),
                    Weights::diagonal("R", &dr).unwrap(),
                    reference.clone(),
                    u_ref.clone(),
                )
                .unwrap();
                let x: [f64; 12] = std::array::from_fn(|i| qs[i]);
                let v: [f64; 4] = std::array::from_fn(|i| us[i]);
                same::<f64>(&cost, steps, &x, &v);
                #[cfg(target_arch = "x86_64")]
                if crate::lanes::F64x4::supported() {
                    use crate::lanes::F64x4;
                    let x: [F64x4; 12] =
                        std::array::from_fn(|i| F64x4::from_fn(|l| qs[l * 12 + i]));
                    let v: [F64x4; 4] = std::array::from_fn(|i| F64x4::from_fn(|l| us[l * 4 + i]));
                    same::<F64x4>(&cost, steps, &x, &v);
                }
            }
        }
    }

    /// The 12-wide form of the state cost is the general one's sums in its order: bit for
    /// bit, for full and diagonal weights, on doubles and (where the CPU has them) on lanes.
    #[test]
    fn quad12_is_quad_bit_for_bit() {
        fn same<L: Lane>(w: &Weights, a: &[L; 12], b: &[f64; 12]) {
            let (x, y) = (w.quad12(a, b).to_array(), w.quad(|i| a[i], b).to_array());
            for l in 0..8 {
                assert_eq!(
                    x[l].to_bits(),
                    y[l].to_bits(),
                    "lane {l}: {} vs {}",
                    x[l],
                    y[l]
                );
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for trial in 0..50 {
            let full: Vec<f64> = {
                let m: Vec<f64> = (0..144).map(|_| rng.random_range(-1.0..1.0)).collect();
                (0..144)
                    .map(|k| {
                        (0..12)
                            .map(|j| m[(k / 12) * 12 + j] * m[(k % 12) * 12 + j])
                            .sum()
                    })
                    .collect()
            };
            let d: Vec<f64> = (0..12).map(|_| rng.random_range(0.0..3.0)).collect();
            let weights = [
                Weights::new("Q", 12, full).unwrap(),
                Weights::diagonal("Q", &d).unwrap(),
            ];
            assert!(!weights[0].diagonal && weights[1].diagonal);
            let b: [f64; 12] = std::array::from_fn(|_| rng.random_range(-2.0..2.0));
            let a: [f64; 12] = std::array::from_fn(|_| rng.random_range(-5.0..5.0));
            for w in &weights {
                same::<f64>(w, &a, &b);
                #[cfg(target_arch = "x86_64")]
                if crate::lanes::F64x4::supported() {
                    use crate::lanes::F64x4;
                    let lanes: [F64x4; 12] = std::array::from_fn(|i| {
                        F64x4::from_fn(|l| a[i] * (1.0 + l as f64 * 0.25) - trial as f64 * 1e-3)
                    });
                    same::<F64x4>(w, &lanes, &b);
                }
            }
        }
    }
}
