//! Lane vectors: `W` doubles that one instruction advances together (structure of arrays), and
//! the scalar `f64` as a vector of one lane.
//!
//! The glue both engines share (the mixer, the body torque, the sines and cosines of the
//! angles, the sinusoid input, the Runge-Kutta stage loop, the sample checks) is written once
//! over [`Lane`]: the reference path instantiates it with `f64`, the fast kernels with
//! [`F64x8`] (one AVX-512 register) or [`F64x4`] (one AVX2 register). On the vectors every
//! operation is one instruction once the code is inlined into a kernel compiled with the
//! matching `#[target_feature]`, and IEEE-exact per lane (no reassociation, no contraction
//! beyond the explicit [`Lane::mul_add`]), so a trajectory's result does not depend on its
//! lane, on `W` or on the instruction set. On `f64` the operations are the reference's plain
//! arithmetic: [`Lane::mul_add`] is a product then a sum, [`Lane::sin_cos`] the C library's.
//!
//! Hot code here and in the kernels is `#[inline(always)]` and avoids `std::array::from_fn` and
//! iterator adaptors: a helper left out of line is compiled without the kernel's target
//! features.
//!
//! [`vector_sin_cos`] is the vectors' sine and cosine: Cody-Waite reduction by `pi/2` in three
//! parts with fused multiply-adds, then the fdlibm kernel polynomials on `[-pi/4, pi/4]`. Its
//! error is below 2 ulp (so far below 1e-14 relative, the project's bound) for `|x| <= 2^20`;
//! lanes beyond that (or non-finite) fall back to the C library lane by lane, so a lane's result
//! never depends on the other lanes.
//!
//! The module is private to the crate: the vector types' methods are undefined behaviour on a
//! CPU without their instructions, which only the kernels check ([`Lane::supported`]).

// Hot loops index on purpose: iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]
// The AVX-512 intrinsics are stable since Rust 1.89, above the workspace's declared MSRV.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// `W` doubles advanced together (`f64`: one).
///
/// The vector types' methods are sound only on a CPU with their features (the kernels check
/// before they run; tests check [`Lane::supported`]); `f64`'s always.
pub(crate) trait Lane:
    Copy
    + Send
    + Sync
    + std::fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + 'static
{
    /// Number of lanes.
    const W: usize;
    /// Whether this CPU has the instructions.
    fn supported() -> bool;
    /// Every lane `x`.
    fn splat(x: f64) -> Self;
    /// Lanes `a[0..W]`.
    fn load(a: &[f64; 8]) -> Self;
    /// The lanes in `out[0..W]` (the rest of `out` is left alone).
    fn store(self, out: &mut [f64; 8]);
    /// `self * b + c`: with one rounding on the vectors (a fused multiply-add), with two on
    /// `f64` (the reference's `a * b + c`).
    fn mul_add(self, b: Self, c: Self) -> Self;
    /// `|x|` per lane.
    fn abs(self) -> Self;
    /// `sqrt(x)` per lane (correctly rounded: the same bits on every lane type).
    fn sqrt(self) -> Self;
    /// `x.clamp(lo, hi)` per lane for `lo <= hi` and no NaN (as `f64::clamp` there).
    fn clamp(self, lo: Self, hi: Self) -> Self;
    /// Bit `l` set where lane `l` of `self` is `< o` (false for NaN).
    fn lt(self, o: Self) -> u32;
    /// The quadrant rotation of [`vector_sin_cos`]: with `k` the integer in the low mantissa
    /// bits of `shifted`, `(sin, cos)` of `x = r + k pi/2` from `(s, c) = (sin r, cos r)`.
    fn quadrant(shifted: Self, s: Self, c: Self) -> (Self, Self);

    /// `(sin x, cos x)` per lane: [`vector_sin_cos`] (< 2 ulp), the C library's on `f64`.
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        vector_sin_cos(self)
    }

    /// Lanes from a function of the lane index.
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        let mut a = [0.0; 8];
        for (l, x) in a.iter_mut().enumerate().take(Self::W) {
            *x = f(l);
        }
        Self::load(&a)
    }

    /// The lanes as an array (`[..W]` meaningful).
    #[inline(always)]
    fn to_array(self) -> [f64; 8] {
        let mut a = [0.0; 8];
        self.store(&mut a);
        a
    }
}

/// Moves between the lanes of a vector of at least 4 (the kernels' [`F64x4`], [`F64x8`]).
pub(crate) trait Shuffle: Lane {
    /// Lane 0 of `a`, `b` and `c` in lanes 0, 1 and 2 (the other lanes: lane 0 of `c`).
    fn gather3(a: Self, b: Self, c: Self) -> Self;
    /// Every lane: lane `l` of `self` (`l < W`).
    fn broadcast(self, l: usize) -> Self;

