//! Effects beyond the paper (DESIGN.md section 7): first-order motors, rotor and frame drag,
//! wind. Every one is off by default, and off means bit-identical to the paper's models.
//!
//! Symbols: `R = R(eta)` (body to world), body velocity `v = R^T p_dot`, body rate
//! `omega = W eta_dot`, wind `w` (world frame, m/s), air velocity in the body frame
//! `v_a = v - R^T w`, rotor `i` at `r_i` (body frame) with speed `u_i` (rad/s).
//!
//! ```text
//! motor (first order):  u_dot_i = (clamp(u_cmd_i, u_min, u_max) - u_i) / tau_m
//! rotor drag (H-force): H_i = -u_i D (v_a + omega x r_i),  D = diag(k_d, k_d, k_z),  at r_i
//! parasitic drag:       F_p = -|v_a| diag(c_Dx, c_Dy, c_Dz) v_a          (body, at the centre of mass)
//! linear drag:          F_l = -diag(A_x, A_y, A_z) (p_dot - w)           (world, at the centre of mass)
//! ```
//!
//! Summed over the rotors, with `U = sum u_i`, `P = sum u_i r_i` and
//! `Q = sum u_i S(r_i) D S(r_i)` (`S(a) b = a x b`, paper eq. 1), which the [`Mixer`] forms with
//! the thrust:
//!
//! ```text
//! sum H_i         = -D (U v_a + omega x P)
//! sum r_i x H_i   = -P x (D v_a) + Q omega        (r x D (omega x r) = -S(r) D S(r) omega)
//! ```
//!
//! Where they enter (DESIGN.md section 7): N-E adds the body forces `sum H_i + F_p` and the
//! world force as `R^T F_l` to `T e3` in eq. 3 and the moment to `M` in eq. 2; E-L and r-E-L add
//! `R (sum H_i + F_p) + F_l` to `T R e3` in eq. 5 and the moment to `M` (r-E-L maps the whole
//! moment through `W^T`, eq. 15; E-L takes it as it is, eq. 16). N-E and r-E-L stay the same
//! dynamics.
//!
//! Sources: the motor, rotor drag and parasitic drag follow RotorPy (Folk et al. 2023,
//! `rotorpy/vehicles/multirotor.py`); the linear drag is Luukkonen's (2011) `A`.
//!
//! [`Mixer`]: crate::vehicle::Mixer

use nalgebra::{Matrix3, Vector3};

use crate::error::{Error, Result};
use crate::models::{c, Real};
use crate::vehicle::Drive;

/// A first-order motor per rotor: `u_dot_i = (clamp(u_cmd_i, u_min, u_max) - u_i) / tau_m`.
///
/// With `time_constant = 0` (the default) the rotor reaches its command at once (the paper's
/// ideal actuator) and the speed bounds are not applied: the command is the speed, as in
/// sections 2-3 of DESIGN.md.
///
/// ```
/// use fastrotor_dynamics::Motor;
/// let m = Motor { time_constant: 0.03, speed_min: 0.0, speed_max: 900.0 };
/// m.validate().unwrap();
/// // A command above the bound drives the motor towards the bound.
/// assert_eq!(m.speed_rate(1000.0, 600.0), (900.0 - 600.0) / 0.03);
/// assert!(Motor::default().is_ideal());
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motor {
    /// Time constant `tau_m`, s (`>= 0`; default `0`: ideal, the speed is the command).
    pub time_constant: f64,
    /// Lowest motor speed `u_min`, rad/s (`>= 0`; default `0`).
    pub speed_min: f64,
    /// Highest motor speed `u_max`, rad/s (`>= speed_min`, may be `+inf`; default `+inf`).
    pub speed_max: f64,
}

impl Default for Motor {
    fn default() -> Self {
        Self {
            time_constant: 0.0,
            speed_min: 0.0,
            speed_max: f64::INFINITY,
        }
    }
}

impl Motor {
    /// Whether the rotor speed is the command (`time_constant == 0`).
    #[inline(always)]
    pub fn is_ideal(&self) -> bool {
        self.time_constant == 0.0
    }

    /// `u_dot = (clamp(command, u_min, u_max) - speed) / tau_m`, rad/s^2 (not for an ideal motor).
    #[inline(always)]
    pub fn speed_rate(&self, command: f64, speed: f64) -> f64 {
        self.speed_rate_t(command, speed)
    }

