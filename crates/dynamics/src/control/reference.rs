//! Reference trajectories for the tracking controller: position and its derivatives up to the
//! fourth (snap), and yaw with its first two derivatives, as functions of time.
//!
//! | reference | what it is |
//! |---|---|
//! | [`Hover`] | a fixed point and yaw |
//! | [`Step`] | a position and yaw step at a given time (no feed-forward) |
//! | [`Helix`] | a helix from a start point: radius, angular rate, climb rate; yaw held or tangent |
//! | [`Sampled`] | user samples of `p, p_dot, p_ddot, yaw, yaw_dot, yaw_ddot` (optional jerk and snap), linearly interpolated |
//!
//! Jerk and snap feed the attitude feed-forward of the controller (the derivatives of the
//! attitude that the reference acceleration alone demands, see
//! [`Controller`](super::Controller)); references that do not know them give zero.

use nalgebra::Vector3;

use crate::error::{Error, Result};

/// The reference at one time: position (m, world), its first four derivatives and the yaw
/// (rad, its rate and acceleration).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefSample {
    /// Position `p`, m.
    pub p: Vector3<f64>,
    /// Velocity `p_dot`, m/s.
    pub v: Vector3<f64>,
    /// Acceleration `p_ddot`, m/s^2 (feed-forward of the position loop).
    pub a: Vector3<f64>,
    /// Jerk, m/s^3 (attitude-rate feed-forward; zero if unknown).
    pub jerk: Vector3<f64>,
    /// Snap, m/s^4 (attitude-acceleration feed-forward; zero if unknown).
    pub snap: Vector3<f64>,
    /// Yaw `psi`, rad: the heading of the body x axis (for the sequence `zyx` the angle `eta3`).
    pub yaw: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Yaw acceleration, rad/s^2.
    pub yaw_acc: f64,
}

/// A reference trajectory: a function of time `t` (s).
pub trait Reference: Sync {
    /// The reference at time `t`.
    fn sample(&self, t: f64) -> RefSample;
}

impl<R: Reference + ?Sized> Reference for &R {
    fn sample(&self, t: f64) -> RefSample {
        (**self).sample(t)
    }
}

fn finite3(name: &str, v: &Vector3<f64>) -> Result<()> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Error::invalid(
            name,
            "three finite coordinates (m)",
            format!("{:?}", v.as_slice()),
        ))
    }
}

fn finite(name: &str, x: f64, unit: &str) -> Result<()> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(name, format!("a finite number ({unit})"), x))
    }
}

/// Hold a point with a fixed yaw.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Hover {
    /// Position, m.
    pub position: Vector3<f64>,
    /// Yaw, rad.
    pub yaw: f64,
}

impl Hover {
    /// Checks that every value is finite.
    pub fn validate(&self) -> Result<()> {
        finite3("position", &self.position)?;
        finite("yaw", self.yaw, "rad")
    }
}

impl Reference for Hover {
    fn sample(&self, _t: f64) -> RefSample {
        RefSample {
            p: self.position,
            yaw: self.yaw,
            ..RefSample::default()
        }
    }
}

/// A step: `start` and `yaw_start` before `time`, `end` and `yaw_end` from `time` on.
/// Its derivatives are zero (a step has no feed-forward).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Step {
    /// Position before the step, m.
    pub start: Vector3<f64>,
    /// Position from the step on, m.
    pub end: Vector3<f64>,
    /// Time of the step, s.
    pub time: f64,
    /// Yaw before the step, rad.
    pub yaw_start: f64,
    /// Yaw from the step on, rad.
    pub yaw_end: f64,
}

impl Step {
    /// Checks that every value is finite.
    pub fn validate(&self) -> Result<()> {
        finite3("start", &self.start)?;
        finite3("end", &self.end)?;
        finite("time", self.time, "s")?;
        finite("yaw_start", self.yaw_start, "rad")?;
        finite("yaw_end", self.yaw_end, "rad")
    }
}

impl Reference for Step {
    fn sample(&self, t: f64) -> RefSample {
        let after = t >= self.time;
        RefSample {
            p: if after { self.end } else { self.start },
            yaw: if after { self.yaw_end } else { self.yaw_start },
            ..RefSample::default()
        }
    }
}

/// How a [`Helix`] sets the yaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum YawMode {
    /// A constant yaw, rad.
    Held(f64),
    /// The heading of the horizontal velocity, `omega t + sign(omega) pi/2` (continuous,
    /// never wrapped).
    Tangent,
}