    /// The bitwise or of the lanes' bits (one vector instruction on [`F64x8`] and [`F64x4`]).
    #[inline(always)]
    fn or_bits(self, o: Self) -> Self {
        let (a, b) = (self.to_array(), o.to_array());
        Self::from_fn(|l| f64::from_bits(a[l].to_bits() | b[l].to_bits()))
    }

    /// Four vectors from `W` rows of four (rows `W..` unread): lane `l` of vector `i` is
    /// `rows[l][i]`, a transpose (an in-register 8 x 4 one on [`F64x8`], no trip through the
    /// stack). Pure data movement: the same bits however it is done.
    #[inline(always)]
    fn from_rows4(rows: [&[f64; 4]; 8]) -> [Self; 4] {
        let mut cols = [[0.0; 8]; 4];
        for l in 0..Self::W {
            for i in 0..4 {
                cols[i][l] = rows[l][i];
            }
        }
        [
            Self::load(&cols[0]),
            Self::load(&cols[1]),
            Self::load(&cols[2]),
            Self::load(&cols[3]),
        ]
    }

    /// `*dst = *src`, one cache line, by a streaming (non-temporal) store where the CPU has one
    /// (`rollout/stream.rs`): it writes the line without reading it first, and `dst` must
    /// start a 64-byte line (checked).
    #[inline(always)]
    fn stream_line(src: &[f64; 8], dst: &mut [f64; 8]) {
        *dst = *src;
    }

    /// The inverse for twelve: `out[at[l] + i] = q[i]`'s lane `l`, for each lane `l < W` and
    /// `i < 12` (each lane's twelve values one row; an in-register 8 x 12 transpose and two
    /// stores a row on [`F64x8`]). Panics if a row does not fit in `out`.
    #[inline(always)]
    fn to_rows12(q: &[Self; 12], out: &mut [f64], at: &[usize; 8]) {
        let mut cols = [[0.0; 8]; 12];
        for i in 0..12 {
            q[i].store(&mut cols[i]);
        }
        for l in 0..Self::W {
            let row = &mut out[at[l]..at[l] + 12];
            for i in 0..12 {
                row[i] = cols[i][l];
            }
        }
    }
}

/// Orders every streaming store ([`Shuffle::stream_line`]) before the stores that follow it: a
/// store fence, whatever the lane type (SSE, which it needs, is baseline on x86_64).
#[inline]
pub(crate) fn store_fence() {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a fence has no operands.
    unsafe {
        std::arch::x86_64::_mm_sfence();
    }
}

/// Bits `0..W` set.
#[inline(always)]
pub(crate) fn all_lanes<L: Lane>() -> u32 {
    (1u32 << L::W) - 1
}

