//! Euler-sequence kinematics per lane, for any of the twelve sequences chosen at run time.
//!
//! `sequence.rs` builds `R` and `W` as matrices; the kernels only ever need them applied to
//! vectors, which costs less when done rotation by rotation (docs/design.md section 1, sequence
//! `abc`; [`SequenceAxes`] names `a`, `b`, `c`, `d` (the axis that is neither `a` nor `b`) and
//! `sg`):
//!
//! ```text
//! R v     = R_a(eta3) R_b(eta2) R_c(eta1) v
//! g       = R_b(eta2)^T e_a = cos(eta2) e_a + sg sin(eta2) e_d          (sg = +-1 by the axes)
//! W       = [e_c, R_c^T e_b, R_c^T g] = R_c^T [e_c, e_b, g]
//! W x     = R_c^T (x1 e_c + x2 e_b + x3 g)
//! W^T z   = ((R_c z)_c, (R_c z)_b, g . R_c z)
//! W^-1 w  : y = R_c w;  Tait-Bryan (c = d): x3 = y_a / cos(eta2), x2 = y_b, x1 = y_d - sg sin(eta2) x3
//!                       proper (c = a):     x3 = y_d / (sg sin(eta2)), x2 = y_b, x1 = y_a - cos(eta2) x3
//! W^-T r  = R_c^T z with [e_c, e_b, g]^T z = r (the same two cases, the same reciprocal)
//! dW/d eta1 x = (W x) x e_c (for x1 = any),  dW/d eta2 x = x3 R_c^T dg/d eta2
//! ```
//!
//! so `det W = cos(eta2)` (Tait-Bryan) or `sin(eta2)` (proper Euler) up to sign, the
//! singularity measure of `sequence.rs`.

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use crate::lanes::{Lane, Shuffle};
use crate::sequence::{EulerSequence, Trig};

/// A 3-vector per lane.
pub type Vec3<L> = [L; 3];

/// The axes of a sequence `abc`, `R = R_a(eta3) R_b(eta2) R_c(eta1)` (0 = x, 1 = y, 2 = z),
/// and the constants derived from them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SequenceAxes {
    /// `a`, the first axis in application order, of `eta3`.
    first: usize,
    /// `b`, the second, of the middle angle `eta2`.
    second: usize,
    /// `c`, the third, of `eta1`.
    third: usize,
    /// `d`, the axis that is neither `a` nor `b`.
    normal: usize,
    /// `sg = +-1`, with `R_b(eta2)^T e_a = cos(eta2) e_a + sg sin(eta2) e_d`.
    normal_sign: f64,
    /// A proper Euler sequence (`a = c`).
    proper: bool,
}

impl SequenceAxes {
    /// For `seq`.
    pub const fn new(seq: EulerSequence) -> Self {
        let [a, b, c] = seq.axes();
        Self {
            first: a,
            second: b,
            third: c,
            normal: 3 - a - b,
            normal_sign: if a == (b + 1) % 3 { -1.0 } else { 1.0 },
            proper: a == c,
        }
    }

    /// The axes of `seq`, or (`ZYX`: a kernel compiled for the paper's `zyx`) of `zyx` as
    /// constants, whatever `seq` says: the kernels' preamble (`task.rs`, `stepping.rs`).
    #[inline(always)]
    pub fn of<const ZYX: bool>(seq: EulerSequence) -> Self {
        if ZYX {
            const { Self::new(EulerSequence::Zyx) }
        } else {
            Self::new(seq)
        }
    }
}

// The bounds sit on the (crate-private) methods: `Shuffle` is private to the crate.
impl<L> Trig<L> {
    /// As [`Trig::of`] when every lane holds the same angles (a single trajectory): the three
    /// angles share one [`Lane::sin_cos`] (same bits: it is exact per lane), in lanes 0-2.
    #[inline(always)]
    pub(crate) fn of_solo(eta: Vec3<L>) -> Self
    where
        L: Shuffle,
    {
        let (s, c) = L::gather3(eta[0], eta[1], eta[2]).sin_cos();
        Self {
            c: [c.broadcast(0), c.broadcast(1), c.broadcast(2)],
            s: [s.broadcast(0), s.broadcast(1), s.broadcast(2)],
        }
    }

