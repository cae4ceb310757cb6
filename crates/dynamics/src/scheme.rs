//! Fixed-step explicit Runge-Kutta schemes (docs/design.md section 4): one Butcher tableau per
//! scheme, named as Simulink's fixed-step solvers, behind one generic stepper.
//!
//! | scheme | method | stages | order |
//! |---|---|---|---|
//! | `ode1` | Euler | 1 | 1 |
//! | `ode2` | Heun | 2 | 2 |
//! | `ode3` | Bogacki-Shampine (Simulink's default fixed-step solver) | 3 | 3 |
//! | `ode4` | classic Runge-Kutta | 4 | 4 |
//! | `ode5` | Dormand-Prince (5th-order solution, no error estimate) | 6 | 5 |

use std::fmt;
use std::mem::MaybeUninit;
use std::str::FromStr;

use crate::error::Error;
use crate::lanes::Lane;
use crate::models::Real;
use nalgebra::SVector;

/// Stages of the largest tableau ([`ODE5`]).
pub const MAX_STAGES: usize = 6;

/// A Butcher tableau of `stages` stages (at most [`MAX_STAGES`]): `c` (nodes), `a` (strictly
/// lower triangular), `b` (weights); the entries past `stages` are zero. The one tableau type
/// of both engines: the reference path and the fast kernels run the same stage loop over it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tableau {
    /// Simulink name, e.g. `"ode3"`.
    pub name: &'static str,
    /// Order of accuracy.
    pub order: u32,
    /// Number of stages (derivative evaluations per step).
    pub stages: usize,
    /// Stage times as fractions of the step.
    pub c: [f64; MAX_STAGES],
    /// Stage coefficients; only `a[i][j]` with `j < i < stages` are used.
    pub a: [[f64; MAX_STAGES]; MAX_STAGES],
    /// Weights.
    pub b: [f64; MAX_STAGES],
}

impl Tableau {
    /// The tableau of `S` stages (`1 <= S <= MAX_STAGES`) with nodes `c`, coefficients `a` and
    /// weights `b`, padded with zeros.
    pub const fn new<const S: usize>(
        name: &'static str,
        order: u32,
        c: [f64; S],
        a: [[f64; S]; S],
        b: [f64; S],
    ) -> Self {
        assert!(S >= 1 && S <= MAX_STAGES, "1 to MAX_STAGES stages");
        let mut t = Self {
            name,
            order,
            stages: S,
            c: [0.0; MAX_STAGES],
            a: [[0.0; MAX_STAGES]; MAX_STAGES],
            b: [0.0; MAX_STAGES],
        };
        let mut i = 0;
        while i < S {
            t.c[i] = c[i];
            t.b[i] = b[i];
            let mut j = 0;
            while j < S {
                t.a[i][j] = a[i][j];
                j += 1;
            }
            i += 1;
        }
        t
    }

    /// One step of size `h` from `(t, x)` (a state of any dimension `D`: 12 for [`crate::State`], 13
    /// for the quaternion model's): `x + h sum_i b_i k_i`,
    /// `k_i = f(t + c_i h, x + h sum_{j<i} a_ij k_j)`. Allocates nothing. With first-order motors the
    /// state and the motor speeds ride in one vector (docs/design.md section 7).
    #[inline(always)]
    pub fn step<const D: usize>(
        &self,
        t: f64,
        h: f64,
        x: &SVector<f64, D>,
        f: impl FnMut(f64, &SVector<f64, D>) -> SVector<f64, D>,
    ) -> SVector<f64, D> {
        self.step_t(t, h, x, f)
    }

    /// [`Tableau::step`] over any real scalar (`f64`, or the dual numbers through which
    /// [`crate::jacobian`] differentiates a step).
    #[inline(always)]
    pub(crate) fn step_t<T: Real, const D: usize>(
        &self,
        t: f64,
        h: f64,
        x: &SVector<T, D>,
        mut f: impl FnMut(f64, &SVector<T, D>) -> SVector<T, D>,
    ) -> SVector<T, D> {
        let x: [T; D] = (*x).into();
        let out = self.step_lanes(h, &x, |i, xi| {
            f(t + self.c[i] * h, &SVector::from(*xi)).into()
        });
        SVector::from(out)
    }

