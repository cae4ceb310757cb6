//! Control allocation: from a thrust and a body moment to rotor speeds, through the vehicle's
//! allocation matrix ([`Mixer::matrix`](crate::vehicle::Mixer::matrix), docs/design.md section 2).
//!
//! With `w = (u_1^2, ..., u_n^2)` the squared rotor speeds, the wrench is linear in `w`:
//!
//! ```text
//! (T, M) = A w,        A = [k ...; k r_y ...; -k r_x ...; -b s ...]   (4 x n)
//! ```
//!
//! The allocator solves `A w = (T, M)`: exactly (`A^-1`) for four rotors, by the minimum-norm
//! pseudo-inverse `A^T (A A^T)^-1` for more (any layout of rank 4; fewer than four independent
//! wrench directions is rejected). The rows of `A` are first scaled to unit maximum (thrust and
//! moment rows differ by orders of magnitude), which leaves the solution unchanged and keeps the
//! inverse well conditioned. Each `w_i` is then clipped to `[u_min^2, u_max^2]` and
//! `u_i = sqrt(w_i)`; the number of clipped rotors is reported as saturation.

use nalgebra::{DMatrix, Vector3};

use crate::error::{Error, Result};
use crate::vehicle::Vehicle;

/// Rotor speed limits `[min, max]`, rad/s.
///
/// The core [`Vehicle`] carries no speed limits; they are a controller parameter.
/// [`SpeedLimits::for_vehicle`] gives the default `[0, 2 u_hover]` (thrust-to-weight 4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedLimits {
    /// Lowest commanded speed, rad/s (>= 0).
    pub min: f64,
    /// Highest commanded speed, rad/s (> `min`).
    pub max: f64,
}

impl SpeedLimits {
    /// Limits `[min, max]` rad/s, checked: finite, `0 <= min < max`.
    pub fn new(min: f64, max: f64) -> Result<Self> {
        if !(min.is_finite() && min >= 0.0) {
            return Err(Error::invalid(
                "u_min",
                "a finite rotor speed >= 0 (rad/s)",
                min,
            ));
        }
        if !(max.is_finite() && max > min) {
            return Err(Error::invalid(
                "u_max",
                format!("a finite rotor speed > u_min = {min} (rad/s)"),
                max,
            ));
        }
        Ok(Self { min, max })
    }

    /// The default limits `[0, 2 u_hover]` rad/s of `vehicle` (four times the hover thrust).
    pub fn for_vehicle(vehicle: &Vehicle) -> Self {
        Self {
            min: 0.0,
            max: 2.0 * vehicle.hover_speed(),
        }
    }
}

/// The allocation of one vehicle, precomputed once: the allocation matrix, its (pseudo-)inverse
/// and the speed limits.
///
/// ```
/// use approx::assert_relative_eq;
/// use fastrotor_dynamics::control::{Allocator, SpeedLimits};
/// use fastrotor_dynamics::Vehicle;
/// use nalgebra::Vector3;
/// let v = Vehicle::paper();
/// let alloc = Allocator::new(&v, SpeedLimits::for_vehicle(&v)).unwrap();
/// let mut u = [0.0; 4];
/// let torque = Vector3::new(0.01, -0.02, 0.003);
/// let saturated = alloc.allocate(12.0, &torque, &mut u);
/// assert_eq!(saturated, 0);
/// let (t, m) = alloc.wrench(&u);
/// assert_relative_eq!(t, 12.0, max_relative = 1e-13);
/// assert_relative_eq!(m, torque, epsilon = 1e-14);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Allocator {
    /// Per rotor: the column `[k, k r_y, -k r_x, -b s]` of `A`.
    columns: Vec<[f64; 4]>,
    /// Per rotor: the row of the (pseudo-)inverse, `w_i = pinv[i] . (T, M)`.
    pinv: Vec<[f64; 4]>,
    spins: Vec<f64>,
    limits: SpeedLimits,
}