/// A helix that starts at `start` (t = 0) and turns about a vertical axis at `radius` from it:
///
/// ```text
/// p(t) = start + radius (cos(rate t) - 1, sin(rate t), 0) + climb t e3
/// ```
///
/// `rate` > 0 turns counter-clockwise seen from above. Every derivative is analytic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Helix {
    /// Position at t = 0, m.
    pub start: Vector3<f64>,
    /// Radius, m (>= 0).
    pub radius: f64,
    /// Angular rate about the vertical axis, rad/s.
    pub rate: f64,
    /// Climb rate, m/s.
    pub climb: f64,
    /// Yaw held or tangent to the path.
    pub yaw: YawMode,
}

impl Helix {
    /// Checks finiteness, `radius >= 0`, and that a tangent yaw has a path to be tangent to
    /// (`radius > 0`, `rate != 0`).
    pub fn validate(&self) -> Result<()> {
        finite3("start", &self.start)?;
        if !(self.radius.is_finite() && self.radius >= 0.0) {
            return Err(Error::invalid(
                "radius",
                "a finite number >= 0 (m)",
                self.radius,
            ));
        }
        finite("rate", self.rate, "rad/s")?;
        finite("climb", self.climb, "m/s")?;
        match self.yaw {
            YawMode::Held(y) => finite("yaw", y, "rad"),
            YawMode::Tangent if self.radius > 0.0 && self.rate != 0.0 => Ok(()),
            YawMode::Tangent => Err(Error::invalid(
                "yaw",
                "'held' for a helix without horizontal motion (radius = 0 or rate = 0)",
                "'tangent'",
            )),
        }
    }
}

impl Reference for Helix {
    fn sample(&self, t: f64) -> RefSample {
        let (r, w) = (self.radius, self.rate);
        let (s, c) = (w * t).sin_cos();
        let w2 = w * w;
        let (yaw, yaw_rate) = match self.yaw {
            YawMode::Held(y) => (y, 0.0),
            YawMode::Tangent => (w * t + std::f64::consts::FRAC_PI_2 * w.signum(), w),
        };
        RefSample {
            p: self.start + Vector3::new(r * (c - 1.0), r * s, self.climb * t),
            v: Vector3::new(-r * w * s, r * w * c, self.climb),
            a: Vector3::new(-r * w2 * c, -r * w2 * s, 0.0),
            jerk: Vector3::new(r * w2 * w * s, -r * w2 * w * c, 0.0),
            snap: Vector3::new(r * w2 * w2 * c, r * w2 * w2 * s, 0.0),
            yaw,
            yaw_rate,
            yaw_acc: 0.0,
        }
    }
}

/// A user-given trajectory sampled every `dt` from `t0`: sample `k` at `t0 + k dt`.
///
/// Between samples every quantity is linearly interpolated; before the first and after the
/// last sample the end sample is held. Jerk and snap are zero unless given.
#[derive(Clone, Debug, PartialEq)]
pub struct Sampled {
    t0: f64,
    dt: f64,
    samples: Vec<RefSample>,
}

impl Sampled {
    /// A sampled reference, checked: `dt > 0`, at least one sample, every value finite.
    pub fn new(t0: f64, dt: f64, samples: Vec<RefSample>) -> Result<Self> {
        finite("t0", t0, "s")?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::invalid("dt", "a finite sample step > 0 (s)", dt));
        }
        if samples.is_empty() {
            return Err(Error::shape("p", "(N, 3) with N >= 1", "(0, 3)"));
        }
        for (k, s) in samples.iter().enumerate() {
            let fields = [
                ("p", s.p),
                ("v", s.v),
                ("a", s.a),
                ("jerk", s.jerk),
                ("snap", s.snap),
            ];
            for (name, v) in fields {
                if !v.iter().all(|x| x.is_finite()) {
                    return Err(Error::invalid(
                        format!("{name}[{k}]"),
                        "finite values",
                        format!("{:?}", v.as_slice()),
                    ));
                }
            }
            for (name, x) in [
                ("yaw", s.yaw),
                ("yaw_rate", s.yaw_rate),
                ("yaw_acc", s.yaw_acc),
            ] {
                if !x.is_finite() {
                    return Err(Error::invalid(format!("{name}[{k}]"), "a finite number", x));
                }
            }
        }
        Ok(Self { t0, dt, samples })
    }

    /// The samples.
    pub fn samples(&self) -> &[RefSample] {
        &self.samples
    }
}

