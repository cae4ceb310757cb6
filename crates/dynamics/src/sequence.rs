//! Euler-angle sequences: the rotation `R(eta)`, the rate matrix `W(eta)`, its partial derivatives
//! and its inverse, for all twelve sequences.
//!
//! Convention (docs/design.md section 1): a sequence `abc` is intrinsic, first about axis `a`, then
//! about the new `b`, then about the newest `c`, and maps body to world as
//!
//! ```text
//! R(eta) = R_a(eta3) R_b(eta2) R_c(eta1),        eta = (eta1, eta2, eta3)
//! ```
//!
//! so that for the paper's Tait-Bryan 321 sequence `zyx`, `R = Rz(psi) Ry(theta) Rx(phi)` with
//! `eta = (phi, theta, psi)` (nalgebra's `Rotation3::from_euler_angles(roll, pitch, yaw)`).
//! Body rates are `omega = W(eta) eta_dot` (paper eq. 9), with the columns (paper eq. 8)
//!
//! ```text
//! W = [ e_c,  R_c(eta1)^T e_b,  R_c(eta1)^T R_b(eta2)^T e_a ]
//! ```
//!
//! `W` does not depend on `eta3`. The middle angle carries the singularity: `det W = 0` where
//! `cos(eta2) = 0` (Tait-Bryan) or `sin(eta2) = 0` (proper Euler).

use nalgebra::{Matrix3, RealField, Vector3};
use std::fmt;
use std::str::FromStr;

use crate::error::Error;
use crate::lanes::Lane;

/// One of the twelve Euler-angle sequences, named by its axes in application order.
///
/// The default is [`EulerSequence::Zyx`], the paper's Tait-Bryan 321 (yaw, pitch, roll).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum EulerSequence {
    /// Tait-Bryan `xyz`.
    Xyz,
    /// Tait-Bryan `xzy`.
    Xzy,
    /// Tait-Bryan `yxz`.
    Yxz,
    /// Tait-Bryan `yzx`.
    Yzx,
    /// Tait-Bryan `zxy`.
    Zxy,
    /// Tait-Bryan `zyx` (321: yaw `psi`, pitch `theta`, roll `phi`), the paper's sequence.
    #[default]
    Zyx,
    /// Proper Euler `xyx`.
    Xyx,
    /// Proper Euler `xzx`.
    Xzx,
    /// Proper Euler `yxy`.
    Yxy,
    /// Proper Euler `yzy`.
    Yzy,
    /// Proper Euler `zxz`.
    Zxz,
    /// Proper Euler `zyz`.
    Zyz,
}

/// Sines and cosines of the three angles, computed once per state: of one state (`f64`, the
/// reference), or in the fast rollout kernels of one state per vector lane.
#[derive(Clone, Copy, Debug)]
pub struct Trig<T = f64> {
    /// `cos(eta_i)`.
    pub c: [T; 3],
    /// `sin(eta_i)`.
    pub s: [T; 3],
}

impl Trig {
    /// Evaluates the sines and cosines of `eta` (the C library's `sin` and `cos`).
    #[inline]
    pub fn new(eta: &Vector3<f64>) -> Self {
        Self::of([eta[0], eta[1], eta[2]])
    }
}

// The bounds sit on the (crate-private) methods: `Lane` is private to the crate.
impl<L> Trig<L> {
    /// The sines and cosines of `eta`, angle by angle, with [`Lane::sin_cos`] (the C library's
    /// on `f64`, the vectorized one on vector lanes).
    #[inline(always)]
    pub(crate) fn of(eta: [L; 3]) -> Self
    where
        L: Lane,
    {
        let (s1, c1) = eta[0].sin_cos();
        let (s2, c2) = eta[1].sin_cos();
        let (s3, c3) = eta[2].sin_cos();
        Self {
            c: [c1, c2, c3],
            s: [s1, s2, s3],
        }
    }
}

/// `R_k(t) v` (or `R_k(t)^T v` with `s` negated) for a rotation about coordinate axis `k`.
#[inline(always)]
fn rotate<T: RealField + Copy>(k: usize, c: T, s: T, v: Vector3<T>) -> Vector3<T> {
    let i = (k + 1) % 3;
    let j = (k + 2) % 3;
    let mut out = v;
    out[i] = c * v[i] - s * v[j];
    out[j] = s * v[i] + c * v[j];
    out
}

