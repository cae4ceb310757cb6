//! Exact Jacobians by forward-mode automatic differentiation (docs/design.md section 8).
//!
//! The equations are the reference's own (`models/*.rs`, `sequence.rs`, the mixer, the effects,
//! the stage loop of `scheme.rs`), written once over a real scalar `T` and run here on the dual
//! numbers `a + b eps`, `eps^2 = 0`, of the `num-dual` crate: seeding the input `j` with
//! `eps = 1` makes every output carry its exact partial derivative with respect to input `j` in
//! its `eps` part (no truncation error; rounding only). There is no hand-derived second copy of
//! the equations, and the value part of every dual evaluation is bit for bit the `f64` result.

use num_dual::Dual64;

use crate::lanes::Lane;

/// The dual number as a vector of one lane, so that the glue written over [`Lane`] (the mixer,
/// the body torque, the sines and cosines, the stage loop) runs on it unchanged. Only the
/// arithmetic, [`Lane::splat`], [`Lane::mul_add`] and [`Lane::sin_cos`] are used by the
/// reference equations; `load`, `store` and `lt` act on the value part (the fast kernels, which
/// use them, never see a dual).
impl Lane for Dual64 {
    const W: usize = 1;
    fn supported() -> bool {
        true
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Dual64::from_re(x)
    }
    #[inline(always)]
    fn load(a: &[f64; 8]) -> Self {
        Dual64::from_re(a[0])
    }
    #[inline(always)]
    fn store(self, out: &mut [f64; 8]) {
        out[0] = self.re;
    }
    /// `self * b + c`, rounded twice in the value part as the `f64` reference.
    #[inline(always)]
    fn mul_add(self, b: Self, c: Self) -> Self {
        self * b + c
    }
    #[inline(always)]
    fn abs(self) -> Self {
        if self.re < 0.0 {
            -self
        } else {
            self
        }
    }
    #[inline(always)]
    fn lt(self, o: Self) -> u32 {
        u32::from(self.re < o.re)
    }
    /// As `f64`'s: swap and negate `(sin, cos)` by the quadrant in `shifted`'s value bits.
    #[inline(always)]
    fn quadrant(shifted: Self, s: Self, c: Self) -> (Self, Self) {
        let q = shifted.re.to_bits();
        let (sin, cos) = if q & 1 == 0 { (s, c) } else { (c, s) };
        let sin = if q & 2 != 0 { -sin } else { sin };
        let cos = if q.wrapping_add(1) & 2 != 0 { -cos } else { cos };
        (sin, cos)
    }
    /// `(sin x, cos x)` with their derivatives `(cos x, -sin x) x'` (values: the C library's).
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        (Dual64::new(s, c * self.eps), Dual64::new(c, -s * self.eps))
    }
}