    /// [`Motor::speed_rate`] over any real scalar (the clamp is `f64::clamp`'s: a NaN command
    /// stays NaN; outside the bounds the rate does not depend on the command).
    #[inline(always)]
    pub(crate) fn speed_rate_t<T: Real>(&self, command: T, speed: T) -> T {
        let (lo, hi) = (c::<T>(self.speed_min), c::<T>(self.speed_max));
        let mut u = command;
        if u < lo {
            u = lo;
        }
        if u > hi {
            u = hi;
        }
        (u - speed) / c::<T>(self.time_constant)
    }

    /// Checks that an explicit step of `dt` (s) is stable on this motor: `dt <= 2 tau_m` (the
    /// real-axis stability limit of forward Euler and Heun; ode3-ode5 reach about 2.5-3.3).
    pub fn validate_step(&self, dt: f64) -> Result<()> {
        if !self.is_ideal() && dt > 2.0 * self.time_constant {
            return Err(Error::invalid(
                "motor.time_constant",
                format!(">= dt / 2 = {} s (an explicit step of dt = {dt} s is unstable on a faster motor)", dt / 2.0),
                self.time_constant,
            ));
        }
        Ok(())
    }

    /// Checks the fields, naming the first bad one (`motor.time_constant`, ...).
    pub fn validate(&self) -> Result<()> {
        if !(self.time_constant.is_finite() && self.time_constant >= 0.0) {
            return Err(Error::invalid(
                "motor.time_constant",
                "a finite number >= 0 (s; 0 is the ideal motor)",
                self.time_constant,
            ));
        }
        if !(self.speed_min.is_finite() && self.speed_min >= 0.0) {
            return Err(Error::invalid(
                "motor.speed_min",
                "a finite number >= 0 (rad/s)",
                self.speed_min,
            ));
        }
        if self.speed_max.is_nan() || self.speed_max < self.speed_min {
            return Err(Error::invalid(
                "motor.speed_max",
                format!(">= speed_min = {} (rad/s; may be inf)", self.speed_min),
                self.speed_max,
            ));
        }
        Ok(())
    }
}

/// Drag coefficients of the rotors and the frame (all zero by default: no drag).
///
/// ```
/// use fastrotor_dynamics::Drag;
/// let d = Drag { linear: [0.25, 0.25, 0.25], ..Drag::default() };
/// d.validate().unwrap();
/// assert!(!d.is_zero() && Drag::default().is_zero());
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Drag {
    /// Luukkonen's linear drag `(A_x, A_y, A_z)`: world force `-diag(A) (p_dot - w)`, N s/m
    /// (kg/s).
    pub linear: [f64; 3],
    /// Parasitic (frame) drag `(c_Dx, c_Dy, c_Dz)`: body force `-|v_a| diag(c_D) v_a`,
    /// N s^2/m^2 (kg/m).
    pub parasitic: [f64; 3],
    /// Rotor drag `(k_d, k_z)` (H-force, RotorPy's `k_d`, `k_z`): force
    /// `-u_i diag(k_d, k_d, k_z) v_i` at each hub, N s^2/m (N per (rad/s) per (m/s)).
    pub rotor: [f64; 2],
}

impl Drag {
    /// Whether every coefficient is zero (then the models skip the drag altogether).
    #[inline(always)]
    pub fn is_zero(&self) -> bool {
        self.linear
            .iter()
            .chain(&self.parasitic)
            .chain(&self.rotor)
            .all(|&c| c == 0.0)
    }

    /// Whether the rotor drag is on.
    #[inline(always)]
    pub fn has_rotor_drag(&self) -> bool {
        self.rotor.iter().any(|&c| c != 0.0)
    }

    /// `D = diag(k_d, k_d, k_z)`.
    pub fn rotor_matrix(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(self.rotor[0], self.rotor[0], self.rotor[1]))
    }

    /// Checks that every coefficient is finite and `>= 0`, naming it (`drag.linear[1]`, ...).
    pub fn validate(&self) -> Result<()> {
        for (name, values, unit) in [
            ("linear", &self.linear[..], "N s/m"),
            ("parasitic", &self.parasitic[..], "N s^2/m^2"),
            ("rotor", &self.rotor[..], "N s^2/m"),
        ] {
            if let Some(i) = values.iter().position(|c| !(c.is_finite() && *c >= 0.0)) {
                return Err(Error::invalid(
                    format!("drag.{name}[{i}]"),
                    format!("a finite number >= 0 ({unit})"),
                    values[i],
                ));
            }
        }
        Ok(())
    }
}