    /// [`Trig::of_solo`] if `SOLO`, else [`Trig::of`].
    #[inline(always)]
    pub(crate) fn of_lanes<const SOLO: bool>(eta: Vec3<L>) -> Self
    where
        L: Shuffle,
    {
        if SOLO {
            Self::of_solo(eta)
        } else {
            Self::of(eta)
        }
    }
}

/// `R_k(t) v` for `(c, s) = (cos t, sin t)` (`R_k(t)^T v` with `s` negated), as
/// `sequence.rs`.
#[inline(always)]
pub fn rotate<L: Lane>(k: usize, c: L, s: L, v: Vec3<L>) -> Vec3<L> {
    let i = (k + 1) % 3;
    let j = (k + 2) % 3;
    let mut out = v;
    out[i] = c.mul_add(v[i], -(s * v[j]));
    out[j] = s.mul_add(v[i], c * v[j]);
    out
}

/// `e_k`.
#[inline(always)]
pub fn unit<L: Lane>(k: usize) -> Vec3<L> {
    let mut e = [L::splat(0.0); 3];
    e[k] = L::splat(1.0);
    e
}

/// `a . b`.
#[inline(always)]
pub fn dot<L: Lane>(a: &Vec3<L>, b: &Vec3<L>) -> L {
    a[2].mul_add(b[2], a[1].mul_add(b[1], a[0] * b[0]))
}

/// `a x b`.
#[inline(always)]
pub fn cross<L: Lane>(a: &Vec3<L>, b: &Vec3<L>) -> Vec3<L> {
    [
        a[1].mul_add(b[2], -(a[2] * b[1])),
        a[2].mul_add(b[0], -(a[0] * b[2])),
        a[0].mul_add(b[1], -(a[1] * b[0])),
    ]
}

/// `v x e_k` (exact: a permutation with one sign change).
#[inline(always)]
pub fn cross_unit<L: Lane>(v: &Vec3<L>, k: usize) -> Vec3<L> {
    let i = (k + 1) % 3;
    let j = (k + 2) % 3;
    let mut out = [L::splat(0.0); 3];
    out[i] = v[j];
    out[j] = -v[i];
    out
}

/// `e_k x v`.
#[inline(always)]
pub fn unit_cross<L: Lane>(k: usize, v: &Vec3<L>) -> Vec3<L> {
    let i = (k + 1) % 3;
    let j = (k + 2) % 3;
    let mut out = [L::splat(0.0); 3];
    out[i] = -v[j];
    out[j] = v[i];
    out
}

/// `a s + b`.
#[inline(always)]
pub fn axpy<L: Lane>(a: &Vec3<L>, s: L, b: &Vec3<L>) -> Vec3<L> {
    [
        a[0].mul_add(s, b[0]),
        a[1].mul_add(s, b[1]),
        a[2].mul_add(s, b[2]),
    ]
}