/// The scalar reference: one lane, the plain IEEE operations of `f64`.
impl Lane for f64 {
    const W: usize = 1;
    fn supported() -> bool {
        true
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn load(a: &[f64; 8]) -> Self {
        a[0]
    }
    #[inline(always)]
    fn store(self, out: &mut [f64; 8]) {
        out[0] = self;
    }
    /// `self * b + c`, rounded twice (as the reference writes it).
    #[inline(always)]
    fn mul_add(self, b: Self, c: Self) -> Self {
        self * b + c
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn clamp(self, lo: Self, hi: Self) -> Self {
        f64::clamp(self, lo, hi)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> u32 {
        u32::from(self < o)
    }
    #[inline(always)]
    fn quadrant(shifted: Self, s: Self, c: Self) -> (Self, Self) {
        let q = shifted.to_bits();
        let (sin, cos) = if q & 1 == 0 { (s, c) } else { (c, s) };
        let sin_flip = (q & 2) << 62;
        let cos_flip = (q.wrapping_add(1) & 2) << 62;
        (
            f64::from_bits(sin.to_bits() ^ sin_flip),
            f64::from_bits(cos.to_bits() ^ cos_flip),
        )
    }
    /// The C library's `sin` and `cos`.
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
}

/// A CPU feature's `#[target_feature]` name and its run-time test.
#[cfg(target_arch = "x86_64")]
pub(crate) type Feature = (&'static str, fn() -> bool);

/// The [`Feature`]s of a list of `#[target_feature]` names.
#[cfg(target_arch = "x86_64")]
macro_rules! features {
    ($($f:tt),+) => {
        [$(($f, (|| std::arch::is_x86_feature_detected!($f)) as fn() -> bool)),+]
    };
}

/// Every feature the functions compiled for [`F64x8`] enable: each such function's
/// `#[target_feature]` enables exactly these, in this order, comma-separated (a test reads the
/// sources), and [`F64x8::supported`] tests each of them, so that no kernel runs on a CPU that
/// lacks an instruction it was compiled with (an AVX-512F CPU without DQ or VL, say).
#[cfg(target_arch = "x86_64")]
pub(crate) const AVX512_FEATURES: [Feature; 9] =
    features!("avx512f", "avx512dq", "avx512vl", "avx2", "avx", "fma", "bmi1", "bmi2", "popcnt");

/// As [`AVX512_FEATURES`] for [`F64x4`].
#[cfg(target_arch = "x86_64")]
pub(crate) const AVX2_FEATURES: [Feature; 6] =
    features!("avx2", "avx", "fma", "bmi1", "bmi2", "popcnt");

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Lane, Shuffle, AVX2_FEATURES, AVX512_FEATURES};
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// `to_rows12`'s bounds, checked before its unaligned stores: each lane's row of 12 starting
    /// at `at[l]` lies inside `out`.
    #[inline(always)]
    fn check_rows12(out: &[f64], at: &[usize]) {
        for (l, &a) in at.iter().enumerate() {
            assert!(a + 12 <= out.len(), "row {l} past the end of the output");
        }
    }

    /// `stream_line`'s alignment, checked before its aligned streaming stores.
    #[inline(always)]
    fn check_line(dst: &[f64; 8]) {
        assert!(
            (dst.as_ptr() as usize).is_multiple_of(64),
            "a streamed line must start a 64-byte line"
        );
    }

    /// 8 doubles in one AVX-512 register.
    #[derive(Clone, Copy, Debug)]
    #[repr(transparent)]
    pub(crate) struct F64x8(__m512d);

    /// 4 doubles in one AVX2 register.
    #[derive(Clone, Copy, Debug)]
    #[repr(transparent)]
    pub(crate) struct F64x4(__m256d);

    // SAFETY (every `unsafe` block below): the intrinsics need AVX-512F (`F64x8`) or AVX2 + FMA
    // (`F64x4`); values of these types are only operated on in kernels that checked the CPU
    // (see `Lane`), and the loads and stores stay within the `[f64; 8]` they are given.
    macro_rules! ops {
        ($t:ident, $add:ident, $sub:ident, $mul:ident, $div:ident) => {
            impl Add for $t {
                type Output = Self;
                #[inline(always)]
                fn add(self, o: Self) -> Self {
                    unsafe { Self($add(self.0, o.0)) }
                }
            }
            impl Sub for $t {
                type Output = Self;
                #[inline(always)]
                fn sub(self, o: Self) -> Self {
                    unsafe { Self($sub(self.0, o.0)) }
                }
            }
            impl Mul for $t {
                type Output = Self;
                #[inline(always)]
                fn mul(self, o: Self) -> Self {
                    unsafe { Self($mul(self.0, o.0)) }
                }
            }
            impl Div for $t {
                type Output = Self;
                #[inline(always)]
                fn div(self, o: Self) -> Self {
                    unsafe { Self($div(self.0, o.0)) }
                }
            }
        };
    }
    ops!(
        F64x8,
        _mm512_add_pd,
        _mm512_sub_pd,
        _mm512_mul_pd,
        _mm512_div_pd
    );
    ops!(
        F64x4,
        _mm256_add_pd,
        _mm256_sub_pd,
        _mm256_mul_pd,
        _mm256_div_pd
    );

    impl Neg for F64x8 {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            unsafe {
                let sign = _mm512_set1_epi64(i64::MIN);
                Self(_mm512_castsi512_pd(_mm512_xor_si512(
                    _mm512_castpd_si512(self.0),
                    sign,
                )))
            }
        }
    }

    impl Neg for F64x4 {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            unsafe { Self(_mm256_xor_pd(self.0, _mm256_set1_pd(-0.0))) }
        }
    }