#[inline(always)]
fn unit<T: RealField + Copy>(k: usize) -> Vector3<T> {
    let mut e = Vector3::zeros();
    e[k] = T::one();
    e
}

impl EulerSequence {
    /// All twelve sequences: the six Tait-Bryan, then the six proper Euler.
    pub const ALL: [EulerSequence; 12] = [
        Self::Xyz,
        Self::Xzy,
        Self::Yxz,
        Self::Yzx,
        Self::Zxy,
        Self::Zyx,
        Self::Xyx,
        Self::Xzx,
        Self::Yxy,
        Self::Yzy,
        Self::Zxz,
        Self::Zyz,
    ];

    /// The axes `(a, b, c)` in application order, as indices 0 = x, 1 = y, 2 = z.
    pub const fn axes(self) -> [usize; 3] {
        match self {
            Self::Xyz => [0, 1, 2],
            Self::Xzy => [0, 2, 1],
            Self::Yxz => [1, 0, 2],
            Self::Yzx => [1, 2, 0],
            Self::Zxy => [2, 0, 1],
            Self::Zyx => [2, 1, 0],
            Self::Xyx => [0, 1, 0],
            Self::Xzx => [0, 2, 0],
            Self::Yxy => [1, 0, 1],
            Self::Yzy => [1, 2, 1],
            Self::Zxz => [2, 0, 2],
            Self::Zyz => [2, 1, 2],
        }
    }