    /// The stage loop of [`Tableau::step`], for one state (`f64`) or one state per vector
    /// lane: `derivative(i, x_i)` is `k_i`, the derivative at stage `i`'s state `x_i` (the
    /// caller knows its time, `t + c_i h`). Zero coefficients are skipped; each nonzero one adds
    /// `(h a_ij) k_j` to `x_i`, and `(h b_i) k_i` to the result, as it comes (`x` plus the
    /// terms in stage order), with a fused multiply-add on vector lanes and a product then a sum
    /// on `f64`.
    #[inline(always)]
    // Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn step_lanes<L: Lane, const D: usize>(
        &self,
        h: f64,
        x: &[L; D],
        mut derivative: impl FnMut(usize, &[L; D]) -> [L; D],
    ) -> [L; D] {
        // Stage derivatives; stage i reads only the ones before it, all written.
        let mut ks = [MaybeUninit::<[L; D]>::uninit(); MAX_STAGES];
        let mut out = *x;
        for i in 0..self.stages {
            let mut xi = *x;
            for j in 0..i {
                let aij = self.a[i][j];
                if aij != 0.0 {
                    let f = L::splat(h * aij);
                    // SAFETY: ks[j], j < i, was written at stage j.
                    let kj = unsafe { ks[j].assume_init_ref() };
                    for m in 0..D {
                        xi[m] = kj[m].mul_add(f, xi[m]);
                    }
                }
            }
            let k = derivative(i, &xi);
            let bi = self.b[i];
            if bi != 0.0 {
                let f = L::splat(h * bi);
                for m in 0..D {
                    out[m] = k[m].mul_add(f, out[m]);
                }
            }
            ks[i].write(k);
        }
        out
    }
}

/// `ode1`: forward Euler.
pub const ODE1: Tableau = Tableau::new("ode1", 1, [0.0], [[0.0]], [1.0]);

/// `ode2`: Heun's method (explicit trapezoidal rule).
pub const ODE2: Tableau = Tableau::new("ode2", 2, [0.0, 1.0], [[0.0, 0.0], [1.0, 0.0]], [0.5, 0.5]);

/// `ode3`: Bogacki-Shampine, third-order solution (its fourth, FSAL stage only serves the
/// error estimate, which a fixed-step solver does not use).
pub const ODE3: Tableau = Tableau::new(
    "ode3",
    3,
    [0.0, 0.5, 0.75],
    [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.75, 0.0]],
    [2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0],
);

/// `ode4`: the classic fourth-order Runge-Kutta method.
pub const ODE4: Tableau = Tableau::new(
    "ode4",
    4,
    [0.0, 0.5, 0.5, 1.0],
    [
        [0.0, 0.0, 0.0, 0.0],
        [0.5, 0.0, 0.0, 0.0],
        [0.0, 0.5, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ],
    [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0],
);

/// `ode5`: Dormand-Prince, fifth-order solution (the seventh, FSAL stage has weight zero).
pub const ODE5: Tableau = Tableau::new(
    "ode5",
    5,
    [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0],
    [
        [0.0; 6],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
        ],
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
);

/// Which scheme (chosen once per rollout).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Scheme {
    /// [`ODE1`], forward Euler.
    Ode1,
    /// [`ODE2`], Heun.
    Ode2,
    /// [`ODE3`], Bogacki-Shampine (default).
    #[default]
    Ode3,
    /// [`ODE4`], classic Runge-Kutta.
    Ode4,
    /// [`ODE5`], Dormand-Prince.
    Ode5,
}

impl Scheme {
    /// All five, by order.
    pub const ALL: [Scheme; 5] = [Self::Ode1, Self::Ode2, Self::Ode3, Self::Ode4, Self::Ode5];