impl Allocator {
    /// The allocator of `vehicle` (validated) with speed `limits`.
    ///
    /// Fails when the layout cannot produce a thrust and three independent moments
    /// (fewer than four rotors, or an allocation matrix of rank < 4).
    pub fn new(vehicle: &Vehicle, limits: SpeedLimits) -> Result<Self> {
        let limits = SpeedLimits::new(limits.min, limits.max)?;
        let columns = vehicle.mixer()?.matrix();
        let n = columns.len();
        let rank_error = |got: String| {
            Error::invalid(
                "vehicle.rotors",
                "a layout whose allocation matrix has rank 4 (thrust and three independent moments)",
                got,
            )
        };
        if n < 4 {
            return Err(rank_error(format!("{n} rotors")));
        }
        // Row scaling D: A_hat = D A with unit maximum per row.
        let a = DMatrix::from_fn(4, n, |r, c| columns[c][r]);
        let scale: Vec<f64> = (0..4).map(|r| a.row(r).amax()).collect();
        if scale.iter().any(|&s| s <= 0.0) {
            return Err(rank_error("an allocation matrix with a zero row".into()));
        }
        let a_hat = DMatrix::from_fn(4, n, |r, c| a[(r, c)] / scale[r]);
        let sv = a_hat.clone().singular_values();
        let (smin, smax) = (sv.min(), sv.max());
        if smin.is_nan() || smin <= 1e-10 * smax {
            return Err(rank_error(format!(
                "singular values {:?} of the row-scaled allocation matrix",
                sv.as_slice()
            )));
        }
        let p_hat = if n == 4 {
            a_hat.clone().lu().try_inverse()
        } else {
            (&a_hat * a_hat.transpose())
                .cholesky()
                .map(|ch| a_hat.transpose() * ch.inverse())
        }
        .ok_or_else(|| rank_error("a singular allocation matrix".into()))?;
        // w = P_hat D b: fold D into the rows.
        let pinv = (0..n)
            .map(|i| std::array::from_fn(|r| p_hat[(i, r)] / scale[r]))
            .collect();
        Ok(Self {
            columns,
            pinv,
            // Each rotor's sign in Omega_r (docs/design.md section 2; all +1 under the unsigned
            // gyroscopic sum): what the gyroscopic compensation needs.
            spins: vehicle
                .rotors
                .iter()
                .map(|r| vehicle.gyroscopic_sum.sign(r.spin))
                .collect(),
            limits,
        })
    }

    /// Number of rotors.
    pub fn n_rotors(&self) -> usize {
        self.columns.len()
    }

    /// The speed limits.
    pub fn limits(&self) -> SpeedLimits {
        self.limits
    }

    /// Each rotor's sign in `Omega_r`: its spin `s_i`, or `+1` under the unsigned gyroscopic sum.
    pub fn spins(&self) -> &[f64] {
        &self.spins
    }

    /// Unconstrained squared speeds `w = A^+ (T, M)` into `w` (length `n_rotors`), rad^2/s^2.
    #[inline]
    pub fn squared_speeds(&self, thrust: f64, torque: &Vector3<f64>, w: &mut [f64]) {
        let b = [thrust, torque.x, torque.y, torque.z];
        for (wi, p) in w.iter_mut().zip(&self.pinv) {
            *wi = p[0] * b[0] + p[1] * b[1] + p[2] * b[2] + p[3] * b[3];
        }
    }

    /// Rotor speeds (rad/s) into `u` for thrust `thrust` (N) and rotor moment `torque` (N m, body
    /// frame): `w = A^+ (T, M)` clipped to `[u_min^2, u_max^2]`, `u = sqrt(w)`. Returns the number
    /// of rotors that were clipped (0: the wrench is produced exactly). Allocates nothing.
    #[inline]
    pub fn allocate(&self, thrust: f64, torque: &Vector3<f64>, u: &mut [f64]) -> usize {
        self.squared_speeds(thrust, torque, u);
        let (lo, hi) = (
            self.limits.min * self.limits.min,
            self.limits.max * self.limits.max,
        );
        let mut saturated = 0;
        for ui in u.iter_mut() {
            let w = if ui.is_nan() { lo } else { *ui };
            let clipped = w.clamp(lo, hi);
            if clipped != w || ui.is_nan() {
                saturated += 1;
            }
            *ui = clipped.sqrt();
        }
        saturated
    }

    /// Thrust (N) and rotor moment (N m) `A u^2` of rotor speeds `u` (rad/s).
    #[inline]
    pub fn wrench(&self, u: &[f64]) -> (f64, Vector3<f64>) {
        let mut t = 0.0;
        let mut m = Vector3::zeros();
        for (col, &ui) in self.columns.iter().zip(u) {
            let w = ui * ui;
            t += col[0] * w;
            m.x += col[1] * w;
            m.y += col[2] * w;
            m.z += col[3] * w;
        }
        (t, m)
    }

    /// `Omega_r = sum s_i u_i` (`sum u_i` under the unsigned gyroscopic sum), rad/s (drives the
    /// gyroscopic torque).
    #[inline]
    pub fn spin_sum(&self, u: &[f64]) -> f64 {
        self.spins.iter().zip(u).map(|(s, ui)| s * ui).sum()
    }
}