fn lerp(a: &RefSample, b: &RefSample, s: f64) -> RefSample {
    let l3 = |x: Vector3<f64>, y: Vector3<f64>| x + (y - x) * s;
    let l = |x: f64, y: f64| x + (y - x) * s;
    RefSample {
        p: l3(a.p, b.p),
        v: l3(a.v, b.v),
        a: l3(a.a, b.a),
        jerk: l3(a.jerk, b.jerk),
        snap: l3(a.snap, b.snap),
        yaw: l(a.yaw, b.yaw),
        yaw_rate: l(a.yaw_rate, b.yaw_rate),
        yaw_acc: l(a.yaw_acc, b.yaw_acc),
    }
}

impl Reference for Sampled {
    fn sample(&self, t: f64) -> RefSample {
        let last = self.samples.len() - 1;
        let x = (t - self.t0) / self.dt;
        if x.is_nan() || x <= 0.0 {
            return self.samples[0];
        }
        if x >= last as f64 {
            return self.samples[last];
        }
        let k = x.floor() as usize;
        lerp(&self.samples[k], &self.samples[k + 1], x - k as f64)
    }
}

/// Any of the references above, chosen at run time (what the Python bindings use).
#[derive(Clone, Debug, PartialEq)]
pub enum Trajectory {
    /// [`Hover`].
    Hover(Hover),
    /// [`Step`].
    Step(Step),
    /// [`Helix`].
    Helix(Helix),
    /// [`Sampled`].
    Sampled(Sampled),
}

impl Trajectory {
    /// Checks the parameters of the wrapped reference.
    pub fn validate(&self) -> Result<()> {
        match self {
            Self::Hover(r) => r.validate(),
            Self::Step(r) => r.validate(),
            Self::Helix(r) => r.validate(),
            Self::Sampled(_) => Ok(()), // checked by Sampled::new
        }
    }
}

impl Reference for Trajectory {
    #[inline]
    fn sample(&self, t: f64) -> RefSample {
        match self {
            Self::Hover(r) => r.sample(t),
            Self::Step(r) => r.sample(t),
            Self::Helix(r) => r.sample(t),
            Self::Sampled(r) => r.sample(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn helix_derivatives_match_finite_differences() {
        for yaw in [YawMode::Held(0.3), YawMode::Tangent] {
            let h = Helix {
                start: Vector3::new(1.0, -2.0, 0.5),
                radius: 1.5,
                rate: -0.7,
                climb: 0.2,
                yaw,
            };
            h.validate().unwrap();
            assert_relative_eq!(h.sample(0.0).p, h.start, epsilon = 1e-15);
            let dt = 1e-5;
            for t in [0.0, 0.9, 3.1] {
                let (m, c, p) = (h.sample(t - dt), h.sample(t), h.sample(t + dt));
                let d = |a: Vector3<f64>, b: Vector3<f64>| (b - a) / (2.0 * dt);
                assert_relative_eq!(d(m.p, p.p), c.v, epsilon = 1e-8);
                assert_relative_eq!(d(m.v, p.v), c.a, epsilon = 1e-8);
                assert_relative_eq!(d(m.a, p.a), c.jerk, epsilon = 1e-8);
                assert_relative_eq!(d(m.jerk, p.jerk), c.snap, epsilon = 1e-8);
                assert_relative_eq!((p.yaw - m.yaw) / (2.0 * dt), c.yaw_rate, epsilon = 1e-8);
            }
            if yaw == YawMode::Tangent {
                let s = h.sample(1.3);
                assert_relative_eq!(s.v.y.atan2(s.v.x), s.yaw, epsilon = 1e-12);
            }
        }
    }

    #[test]
    fn sampled_interpolates_and_holds() {
        let mk = |x: f64| RefSample {
            p: Vector3::new(x, 0.0, 0.0),
            yaw: x,
            ..RefSample::default()
        };
        let s = Sampled::new(1.0, 0.5, vec![mk(0.0), mk(1.0), mk(3.0)]).unwrap();
        assert_eq!(s.sample(0.0).p.x, 0.0);
        assert_relative_eq!(s.sample(1.25).p.x, 0.5);
        assert_relative_eq!(s.sample(1.75).yaw, 2.0);
        assert_eq!(s.sample(9.0).p.x, 3.0);
        assert!(Sampled::new(0.0, 0.0, vec![mk(0.0)]).is_err());
        assert!(Sampled::new(0.0, 1.0, vec![]).is_err());
    }

    #[test]
    fn tangent_yaw_needs_motion() {
        let h = Helix {
            start: Vector3::zeros(),
            radius: 0.0,
            rate: 1.0,
            climb: 1.0,
            yaw: YawMode::Tangent,
        };
        assert!(matches!(h.validate(), Err(Error::InvalidParameter { name, .. }) if name == "yaw"));
    }
}