    /// The lower-case name, e.g. `"zyx"`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Xyz => "xyz",
            Self::Xzy => "xzy",
            Self::Yxz => "yxz",
            Self::Yzx => "yzx",
            Self::Zxy => "zxy",
            Self::Zyx => "zyx",
            Self::Xyx => "xyx",
            Self::Xzx => "xzx",
            Self::Yxy => "yxy",
            Self::Yzy => "yzy",
            Self::Zxz => "zxz",
            Self::Zyz => "zyz",
        }
    }

    /// `true` for the six proper Euler sequences (first and last axis equal).
    pub const fn is_proper(self) -> bool {
        let [a, _, c] = self.axes();
        a == c
    }

    /// The rotation body -> world, `R(eta) = R_a(eta3) R_b(eta2) R_c(eta1)`.
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use fastrotor_dynamics::EulerSequence;
    /// use nalgebra::{Rotation3, Vector3};
    /// let eta = Vector3::new(0.1, -0.2, 0.3); // (roll, pitch, yaw)
    /// let r = EulerSequence::Zyx.rotation(&eta);
    /// let expected = Rotation3::from_euler_angles(0.1, -0.2, 0.3);
    /// assert_relative_eq!(r, *expected.matrix(), epsilon = 1e-15);
    /// ```
    pub fn rotation(self, eta: &Vector3<f64>) -> Matrix3<f64> {
        self.rotation_trig(&Trig::new(eta))
    }

    /// [`EulerSequence::rotation`] from precomputed sines and cosines (of `f64` angles, or of
    /// any real scalar: the dual numbers of [`crate::jacobian`]).
    #[inline]
    pub fn rotation_trig<T: RealField + Copy>(self, t: &Trig<T>) -> Matrix3<T> {
        let [a, b, c] = self.axes();
        let col = |k: usize| {
            let v = rotate(c, t.c[0], t.s[0], unit(k));
            let v = rotate(b, t.c[1], t.s[1], v);
            rotate(a, t.c[2], t.s[2], v)
        };
        Matrix3::from_columns(&[col(0), col(1), col(2)])
    }

    /// The rate matrix `W(eta)` of paper eq. 8, `omega = W eta_dot` (eq. 9).
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use fastrotor_dynamics::EulerSequence;
    /// use nalgebra::{Matrix3, Vector3};
    /// let (phi, theta) = (0.3_f64, -0.4_f64);
    /// let w = EulerSequence::Zyx.w_matrix(&Vector3::new(phi, theta, 1.0));
    /// let expected = Matrix3::new(
    ///     1.0, 0.0, -theta.sin(),
    ///     0.0, phi.cos(), phi.sin() * theta.cos(),
    ///     0.0, -phi.sin(), phi.cos() * theta.cos(),
    /// );
    /// assert_relative_eq!(w, expected, epsilon = 1e-15);
    /// ```
    pub fn w_matrix(self, eta: &Vector3<f64>) -> Matrix3<f64> {
        self.w_matrix_trig(&Trig::new(eta))
    }

    /// The three columns of `W` (before assembling), shared by `W` and its partials.
    #[inline(always)]
    fn w_columns<T: RealField + Copy>(self, t: &Trig<T>) -> [Vector3<T>; 3] {
        let [a, b, c] = self.axes();
        let col1 = unit(c);
        // R_c(eta1)^T e_b
        let col2 = rotate(c, t.c[0], -t.s[0], unit(b));
        // R_c(eta1)^T R_b(eta2)^T e_a
        let col3 = rotate(c, t.c[0], -t.s[0], rotate(b, t.c[1], -t.s[1], unit(a)));
        [col1, col2, col3]
    }

    /// [`EulerSequence::w_matrix`] from precomputed sines and cosines (any real scalar).
    #[inline]
    pub fn w_matrix_trig<T: RealField + Copy>(self, t: &Trig<T>) -> Matrix3<T> {
        Matrix3::from_columns(&self.w_columns(t))
    }

    /// The partial derivatives `dW/d eta_k`, k = 1, 2, 3 (the third is always zero).
    ///
    /// With `d/dt R_k(t)^T = -S(e_k) R_k(t)^T`:
    /// `dW/d eta1 = [0, -e_c x w2, -e_c x w3]`, `dW/d eta2 = [0, 0, R_c^T (-e_b x R_b^T e_a)]`.
    pub fn w_partials(self, eta: &Vector3<f64>) -> [Matrix3<f64>; 3] {
        self.w_partials_trig(&Trig::new(eta))
    }

    /// [`EulerSequence::w_partials`] from precomputed sines and cosines (any real scalar).
    #[inline]
    pub fn w_partials_trig<T: RealField + Copy>(self, t: &Trig<T>) -> [Matrix3<T>; 3] {
        let [a, b, c] = self.axes();
        let [_, col2, col3] = self.w_columns(t);
        let e_c: Vector3<T> = unit(c);
        let e_b: Vector3<T> = unit(b);
        let z = Vector3::zeros();
        let d1 = Matrix3::from_columns(&[z, -e_c.cross(&col2), -e_c.cross(&col3)]);
        let rb_t_ea = rotate(b, t.c[1], -t.s[1], unit(a));
        let d2col3 = rotate(c, t.c[0], -t.s[0], -e_b.cross(&rb_t_ea));
        let d2 = Matrix3::from_columns(&[z, z, d2col3]);
        [d1, d2, Matrix3::zeros()]
    }

    /// `W(eta)^-1` (paper eq. 10), or `None` where `W` is singular.
    pub fn w_inverse(self, eta: &Vector3<f64>) -> Option<Matrix3<f64>> {
        self.w_matrix(eta).try_inverse()
    }

    /// The signed singularity measure of the middle angle: `cos(eta2)` for Tait-Bryan sequences,
    /// `sin(eta2)` for proper Euler sequences. `W` is singular exactly where it is zero, and
    /// `|det W| = |singularity_measure|`.
    #[inline]
    pub fn singularity_measure(self, eta2: f64) -> f64 {
        if self.is_proper() {
            eta2.sin()
        } else {
            eta2.cos()
        }
    }

    /// The distance (rad) of the middle angle `eta[1]` from its nearest singular value
    /// (`pi/2 + n pi` for Tait-Bryan, `n pi` for proper Euler), in `[0, pi/2]`.
    ///
    /// ```
    /// use fastrotor_dynamics::EulerSequence;
    /// use nalgebra::Vector3;
    /// let d = EulerSequence::Zyx.singularity_distance(&Vector3::new(0.0, 1.5, 0.0));
    /// assert!((d - (std::f64::consts::FRAC_PI_2 - 1.5)).abs() < 1e-12);
    /// ```
    #[inline]
    pub fn singularity_distance(self, eta: &Vector3<f64>) -> f64 {
        self.singularity_measure(eta[1]).abs().min(1.0).asin()
    }
}