/// The drag forces and moment at one state (see the [module docs](self)); `T = f64` but in
/// [`crate::jacobian`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DragWrench<T: nalgebra::Scalar = f64> {
    /// Rotor plus parasitic drag, body frame, N.
    pub body_force: Vector3<T>,
    /// Linear drag, world frame, N.
    pub world_force: Vector3<T>,
    /// Moment of the rotor drag about the centre of mass, body frame, N m.
    pub moment: Vector3<T>,
}

/// The drag of `drag` at world velocity `p_dot`, body velocity `v = R^T p_dot`, body rate
/// `omega`, with the wind and the rotor sums `U`, `P`, `Q` of `drive`.
///
/// ```text
/// v_a         = v - R^T w
/// body_force  = -D (U v_a + omega x P) - |v_a| diag(c_D) v_a
/// world_force = -diag(A) (p_dot - w)
/// moment      = -P x (D v_a) + Q omega
/// ```
#[inline]
pub fn drag_wrench(
    drag: &Drag,
    drive: &Drive,
    rotation: &Matrix3<f64>,
    p_dot: &Vector3<f64>,
    v: &Vector3<f64>,
    omega: &Vector3<f64>,
) -> DragWrench {
    drag_wrench_t(drag, drive, rotation, p_dot, v, omega)
}

/// [`drag_wrench`] over any real scalar (the same operations). `|v_a|` has no derivative at
/// `v_a = 0` (at hover in calm air), but `|v_a| v_a` does, and it is zero there: `|v_a|` is
/// taken as the constant 0 at that point, so that the dual numbers of [`crate::jacobian`] carry
/// the exact (zero) rate instead of `0 / 0` (the value, on `f64` too, is the same 0).
#[inline(always)]
pub(crate) fn drag_wrench_t<T: Real>(
    drag: &Drag,
    drive: &Drive<T>,
    rotation: &Matrix3<T>,
    p_dot: &Vector3<T>,
    v: &Vector3<T>,
    omega: &Vector3<T>,
) -> DragWrench<T> {
    let wind = Vector3::from(drive.wind);
    let v_a = v - rotation.tr_mul(&wind);
    let cd = Vector3::from(drag.parasitic.map(c::<T>));
    let speed = if v_a.norm_squared() == T::zero() {
        T::zero()
    } else {
        v_a.norm()
    };
    let mut body_force = -(cd.component_mul(&v_a) * speed);
    let mut moment = Vector3::zeros();
    if drag.has_rotor_drag() {
        let (kd, kz) = (c::<T>(drag.rotor[0]), c::<T>(drag.rotor[1]));
        let d = Vector3::new(kd, kd, kz);
        let p = Vector3::from(drive.speed_moment);
        let hub = v_a * drive.speed_sum + omega.cross(&p);
        body_force -= d.component_mul(&hub);
        moment = Matrix3::from(drive.rotor_drag_rate) * omega - p.cross(&d.component_mul(&v_a));
    }
    let world_force = -Vector3::from(drag.linear.map(c::<T>)).component_mul(&(p_dot - wind));
    DragWrench {
        body_force,
        world_force,
        moment,
    }
}

/// The wind `w` (world frame, m/s) over a rollout.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Wind<'a> {
    /// No wind (default).
    #[default]
    Calm,
    /// A constant wind.
    Constant([f64; 3]),
    /// One wind per step, row-major `(steps, 3)`, held over each step.
    Held(&'a [f64]),
    /// Per axis `w_j(t) = offset_j + amplitude_j sin(omega_j t + phase_j)`, evaluated at every
    /// stage time.
    Sinusoid {
        /// Offsets, m/s.
        offset: [f64; 3],
        /// Amplitudes, m/s.
        amplitude: [f64; 3],
        /// Angular frequencies, rad/s.
        omega: [f64; 3],
        /// Phases, rad.
        phase: [f64; 3],
    },
}