    impl Lane for F64x8 {
        const W: usize = 8;
        fn supported() -> bool {
            AVX512_FEATURES.iter().all(|(_, detected)| detected())
        }
        #[inline(always)]
        fn splat(x: f64) -> Self {
            unsafe { Self(_mm512_set1_pd(x)) }
        }
        #[inline(always)]
        fn load(a: &[f64; 8]) -> Self {
            unsafe { Self(_mm512_loadu_pd(a.as_ptr())) }
        }
        #[inline(always)]
        fn store(self, out: &mut [f64; 8]) {
            unsafe { _mm512_storeu_pd(out.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn mul_add(self, b: Self, c: Self) -> Self {
            unsafe { Self(_mm512_fmadd_pd(self.0, b.0, c.0)) }
        }
        #[inline(always)]
        fn abs(self) -> Self {
            unsafe { Self(_mm512_abs_pd(self.0)) }
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            unsafe { Self(_mm512_sqrt_pd(self.0)) }
        }
        #[inline(always)]
        fn clamp(self, lo: Self, hi: Self) -> Self {
            unsafe { Self(_mm512_min_pd(_mm512_max_pd(self.0, lo.0), hi.0)) }
        }
        #[inline(always)]
        fn lt(self, o: Self) -> u32 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_LT_OQ>(self.0, o.0) as u32 }
        }
        #[inline(always)]
        fn quadrant(shifted: Self, s: Self, c: Self) -> (Self, Self) {
            unsafe {
                let q = _mm512_castpd_si512(shifted.0);
                let odd = _mm512_test_epi64_mask(q, _mm512_set1_epi64(1));
                let sin = _mm512_mask_blend_pd(odd, s.0, c.0);
                let cos = _mm512_mask_blend_pd(odd, c.0, s.0);
                let two = _mm512_set1_epi64(2);
                let sin_flip = _mm512_slli_epi64::<62>(_mm512_and_si512(q, two));
                let q1 = _mm512_add_epi64(q, _mm512_set1_epi64(1));
                let cos_flip = _mm512_slli_epi64::<62>(_mm512_and_si512(q1, two));
                let flip = |v: __m512d, f: __m512i| {
                    _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(v), f))
                };
                (Self(flip(sin, sin_flip)), Self(flip(cos, cos_flip)))
            }
        }
    }

    impl Shuffle for F64x8 {
        #[inline(always)]
        fn or_bits(self, o: Self) -> Self {
            // (`_mm512_or_pd` is AVX-512DQ; the integer or is AVX-512F.)
            unsafe {
                Self(_mm512_castsi512_pd(_mm512_or_si512(
                    _mm512_castpd_si512(self.0),
                    _mm512_castpd_si512(o.0),
                )))
            }
        }
        #[inline(always)]
        fn gather3(a: Self, b: Self, c: Self) -> Self {
            unsafe {
                let ab = _mm512_mask_blend_pd(0b0000_0010, a.0, b.0);
                Self(_mm512_mask_blend_pd(0b1111_1100, ab, c.0))
            }
        }
        #[inline(always)]
        fn broadcast(self, l: usize) -> Self {
            unsafe { Self(_mm512_permutexvar_pd(_mm512_set1_epi64(l as i64), self.0)) }
        }
        #[inline(always)]
        fn from_rows4(rows: [&[f64; 4]; 8]) -> [Self; 4] {
            unsafe {
                let row = |l: usize| _mm256_loadu_pd(rows[l].as_ptr());
                let pair = |a: usize, b: usize| {
                    _mm512_insertf64x4::<1>(_mm512_castpd256_pd512(row(a)), row(b))
                };
                // a_k = rows k and k + 4: unpacking pairs gives (k, k + 1) of rotors 0 / 2
                // (lo) and 1 / 3 (hi), then PAIRS_LO / PAIRS_HI join them.
                let (a0, a1, a2, a3) = (pair(0, 4), pair(1, 5), pair(2, 6), pair(3, 7));
                let (t0, t1) = (_mm512_unpacklo_pd(a0, a1), _mm512_unpackhi_pd(a0, a1));
                let (t2, t3) = (_mm512_unpacklo_pd(a2, a3), _mm512_unpackhi_pd(a2, a3));
                let (lo, hi) = (pairs_lo(), pairs_hi());
                [
                    Self(_mm512_permutex2var_pd(t0, lo, t2)),
                    Self(_mm512_permutex2var_pd(t1, lo, t3)),
                    Self(_mm512_permutex2var_pd(t0, hi, t2)),
                    Self(_mm512_permutex2var_pd(t1, hi, t3)),
                ]
            }
        }
        #[inline(always)]
        fn stream_line(src: &[f64; 8], dst: &mut [f64; 8]) {
            check_line(dst);
            // SAFETY: `dst` is a 64-byte line (checked), `src` eight doubles.
            unsafe { _mm512_stream_pd(dst.as_mut_ptr(), _mm512_loadu_pd(src.as_ptr())) }
        }
        #[inline(always)]
        fn to_rows12(q: &[Self; 12], out: &mut [f64], at: &[usize; 8]) {
            check_rows12(out, &at[..8]);
            unsafe {
                let (lo, hi) = (pairs_lo(), pairs_hi());
                let unpack = |a: usize, b: usize| {
                    (
                        _mm512_unpacklo_pd(q[a].0, q[b].0),
                        _mm512_unpackhi_pd(q[a].0, q[b].0),
                    )
                };
                // Components 0..8: v_k, w_k hold lanes k | k + 4 of components 0..4 and
                // 4..8 (256-bit halves); their halves joined make the rows.
                let (u0, u1) = unpack(0, 1);
                let (u2, u3) = unpack(2, 3);
                let (u4, u5) = unpack(4, 5);
                let (u6, u7) = unpack(6, 7);
                // The pairs (a, c) and (b, d) of unpacked components joined by their low and
                // high 256-bit halves: lanes k | k + 4 of four components.
                let join = |a, b, c, d| {
                    [
                        _mm512_permutex2var_pd(a, lo, c),
                        _mm512_permutex2var_pd(b, lo, d),
                        _mm512_permutex2var_pd(a, hi, c),
                        _mm512_permutex2var_pd(b, hi, d),
                    ]
                };
                let (v, w) = (join(u0, u1, u2, u3), join(u4, u5, u6, u7));
                // Components 8..12: x_k holds lanes k | k + 4 of them.
                let (u8, u9) = unpack(8, 9);
                let (u10, u11) = unpack(10, 11);
                let x = join(u8, u9, u10, u11);
                let ptr = out.as_mut_ptr();
                for k in 0..4 {
                    let (first, second) = (k, k + 4);
                    let row_lo = _mm512_shuffle_f64x2::<0x44>(v[k], w[k]);
                    let row_hi = _mm512_shuffle_f64x2::<0xEE>(v[k], w[k]);
                    _mm512_storeu_pd(ptr.add(at[first]), row_lo);
                    _mm512_storeu_pd(ptr.add(at[second]), row_hi);
                    _mm256_storeu_pd(ptr.add(at[first] + 8), _mm512_castpd512_pd256(x[k]));
                    _mm256_storeu_pd(ptr.add(at[second] + 8), _mm512_extractf64x4_pd::<1>(x[k]));
                }
            }
        }
    }

    /// Of two vectors `a`, `b` each holding pairs `(a_j, a_j')` in 128-bit lanes: elements
    /// 0, 1 of `a`, 0, 1 of `b`, 4, 5 of `a`, 4, 5 of `b` (`_mm512_permutex2var_pd` indices).
    #[inline(always)]
    unsafe fn pairs_lo() -> __m512i {
        unsafe { _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13) }
    }

    /// As [`pairs_lo`], elements 2, 3 and 6, 7.
    #[inline(always)]
    unsafe fn pairs_hi() -> __m512i {
        unsafe { _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15) }
    }

    impl Lane for F64x4 {
        const W: usize = 4;
        fn supported() -> bool {
            AVX2_FEATURES.iter().all(|(_, detected)| detected())
        }
        #[inline(always)]
        fn splat(x: f64) -> Self {
            unsafe { Self(_mm256_set1_pd(x)) }
        }
        #[inline(always)]
        fn load(a: &[f64; 8]) -> Self {
            unsafe { Self(_mm256_loadu_pd(a.as_ptr())) }
        }
        #[inline(always)]
        fn store(self, out: &mut [f64; 8]) {
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn mul_add(self, b: Self, c: Self) -> Self {
            unsafe { Self(_mm256_fmadd_pd(self.0, b.0, c.0)) }
        }
        #[inline(always)]
        fn abs(self) -> Self {
            unsafe { Self(_mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0)) }
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            unsafe { Self(_mm256_sqrt_pd(self.0)) }
        }
        #[inline(always)]
        fn clamp(self, lo: Self, hi: Self) -> Self {
            unsafe { Self(_mm256_min_pd(_mm256_max_pd(self.0, lo.0), hi.0)) }
        }
        #[inline(always)]
        fn lt(self, o: Self) -> u32 {
            unsafe { _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0)) as u32 }
        }
        #[inline(always)]
        fn quadrant(shifted: Self, s: Self, c: Self) -> (Self, Self) {
            unsafe {
                let q = _mm256_castpd_si256(shifted.0);
                let one = _mm256_set1_epi64x(1);
                let odd = _mm256_castsi256_pd(_mm256_cmpeq_epi64(_mm256_and_si256(q, one), one));
                let sin = _mm256_blendv_pd(s.0, c.0, odd);
                let cos = _mm256_blendv_pd(c.0, s.0, odd);
                let two = _mm256_set1_epi64x(2);
                let sin_flip = _mm256_slli_epi64::<62>(_mm256_and_si256(q, two));
                let q1 = _mm256_add_epi64(q, one);
                let cos_flip = _mm256_slli_epi64::<62>(_mm256_and_si256(q1, two));
                let flip = |v: __m256d, f: __m256i| {
                    _mm256_castsi256_pd(_mm256_xor_si256(_mm256_castpd_si256(v), f))
                };
                (Self(flip(sin, sin_flip)), Self(flip(cos, cos_flip)))
            }
        }
    }

    impl Shuffle for F64x4 {
        #[inline(always)]
        fn or_bits(self, o: Self) -> Self {
            unsafe { Self(_mm256_or_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn gather3(a: Self, b: Self, c: Self) -> Self {
            unsafe {
                let ab = _mm256_blend_pd::<0b0010>(a.0, b.0);
                Self(_mm256_blend_pd::<0b1100>(ab, c.0))
            }
        }
        #[inline(always)]
        fn broadcast(self, l: usize) -> Self {
            unsafe {
                Self(match l {
                    0 => _mm256_permute4x64_pd::<0x00>(self.0),
                    1 => _mm256_permute4x64_pd::<0x55>(self.0),
                    2 => _mm256_permute4x64_pd::<0xAA>(self.0),
                    _ => _mm256_permute4x64_pd::<0xFF>(self.0),
                })
            }
        }
        #[inline(always)]
        fn from_rows4(rows: [&[f64; 4]; 8]) -> [Self; 4] {
            unsafe {
                let row = |l: usize| _mm256_loadu_pd(rows[l].as_ptr());
                let [a, b, c, d] = transpose4([row(0), row(1), row(2), row(3)]);
                [Self(a), Self(b), Self(c), Self(d)]
            }
        }
        #[inline(always)]
        fn stream_line(src: &[f64; 8], dst: &mut [f64; 8]) {
            check_line(dst);
            // SAFETY: `dst` is a 64-byte line (checked), so both halves are 32-byte aligned.
            unsafe {
                let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
                _mm256_stream_pd(d, _mm256_loadu_pd(s));
                _mm256_stream_pd(d.add(4), _mm256_loadu_pd(s.add(4)));
            }
        }
        #[inline(always)]
        fn to_rows12(q: &[Self; 12], out: &mut [f64], at: &[usize; 8]) {
            check_rows12(out, &at[..4]);
            unsafe {
                let ptr = out.as_mut_ptr();
                for c in [0, 4, 8] {
                    let rows = transpose4([q[c].0, q[c + 1].0, q[c + 2].0, q[c + 3].0]);
                    for l in 0..4 {
                        _mm256_storeu_pd(ptr.add(at[l] + c), rows[l]);
                    }
                }
            }
        }
    }

    /// The 4 x 4 transpose: lane `j` of result `i` is lane `i` of `v[j]`.
    #[inline(always)]
    unsafe fn transpose4(v: [__m256d; 4]) -> [__m256d; 4] {
        unsafe {
            let (t0, t1) = (
                _mm256_unpacklo_pd(v[0], v[1]),
                _mm256_unpackhi_pd(v[0], v[1]),
            );
            let (t2, t3) = (
                _mm256_unpacklo_pd(v[2], v[3]),
                _mm256_unpackhi_pd(v[2], v[3]),
            );
            [
                _mm256_permute2f128_pd::<0x20>(t0, t2),
                _mm256_permute2f128_pd::<0x20>(t1, t3),
                _mm256_permute2f128_pd::<0x31>(t0, t2),
                _mm256_permute2f128_pd::<0x31>(t1, t3),
            ]
        }
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{F64x4, F64x8};

/// Lanes at or below this magnitude take the polynomial path of [`vector_sin_cos`].
pub(crate) const SIN_COS_LIMIT: f64 = 1_048_576.0;

// pi/2 = P1 + P2 + P3 (+ 5.6e-50): three doubles, so that `x - k pi/2` stays exact to
// far below an ulp of the reduced argument for |k| < 2^21.
const P1: f64 = std::f64::consts::FRAC_PI_2;
const P2: f64 = 6.123233995736766e-17;
const P3: f64 = -1.4973849048591698e-33;
const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
// 1.5 * 2^52: adding it rounds to the nearest integer and leaves that integer in the low
// mantissa bits.
const ROUND: f64 = 6_755_399_441_055_744.0;

// fdlibm __kernel_sin / __kernel_cos minimax coefficients on [-pi/4, pi/4], as published.
#[allow(clippy::excessive_precision)]
const S1: f64 = -1.666_666_666_666_663_243_48e-1;
#[allow(clippy::excessive_precision)]
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
#[allow(clippy::excessive_precision)]
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
#[allow(clippy::excessive_precision)]
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
#[allow(clippy::excessive_precision)]
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
#[allow(clippy::excessive_precision)]
const S6: f64 = 1.589_690_995_211_550_102_21e-10;
#[allow(clippy::excessive_precision)]
const C1: f64 = 4.166_666_666_666_660_190_37e-2;
#[allow(clippy::excessive_precision)]
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
#[allow(clippy::excessive_precision)]
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
#[allow(clippy::excessive_precision)]
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
#[allow(clippy::excessive_precision)]
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
#[allow(clippy::excessive_precision)]
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `(sin x, cos x)` per lane, within 2 ulp for `|x| <= 2^20` (C library beyond).
///
/// ```text
/// k = round(x 2/pi),  r = ((x - k P1) - k P2) - k P3        (three fused multiply-adds;
///                                                             r = x when every |x| < 0.785)
/// sin r = r + r^3 (S1 + z S2 + ... + z^5 S6),               z = r^2 (Estrin's scheme)
/// cos r = 1 - z/2 + z^2 (C1 + z C2 + ... + z^5 C6)          (fdlibm's compensated form)
/// (sin x, cos x) = (sin r, cos r) rotated by the quadrant k mod 4
/// ```
#[inline(always)]
pub(crate) fn vector_sin_cos<L: Lane>(x: L) -> (L, L) {
    let ax = x.abs();
    if ax.lt(L::splat(SMALL)) == all_lanes::<L>() {
        // Every lane has k = 0: r = x + 0 exactly (as `x - 0 P1` below turns -0 into +0) and
        // no quadrant rotation, so this shortcut gives the same bits as the general path, with
        // a shorter dependency chain.
        return kernels(x + L::splat(0.0));
    }
    let small = ax.lt(L::splat(SIN_COS_LIMIT * (1.0 + f64::EPSILON)));
    let shifted = x.mul_add(L::splat(FRAC_2_PI), L::splat(ROUND));
    let nk = L::splat(ROUND) - shifted;
    let r = nk.mul_add(L::splat(P1), x);
    let r = nk.mul_add(L::splat(P2), r);
    let r = nk.mul_add(L::splat(P3), r);
    let (s, c) = kernels(r);
    let (sin, cos) = L::quadrant(shifted, s, c);
    if small != all_lanes::<L>() {
        return libm_lanes(x, sin, cos, small);
    }
    (sin, cos)
}

/// Below this `|x|`, `round(x 2/pi) = 0` (`0.785 * 2/pi = 0.49977`).
const SMALL: f64 = 0.785;

/// `(sin r, cos r)` on `[-pi/4, pi/4]` (Estrin's scheme: shorter dependency chains than
/// Horner's; a single trajectory is bound by latency).
#[inline(always)]
fn kernels<L: Lane>(r: L) -> (L, L) {
    let z = r * r;
    let z2 = z * z;
    let z4 = z2 * z2;
    // sin: r + r z (S1 + z S2 + z^2 (S3 + z S4) + z^4 (S5 + z S6))
    let s01 = z.mul_add(L::splat(S2), L::splat(S1));
    let s23 = z.mul_add(L::splat(S4), L::splat(S3));
    let s45 = z.mul_add(L::splat(S6), L::splat(S5));
    let ps = z4.mul_add(s45, z2.mul_add(s23, s01));
    let s = (z * r).mul_add(ps, r);
    // cos: 1 - z/2 + z^2 (C1 + z C2 + z^2 (C3 + z C4) + z^4 (C5 + z C6)), compensated
    let c01 = z.mul_add(L::splat(C2), L::splat(C1));
    let c23 = z.mul_add(L::splat(C4), L::splat(C3));
    let c45 = z.mul_add(L::splat(C6), L::splat(C5));
    let pc = z4.mul_add(c45, z2.mul_add(c23, c01));
    let hz = L::splat(0.5) * z;
    let w = L::splat(1.0) - hz;
    let c = w + (((L::splat(1.0) - w) - hz) + z2 * pc);
    (s, c)
}

#[cold]
#[inline(never)]
fn libm_lanes<L: Lane>(x: L, sin: L, cos: L, small: u32) -> (L, L) {
    let (x, mut s, mut c) = (x.to_array(), sin.to_array(), cos.to_array());
    for l in 0..L::W {
        if small & (1 << l) == 0 {
            (s[l], c[l]) = x[l].sin_cos();
        }
    }
    (L::load(&s), L::load(&c))
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    /// Every `#[target_feature]` in the crate's sources enables exactly the features of
    /// [`AVX512_FEATURES`] or of [`AVX2_FEATURES`], which `supported` tests at run time: a
    /// feature added to a kernel but not to its list (so never tested) fails here.
    #[test]
    fn every_target_feature_is_one_that_supported_tests() {
        let join = |f: &[Feature]| f.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(",");
        let (avx512, avx2) = (join(&AVX512_FEATURES), join(&AVX2_FEATURES));
        let mut files = vec![std::path::PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/src"
        ))];
        let (mut seen, mut bad) = (0, Vec::new());
        while let Some(path) = files.pop() {
            if path.is_dir() {
                files.extend(std::fs::read_dir(&path).unwrap().map(|e| e.unwrap().path()));
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let needle = concat!("#[target_feature", "(enable = \"");
            for (at, _) in text.match_indices(needle) {
                let rest = &text[at + needle.len()..];
                let list = &rest[..rest.find('"').unwrap()];
                seen += 1;
                if list != avx512 && list != avx2 {
                    bad.push(format!("{}: {list}", path.display()));
                }
            }
        }
        assert!(seen >= 16, "found only {seen} #[target_feature]s");
        assert!(bad.is_empty(), "features no `supported` tests: {bad:?}");
        // And the vector types ask for all of theirs.
        let all = |f: &[Feature]| f.iter().all(|(_, d)| d());
        assert_eq!(F64x8::supported(), all(&AVX512_FEATURES));
        assert_eq!(F64x4::supported(), all(&AVX2_FEATURES));
    }

    /// `from_rows4` and `to_rows12` move every value to its lane and row and nothing else: the
    /// vector types' transposes against the definitions, each value distinct (a wrong row,
    /// lane or component fails), rows at scattered offsets, the rest of `out` untouched.
    fn transposes<L: Shuffle>() {
        let rows: [[f64; 4]; 8] =
            std::array::from_fn(|l| std::array::from_fn(|i| (10 * l + i) as f64));
        let got = L::from_rows4(std::array::from_fn(|l| &rows[l]));
        for i in 0..4 {
            let a = got[i].to_array();
            for l in 0..L::W {
                assert_eq!(a[l], rows[l][i], "from_rows4 rotor {i} lane {l}");
            }
        }
        let q: [L; 12] = std::array::from_fn(|i| L::from_fn(|l| (100 * l + i) as f64 + 0.5));
        // Lanes in scrambled order, rows not adjacent.
        let at = [37, 5, 70, 20, 100, 53, 120, 85];
        let mut out = vec![-1.0; 140];
        L::to_rows12(&q, &mut out, &at);
        let mut expect = vec![-1.0; 140];
        for l in 0..L::W {
            for i in 0..12 {
                expect[at[l] + i] = (100 * l + i) as f64 + 0.5;
            }
        }
        assert_eq!(out, expect, "to_rows12 with rows at {at:?}");
    }

    #[test]
    fn transposes_move_each_value_to_its_lane() {
        if F64x8::supported() {
            transposes::<F64x8>();
        }
        if F64x4::supported() {
            transposes::<F64x4>();
        }
    }

    fn ulps(a: f64, b: f64) -> f64 {
        let scale = b.abs().max(f64::MIN_POSITIVE);
        let ulp = f64::EPSILON * 2f64.powi(scale.log2().floor() as i32);
        (a - b).abs() / ulp
    }

    fn check<L: Lane>() {
        if !L::supported() {
            return;
        }
        let mut worst = 0.0f64;
        let mut x = 1e-300f64;
        let mut xs = vec![
            0.0,
            -0.0,
            1e-310,
            std::f64::consts::FRAC_PI_4,
            SIN_COS_LIMIT,
        ];
        // Log-spaced magnitudes, both signs, plus points next to multiples of pi/2.
        while x < SIN_COS_LIMIT {
            xs.push(x);
            xs.push(-x * 1.0001);
            x *= 1.0137;
        }
        for k in 1..20000 {
            let m = k as f64 * std::f64::consts::FRAC_PI_2;
            xs.extend([
                m,
                f64::from_bits(m.to_bits() + 1),
                f64::from_bits(m.to_bits() - 1),
            ]);
        }
        for chunk in xs.chunks(L::W) {
            let mut a = [0.0; 8];
            a[..chunk.len()].copy_from_slice(chunk);
            let (s, c) = vector_sin_cos(L::load(&a));
            let (s, c) = (s.to_array(), c.to_array());
            for i in 0..chunk.len() {
                worst = worst
                    .max(ulps(s[i], a[i].sin()))
                    .max(ulps(c[i], a[i].cos()));
            }
        }
        assert!(worst <= 2.0, "worst error {worst} ulp");
    }

    fn same_bits<L: Lane>() {
        if !L::supported() {
            return;
        }
        // The small-argument shortcut and the general path agree bit for bit.
        for &x in &[0.0, -0.0, 1e-300, -0.3, 0.5, 0.78, -0.784_999] {
            let mut a = [x; 8];
            let alone = vector_sin_cos(L::load(&a));
            a[1] = 2.0; // a neighbour that forces the general path
            let mixed = vector_sin_cos(L::load(&a));
            assert_eq!(
                alone.0.to_array()[0].to_bits(),
                mixed.0.to_array()[0].to_bits(),
                "{x}"
            );
            assert_eq!(
                alone.1.to_array()[0].to_bits(),
                mixed.1.to_array()[0].to_bits(),
                "{x}"
            );
        }
    }

    #[test]
    fn the_shortcut_is_bit_identical() {
        same_bits::<F64x4>();
        same_bits::<F64x8>();
    }

    #[test]
    fn sin_cos_within_two_ulp() {
        check::<F64x4>();
        check::<F64x8>();
    }

    #[test]
    fn f64_sin_cos_is_the_c_library() {
        for &x in &[0.0, -0.3, 2.0, 1e7, f64::INFINITY] {
            let (s, c) = Lane::sin_cos(x);
            assert!(s.to_bits() == x.sin().to_bits() || (s.is_nan() && x.sin().is_nan()));
            assert!(c.to_bits() == x.cos().to_bits() || (c.is_nan() && x.cos().is_nan()));
        }
    }

    #[test]
    fn large_and_non_finite_fall_back_lane_by_lane() {
        if !F64x4::supported() {
            return;
        }
        let (s, c) = vector_sin_cos(F64x4::load(&[
            1e7,
            f64::NAN,
            f64::INFINITY,
            3.0,
            0.,
            0.,
            0.,
            0.,
        ]));
        let (s, c) = (s.to_array(), c.to_array());
        assert_eq!(s[0], 1e7f64.sin());
        assert_eq!(c[0], 1e7f64.cos());
        assert!(s[1].is_nan() && c[2].is_nan());
        // The other lanes are not affected.
        let alone = vector_sin_cos(F64x4::splat(3.0)).0.to_array();
        assert_eq!(s[3], alone[0]);
    }
}