/// `a s`.
#[inline(always)]
pub fn scale<L: Lane>(a: &Vec3<L>, s: L) -> Vec3<L> {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `a + b`.
#[inline(always)]
pub fn add<L: Lane>(a: &Vec3<L>, b: &Vec3<L>) -> Vec3<L> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
#[inline(always)]
pub fn sub<L: Lane>(a: &Vec3<L>, b: &Vec3<L>) -> Vec3<L> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `M v` for `M` given by its columns.
#[inline(always)]
pub fn mat_vec<L: Lane>(m: &[Vec3<L>; 3], v: &Vec3<L>) -> Vec3<L> {
    [
        m[2][0].mul_add(v[2], m[1][0].mul_add(v[1], m[0][0] * v[0])),
        m[2][1].mul_add(v[2], m[1][1].mul_add(v[1], m[0][1] * v[0])),
        m[2][2].mul_add(v[2], m[1][2].mul_add(v[1], m[0][2] * v[0])),
    ]
}

/// The kinematics at one state per lane: its sequence's axes and the sines and cosines of its
/// angles.
pub struct Kinematics<'a, L: Lane> {
    ax: &'a SequenceAxes,
    t: &'a Trig<L>,
    /// `sg sin(eta2)`.
    sg_sin2: L,
    /// `1 / cos(eta2)` (Tait-Bryan) or `1 / (sg sin(eta2))` (proper Euler): `+-1 / det W`.
    inv_det: L,
}

impl<'a, L: Lane> Kinematics<'a, L> {
    /// For sequence `ax` at the angles whose sines and cosines are `t`.
    #[inline(always)]
    pub fn new(ax: &'a SequenceAxes, t: &'a Trig<L>) -> Self {
        let sg_sin2 = t.s[1] * L::splat(ax.normal_sign);
        Self {
            ax,
            t,
            sg_sin2,
            inv_det: L::splat(1.0) / if ax.proper { sg_sin2 } else { t.c[1] },
        }
    }

    /// `R(eta) v`.
    #[inline(always)]
    pub fn r_mul(&self, v: Vec3<L>) -> Vec3<L> {
        let (ax, t) = (self.ax, self.t);
        let v = rotate(ax.third, t.c[0], t.s[0], v);
        let v = rotate(ax.second, t.c[1], t.s[1], v);
        rotate(ax.first, t.c[2], t.s[2], v)
    }

    /// `R(eta)^T v`.
    #[inline(always)]
    pub fn r_t_mul(&self, v: Vec3<L>) -> Vec3<L> {
        let (ax, t) = (self.ax, self.t);
        let v = rotate(ax.first, t.c[2], -t.s[2], v);
        let v = rotate(ax.second, t.c[1], -t.s[1], v);
        rotate(ax.third, t.c[0], -t.s[0], v)
    }

    /// `R(eta)^T e3`, world `z` in the body frame: when `a = z` (`zyx`, `zxy`, `zyz`, `zxz`)
    /// it is `R_c^T R_b^T e_a = R_c^T g`, one rotation of a vector already at hand (`W`'s third
    /// column), else the general product.
    #[inline(always)]
    pub fn r_t_e3(&self) -> Vec3<L> {
        let ax = self.ax;
        if ax.first != 2 {
            return self.r_t_mul(unit(2));
        }
        let mut g = [L::splat(0.0); 3];
        g[ax.first] = self.t.c[1];
        g[ax.normal] = self.sg_sin2;
        self.rc_t(g)
    }

    /// `R_c(eta1) v`.
    #[inline(always)]
    fn rc(&self, v: Vec3<L>) -> Vec3<L> {
        rotate(self.ax.third, self.t.c[0], self.t.s[0], v)
    }

    /// `R_c(eta1)^T v`.
    #[inline(always)]
    fn rc_t(&self, v: Vec3<L>) -> Vec3<L> {
        rotate(self.ax.third, self.t.c[0], -self.t.s[0], v)
    }

    /// `x1 e_c + x2 e_b + x3 g`.
    #[inline(always)]
    fn combine(&self, x: &Vec3<L>) -> Vec3<L> {
        let ax = self.ax;
        let mut y = [L::splat(0.0); 3];
        y[ax.second] = x[1];
        y[ax.first] = x[2] * self.t.c[1];
        y[ax.normal] = x[2] * self.sg_sin2;
        y[ax.third] = y[ax.third] + x[0];
        y
    }

    /// `W(eta) x` (paper eq. 9: `omega = W eta_dot`).
    #[inline(always)]
    pub fn w_mul(&self, x: &Vec3<L>) -> Vec3<L> {
        self.rc_t(self.combine(x))
    }