impl fmt::Display for EulerSequence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for EulerSequence {
    type Err = Error;

    /// Parses a lower- or upper-case name such as `"zyx"`; `"321"` and `"123"` are accepted as
    /// aliases of `zyx` and `xyz`.
    fn from_str(s: &str) -> Result<Self, Error> {
        let lower = s.to_ascii_lowercase();
        let key = match lower.as_str() {
            "321" => "zyx",
            "123" => "xyz",
            other => other,
        };
        Self::ALL
            .iter()
            .copied()
            .find(|q| q.name() == key)
            .ok_or_else(|| {
                Error::invalid(
                    "sequence",
                    "one of xyz, xzy, yxz, yzx, zxy, zyx, xyx, xzx, yxy, yzy, zxz, zyz",
                    format!("{s:?}"),
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn skew_inv(m: &Matrix3<f64>) -> Vector3<f64> {
        Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
    }

    /// `R^T dR/dt = S(W eta_dot)` by central differences, every sequence.
    #[test]
    fn w_is_the_body_rate_matrix() {
        let eta = Vector3::new(0.3, -0.7, 1.1);
        let eta_dot = Vector3::new(0.5, -1.3, 0.8);
        let h = 1e-6;
        for seq in EulerSequence::ALL {
            let r = seq.rotation(&eta);
            let rdot = (seq.rotation(&(eta + eta_dot * h)) - seq.rotation(&(eta - eta_dot * h)))
                / (2.0 * h);
            let omega = skew_inv(&(r.transpose() * rdot));
            assert_relative_eq!(omega, seq.w_matrix(&eta) * eta_dot, epsilon = 1e-8);
        }
    }

    #[test]
    fn partials_match_finite_differences() {
        let eta = Vector3::new(-0.4, 0.9, 2.0);
        let h = 1e-6;
        for seq in EulerSequence::ALL {
            let d = seq.w_partials(&eta);
            for (k, dk) in d.iter().enumerate() {
                let mut e = Vector3::zeros();
                e[k] = h;
                let fd = (seq.w_matrix(&(eta + e)) - seq.w_matrix(&(eta - e))) / (2.0 * h);
                assert_relative_eq!(*dk, fd, epsilon = 1e-9);
            }
        }
    }

    #[test]
    fn determinant_is_the_singularity_measure() {
        let eta = Vector3::new(0.2, 0.8, -0.5);
        for seq in EulerSequence::ALL {
            let det = seq.w_matrix(&eta).determinant().abs();
            assert_relative_eq!(det, seq.singularity_measure(eta[1]).abs(), epsilon = 1e-14);
        }
    }

    /// Pins the convention: `R = R_a(eta3) R_b(eta2) R_c(eta1)` built from nalgebra's axis
    /// rotations, for every sequence, at a grid of angles covering all quadrants.
    #[test]
    fn rotation_is_the_intrinsic_product() {
        use nalgebra::{Rotation3, Unit};
        let axis = |k: usize| Unit::new_unchecked(unit(k));
        let grid = [-3.0, -1.7, -0.4, 0.0, 0.9, 2.2, 3.1];
        for seq in EulerSequence::ALL {
            let [a, b, c] = seq.axes();
            for &e1 in &grid {
                for &e2 in &grid {
                    for &e3 in &grid {
                        let expected = Rotation3::from_axis_angle(&axis(a), e3)
                            * Rotation3::from_axis_angle(&axis(b), e2)
                            * Rotation3::from_axis_angle(&axis(c), e1);
                        let r = seq.rotation(&Vector3::new(e1, e2, e3));
                        assert_relative_eq!(r, *expected.matrix(), epsilon = 1e-14);
                    }
                }
            }
        }
    }

    #[test]
    fn names_round_trip() {
        for seq in EulerSequence::ALL {
            assert_eq!(seq.name().parse::<EulerSequence>().unwrap(), seq);
            assert_eq!(
                seq.name().to_uppercase().parse::<EulerSequence>().unwrap(),
                seq
            );
        }
        assert!("zzz".parse::<EulerSequence>().is_err());
    }
}