impl Wind<'_> {
    /// The wind during step `step` at stage time `t`, m/s.
    #[inline(always)]
    pub fn at(&self, step: usize, t: f64) -> Vector3<f64> {
        match self {
            Wind::Calm => Vector3::zeros(),
            Wind::Constant(w) => Vector3::from(*w),
            Wind::Held(rows) => Vector3::from_column_slice(&rows[3 * step..3 * step + 3]),
            Wind::Sinusoid {
                offset,
                amplitude,
                omega,
                phase,
            } => {
                Vector3::from_fn(|j, _| offset[j] + amplitude[j] * (omega[j] * t + phase[j]).sin())
            }
        }
    }

    /// Whether there is no wind.
    pub fn is_calm(&self) -> bool {
        matches!(self, Wind::Calm)
    }

    /// Checks finiteness and, for a held wind, that it has `(steps, 3)` values or more; names
    /// the bad element (`wind[k, j]`, `wind.offset[j]`, ...).
    pub fn validate(&self, steps: usize) -> Result<()> {
        let finite = |name: String, v: &[f64]| match v.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(Error::invalid(
                format!("{name}[{i}]"),
                "a finite wind (m/s)",
                v[i],
            )),
            None => Ok(()),
        };
        match self {
            Wind::Calm => Ok(()),
            Wind::Constant(w) => finite("wind".into(), w),
            Wind::Held(rows) => {
                if !rows.len().is_multiple_of(3) || rows.len() / 3 < steps {
                    return Err(Error::shape(
                        "wind",
                        format!("(steps, 3) with at least steps = {steps} rows"),
                        format!("{} values", rows.len()),
                    ));
                }
                if let Some(i) = rows.iter().position(|x| !x.is_finite()) {
                    return Err(Error::invalid(
                        format!("wind[{}, {}]", i / 3, i % 3),
                        "a finite wind (m/s)",
                        rows[i],
                    ));
                }
                Ok(())
            }
            Wind::Sinusoid {
                offset,
                amplitude,
                omega,
                phase,
            } => {
                finite("wind.offset".into(), offset)?;
                finite("wind.amplitude".into(), amplitude)?;
                finite("wind.omega".into(), omega)?;
                finite("wind.phase".into(), phase)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_names_the_field() {
        let bad_motors = [
            (
                Motor {
                    time_constant: -0.01,
                    ..Motor::default()
                },
                "motor.time_constant",
            ),
            (
                Motor {
                    time_constant: f64::NAN,
                    ..Motor::default()
                },
                "motor.time_constant",
            ),
            (
                Motor {
                    speed_min: -1.0,
                    ..Motor::default()
                },
                "motor.speed_min",
            ),
            (
                Motor {
                    speed_min: 100.0,
                    speed_max: 50.0,
                    ..Motor::default()
                },
                "motor.speed_max",
            ),
        ];
        for (m, field) in bad_motors {
            match m.validate() {
                Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, field),
                other => panic!("{field}: {other:?}"),
            }
        }
        let bad_drags = [
            (
                Drag {
                    linear: [0.1, -0.1, 0.0],
                    ..Drag::default()
                },
                "drag.linear[1]",
            ),
            (
                Drag {
                    parasitic: [0.0, 0.0, f64::INFINITY],
                    ..Drag::default()
                },
                "drag.parasitic[2]",
            ),
            (
                Drag {
                    rotor: [-1e-4, 0.0],
                    ..Drag::default()
                },
                "drag.rotor[0]",
            ),
        ];
        for (d, field) in bad_drags {
            match d.validate() {
                Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, field),
                other => panic!("{field}: {other:?}"),
            }
        }
        assert!(Wind::Held(&[0.0; 5]).validate(1).is_err());
        assert!(Wind::Held(&[0.0; 6]).validate(3).is_err());
        match Wind::Held(&[0.0, 0.0, 0.0, 1.0, f64::NAN, 0.0]).validate(2) {
            Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, "wind[1, 1]"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn wind_is_held_or_evaluated_at_the_stage_time() {
        let rows = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(Wind::Held(&rows).at(1, 123.0), Vector3::new(4.0, 5.0, 6.0));
        let s = Wind::Sinusoid {
            offset: [1.0, 0.0, 0.0],
            amplitude: [0.5, 0.0, 2.0],
            omega: [2.0, 0.0, 1.0],
            phase: [0.0, 0.0, 0.5],
        };
        let w = s.at(7, 0.3);
        assert_eq!(w.x, 1.0 + 0.5 * (0.6f64).sin());
        assert_eq!(w.z, 2.0 * (0.8f64).sin());
    }
}