    /// `W(eta)^T z`.
    #[inline(always)]
    pub fn w_t_mul(&self, z: &Vec3<L>) -> Vec3<L> {
        let ax = self.ax;
        let y = self.rc(*z);
        [
            y[ax.third],
            y[ax.second],
            self.t.c[1].mul_add(y[ax.first], self.sg_sin2 * y[ax.normal]),
        ]
    }

    /// `W(eta)^-1 w` (paper eq. 10); infinite or NaN where `W` is singular.
    #[inline(always)]
    pub fn w_inv_mul(&self, w: &Vec3<L>) -> Vec3<L> {
        let ax = self.ax;
        let y = self.rc(*w);
        if ax.proper {
            let x3 = y[ax.normal] * self.inv_det;
            [(-self.t.c[1]).mul_add(x3, y[ax.first]), y[ax.second], x3]
        } else {
            let x3 = y[ax.first] * self.inv_det;
            [(-self.sg_sin2).mul_add(x3, y[ax.normal]), y[ax.second], x3]
        }
    }

    /// `W(eta)^-T r`: `R_c^T z` with `[e_c, e_b, g]^T z = r`.
    #[inline(always)]
    pub fn w_inv_t_mul(&self, r: &Vec3<L>) -> Vec3<L> {
        let ax = self.ax;
        let mut z = [L::splat(0.0); 3];
        z[ax.second] = r[1];
        if ax.proper {
            z[ax.first] = r[0];
            z[ax.normal] = (-self.t.c[1]).mul_add(r[0], r[2]) * self.inv_det;
        } else {
            z[ax.third] = r[0];
            z[ax.first] = (-self.sg_sin2).mul_add(r[0], r[2]) * self.inv_det;
        }
        self.rc_t(z)
    }

    /// `R_c^T dg/d eta2 = R_c^T (-sin(eta2) e_a + sg cos(eta2) e_d)`, the third column of
    /// `dW/d eta2` (its other columns are zero).
    #[inline(always)]
    pub fn w_partial2_col3(&self) -> Vec3<L> {
        let ax = self.ax;
        let mut g = [L::splat(0.0); 3];
        g[ax.first] = -self.t.s[1];
        g[ax.normal] = self.t.c[1] * L::splat(ax.normal_sign);
        self.rc_t(g)
    }

    /// The axis `c` (`W`'s first column is `e_c`).
    #[inline(always)]
    pub fn third_axis(&self) -> usize {
        self.ax.third
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::lanes::{F64x4, F64x8};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A single trajectory's three angles share one `sin_cos`: the same bits as three, for
    /// small, large (C library fallback) and non-finite angles.
    #[test]
    fn solo_trig_equals_three_sin_cos() {
        fn check<L: Shuffle>() {
            if !L::supported() {
                return;
            }
            let mut rng = ChaCha8Rng::seed_from_u64(23);
            let mut values = vec![
                0.0,
                -0.0,
                0.5,
                -0.78,
                3.0,
                1e7,
                -3e6,
                f64::NAN,
                f64::INFINITY,
            ];
            values.extend((0..300).map(|_| rng.random_range(-40.0..40.0)));
            for w in values.windows(3) {
                let eta = [L::splat(w[0]), L::splat(w[1]), L::splat(w[2])];
                let (a, b) = (Trig::of(eta), Trig::of_solo(eta));
                for i in 0..3 {
                    for (x, y) in [(a.s[i], b.s[i]), (a.c[i], b.c[i])] {
                        let (x, y) = (x.to_array(), y.to_array());
                        for l in 0..L::W {
                            assert_eq!(x[l].to_bits(), y[l].to_bits(), "{w:?} lane {l}");
                        }
                    }
                }
            }
        }
        check::<F64x4>();
        check::<F64x8>();
    }
}