    /// Its Butcher tableau.
    pub const fn tableau(self) -> &'static Tableau {
        match self {
            Self::Ode1 => &ODE1,
            Self::Ode2 => &ODE2,
            Self::Ode3 => &ODE3,
            Self::Ode4 => &ODE4,
            Self::Ode5 => &ODE5,
        }
    }

    /// Simulink name, `"ode1"` .. `"ode5"`.
    pub const fn name(self) -> &'static str {
        self.tableau().name
    }

    /// The usual name of the method, accepted by `parse` as an alias of [`Scheme::name`]:
    /// `"euler"`, `"heun"`, `"bs3"` (Bogacki-Shampine), `"rk4"`, `"dp5"` (Dormand-Prince).
    pub const fn alias(self) -> &'static str {
        match self {
            Self::Ode1 => "euler",
            Self::Ode2 => "heun",
            Self::Ode3 => "bs3",
            Self::Ode4 => "rk4",
            Self::Ode5 => "dp5",
        }
    }

    /// Order of accuracy.
    pub const fn order(self) -> u32 {
        self.tableau().order
    }

    /// Derivative evaluations per step.
    pub const fn stages(self) -> usize {
        self.tableau().stages
    }
}

impl fmt::Display for Scheme {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scheme {
    type Err = Error;
    /// `"ode1"`..`"ode5"` or the aliases `"euler"`, `"heun"`, `"bs3"`, `"rk4"`, `"dp5"`.
    fn from_str(s: &str) -> Result<Self, Error> {
        let key = s.to_ascii_lowercase();
        Self::ALL
            .into_iter()
            .find(|m| key == m.name() || key == m.alias())
            .ok_or_else(|| {
                Error::invalid(
                    "scheme",
                    "one of 'ode1'..'ode5' (or 'euler', 'heun', 'bs3', 'rk4', 'dp5')",
                    format!("{s:?}"),
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::State;

    fn check(t: &Tableau) {
        // Consistency: sum b = 1, c_i = sum_j a_ij; explicit; zero past the stages.
        assert!((t.b.iter().sum::<f64>() - 1.0).abs() < 1e-14, "{}", t.name);
        for i in 0..MAX_STAGES {
            let row: f64 = t.a[i][..i].iter().sum();
            assert!((row - t.c[i]).abs() < 1e-14, "{} row {i}", t.name);
            assert!(
                t.a[i][i..].iter().all(|&x| x == 0.0),
                "{} not explicit",
                t.name
            );
            if i >= t.stages {
                assert!(t.b[i] == 0.0 && t.c[i] == 0.0 && t.a[i].iter().all(|&x| x == 0.0));
            }
        }
    }

    #[test]
    fn tableaux_are_consistent() {
        for s in Scheme::ALL {
            check(s.tableau());
            assert_eq!(s.tableau().name, s.name());
        }
        assert_eq!(
            Scheme::ALL.map(|s| s.stages()),
            [1, 2, 3, 4, 6],
            "stage counts"
        );
    }

    /// One step of `x' = x` from 1 is the scheme's truncated exponential: Euler `1 + h`, Heun
    /// and the others up to `h^order / order!` (`ode5`: the Dormand-Prince weights give the
    /// 5th-order Taylor polynomial plus `h^6 / 600`).
    #[test]
    fn steps_of_the_exponential() {
        let h: f64 = 0.1;
        let taylor = |n: i32| {
            (0..=n)
                .map(|k| h.powi(k) / (1..=k).product::<i32>() as f64)
                .sum::<f64>()
        };
        for s in Scheme::ALL {
            let x = s.tableau().step(0.0, h, &State::repeat(1.0), |_, x| *x);
            let expected = match s {
                Scheme::Ode5 => taylor(5) + h.powi(6) / 600.0,
                _ => taylor(s.order() as i32),
            };
            assert!(
                (x[0] - expected).abs() < 1e-15,
                "{s}: {} vs {expected}",
                x[0]
            );
        }
    }

    #[test]
    fn names_parse() {
        for s in Scheme::ALL {
            assert_eq!(s.name().parse::<Scheme>().unwrap(), s);
        }
        for s in Scheme::ALL {
            assert_eq!(s.alias().to_uppercase().parse::<Scheme>().unwrap(), s);
        }
        assert_eq!("rk4".parse::<Scheme>().unwrap(), Scheme::Ode4);
        assert!("ode6".parse::<Scheme>().is_err());
    }
}
