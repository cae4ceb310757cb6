//! Rotor-speed inputs (docs/design.md section 4): sampled arrays held constant over each step, or
//! functions of time evaluated at every Runge-Kutta stage time.

use crate::error::{Error, Result};
use crate::lanes::Lane;
use crate::vehicle::{Drive, Mixer};

/// A source of rotor speeds `u_i >= 0` (rad/s) over a rollout.
///
/// `speed(i, step, t)` is asked at every stage of step `step` (`t` is the stage time); inputs
/// given as samples ignore `t` and hold their row `step` over the step, inputs given as
/// functions of time ignore `step`.
pub trait RotorInput: Sync {
    /// Number of rotors it drives.
    fn n_rotors(&self) -> usize;
    /// Speed of rotor `i` during step `step` at stage time `t`, rad/s.
    fn speed(&self, i: usize, step: usize, t: f64) -> f64;
    /// Time derivative of that speed, rad/s^2 (zero within a step for held samples).
    fn speed_rate(&self, i: usize, step: usize, t: f64) -> f64;
    /// How many steps it covers (`None`: any number).
    fn steps(&self) -> Option<usize>;

    /// The input as a [`Sinusoid`], if it is one: the fast rollout kernels then evaluate it
    /// in vector lanes rather than asking [`RotorInput::speed`] rotor by rotor.
    fn as_sinusoid(&self) -> Option<&Sinusoid> {
        None
    }

    /// Whether `speed(i, step, t)` is the same at every stage time `t` of a step (samples
    /// held over the step, with zero rate): the fast kernels then ask once per step and mix
    /// the drive once for every stage.
    fn held_over_step(&self) -> bool {
        false
    }

    /// Thrust, moment and rotor-speed sums through `mixer`; `with_rate` also sums `u_dot`.
    #[inline(always)]
    fn drive(&self, mixer: &Mixer, step: usize, t: f64, with_rate: bool) -> Drive {
        if with_rate {
            mixer.drive_with_rate(|i| self.speed(i, step, t), |i| self.speed_rate(i, step, t))
        } else {
            mixer.drive(|i| self.speed(i, step, t))
        }
    }
}

/// Rotor speeds given per step, row-major `(steps, n_rotors)`, held over each step
/// (zero-order hold).
#[derive(Clone, Copy, Debug)]
pub struct HeldSpeeds<'a> {
    /// Row `step` is `data[step * stride..][..n_rotors]`.
    data: &'a [f64],
    n_rotors: usize,
    /// `n_rotors` for rows of their own; a time-major [`HeldBatch`]'s trajectory has the
    /// batch's rows between its own.
    stride: usize,
    steps: usize,
}

impl<'a> HeldSpeeds<'a> {
    /// Wraps `data` (row-major `(steps, n_rotors)`), checking that every speed is finite and
    /// `>= 0`.
    pub fn new(data: &'a [f64], n_rotors: usize) -> Result<Self> {
        if n_rotors == 0 || !data.len().is_multiple_of(n_rotors) {
            return Err(Error::shape(
                "u",
                format!("(steps, {n_rotors})"),
                format!("{} values", data.len()),
            ));
        }
        check_speeds(data, n_rotors, "u")?;
        Ok(Self {
            data,
            n_rotors,
            stride: n_rotors,
            steps: data.len() / n_rotors,
        })
    }

    /// The speeds in place: row `step` is `data[step * stride..][..n_rotors]`.
    pub(crate) fn rows(&self) -> (&'a [f64], usize) {
        (self.data, self.stride)
    }
}

/// The index of the first speed that is not finite and `>= 0`. Blocks are checked without an
/// early exit (so that the compiler vectorizes the test), then the bad block is searched.
fn first_bad_speed(data: &[f64]) -> Option<usize> {
    const BLOCK: usize = 1024;
    let ok = |u: f64| (0.0..=f64::MAX).contains(&u);
    let block = data
        .chunks(BLOCK)
        .position(|c| !c.iter().fold(true, |acc, &u| acc & ok(u)))?;
    let start = block * BLOCK;
    data[start..]
        .iter()
        .position(|&u| !ok(u))
        .map(|i| start + i)
}

/// The error for the bad speed `got` at `at` (e.g. `u[2, 3, 1]`).
fn bad_speed(at: String, got: f64) -> Error {
    Error::invalid(at, "a finite rotor speed >= 0 (rad/s)", got)
}

/// Checks finite, non-negative speeds in a row-major `(rows, n_rotors)` array; the error names
/// the first bad element as `name[row, rotor]`.
pub fn check_speeds(data: &[f64], n_rotors: usize, name: &str) -> Result<()> {
    if let Some(pos) = first_bad_speed(data) {
        let at = format!("{name}[{}, {}]", pos / n_rotors, pos % n_rotors);
        return Err(bad_speed(at, data[pos]));
    }
    Ok(())
}

impl RotorInput for HeldSpeeds<'_> {
    fn n_rotors(&self) -> usize {
        self.n_rotors
    }
    #[inline(always)]
    fn speed(&self, i: usize, step: usize, _t: f64) -> f64 {
        self.data[step * self.stride + i]
    }
    fn held_over_step(&self) -> bool {
        true
    }
    #[inline(always)]
    fn speed_rate(&self, _i: usize, _step: usize, _t: f64) -> f64 {
        0.0
    }
    fn steps(&self) -> Option<usize> {
        Some(self.steps)
    }
}

/// Per-rotor sinusoids `u_i(t) = offset_i + amplitude_i sin(omega_i t + phase_i)`, evaluated at
/// every stage time (the paper's inputs: docs/design.md section 5).
#[derive(Clone, Debug, PartialEq)]
pub struct Sinusoid {
    /// Offsets, rad/s.
    pub offset: Vec<f64>,
    /// Amplitudes, rad/s.
    pub amplitude: Vec<f64>,
    /// Angular frequencies, rad/s.
    pub omega: Vec<f64>,
    /// Phases, rad.
    pub phase: Vec<f64>,
}

impl Sinusoid {
    /// Builds a sinusoid input for `offset.len()` rotors; the other arguments have one value per
    /// rotor. Checks finiteness and that the speed can never be negative
    /// (`offset_i >= |amplitude_i|`).
    pub fn new(
        offset: Vec<f64>,
        amplitude: Vec<f64>,
        omega: Vec<f64>,
        phase: Vec<f64>,
    ) -> Result<Self> {
        let n = offset.len();
        if n == 0 {
            return Err(Error::shape(
                "offset",
                "(n_rotors,) with n_rotors >= 1",
                "(0,)",
            ));
        }
        for (name, v) in [
            ("amplitude", &amplitude),
            ("omega", &omega),
            ("phase", &phase),
        ] {
            if v.len() != n {
                return Err(Error::shape(
                    name,
                    format!("({n},)"),
                    format!("({},)", v.len()),
                ));
            }
        }
        for (name, v) in [
            ("offset", &offset),
            ("amplitude", &amplitude),
            ("omega", &omega),
            ("phase", &phase),
        ] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::invalid(
                    format!("{name}[{i}]"),
                    "a finite number",
                    v[i],
                ));
            }
        }
        for i in 0..n {
            if offset[i] < amplitude[i].abs() {
                return Err(Error::invalid(
                    format!("offset[{i}]"),
                    format!(
                        ">= |amplitude[{i}]| = {} so the rotor speed stays >= 0 (rad/s)",
                        amplitude[i].abs()
                    ),
                    offset[i],
                ));
            }
        }
        Ok(Self {
            offset,
            amplitude,
            omega,
            phase,
        })
    }

    /// The paper's inputs: `u = [475.9 + 0.1 sin t, 476.2 + 0.1 sin t, 476, 476.1]` rad/s.
    pub fn paper() -> Self {
        Self::new(
            vec![475.9, 476.2, 476.0, 476.1],
            vec![0.1, 0.1, 0.0, 0.0],
            vec![1.0; 4],
            vec![0.0; 4],
        )
        .expect("valid")
    }

    /// Rotor `i`'s sinusoid.
    #[inline(always)]
    pub(crate) fn rotor(&self, i: usize) -> SineRotor<f64> {
        let (amplitude, omega) = (self.amplitude[i], self.omega[i]);
        SineRotor {
            offset: self.offset[i],
            amplitude,
            omega,
            phase: self.phase[i],
            amplitude_omega: amplitude * omega,
        }
    }
}

/// One rotor's sinusoid, of one rotor (`f64`) or of one rotor per vector lane (the fast kernels
/// evaluate sinusoids in lanes):
///
/// ```text
/// u(t)     = offset + amplitude sin(omega t + phase)
/// u_dot(t) = (amplitude omega) cos(omega t + phase)
/// ```
///
/// with the same operations in the same order whatever the lanes, so the same roundings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SineRotor<T> {
    /// Offset, rad/s.
    pub offset: T,
    /// Amplitude, rad/s.
    pub amplitude: T,
    /// Angular frequency, rad/s.
    pub omega: T,
    /// Phase, rad.
    pub phase: T,
    /// `amplitude * omega`, rad/s^2.
    pub amplitude_omega: T,
}

impl<L: Lane> SineRotor<L> {
    /// `omega t + phase`, the argument of the sine and the cosine.
    #[inline(always)]
    pub(crate) fn argument(&self, t: L) -> L {
        sine_argument(self.omega, self.phase, t)
    }

    /// The speed `offset + amplitude sin` from `sin` of the argument.
    #[inline(always)]
    pub(crate) fn speed(&self, sin: L) -> L {
        self.offset + self.amplitude * sin
    }

    /// The speed's rate `(amplitude omega) cos` from `cos` of the argument.
    #[inline(always)]
    pub(crate) fn rate(&self, cos: L) -> L {
        self.amplitude_omega * cos
    }
}

/// `omega t + phase` (a product, then a sum), the argument of a sinusoid's sine and cosine.
#[inline(always)]
pub(crate) fn sine_argument<L: Lane>(omega: L, phase: L, t: L) -> L {
    omega * t + phase
}

impl RotorInput for Sinusoid {
    fn n_rotors(&self) -> usize {
        self.offset.len()
    }
    #[inline(always)]
    fn speed(&self, i: usize, _step: usize, t: f64) -> f64 {
        let r = self.rotor(i);
        r.speed(r.argument(t).sin())
    }
    #[inline(always)]
    fn speed_rate(&self, i: usize, _step: usize, t: f64) -> f64 {
        let r = self.rotor(i);
        r.rate(r.argument(t).cos())
    }
    fn steps(&self) -> Option<usize> {
        None
    }
    fn as_sinusoid(&self) -> Option<&Sinusoid> {
        Some(self)
    }
}

impl<T: RotorInput + ?Sized> RotorInput for &T {
    fn n_rotors(&self) -> usize {
        (**self).n_rotors()
    }
    #[inline(always)]
    fn speed(&self, i: usize, step: usize, t: f64) -> f64 {
        (**self).speed(i, step, t)
    }
    #[inline(always)]
    fn speed_rate(&self, i: usize, step: usize, t: f64) -> f64 {
        (**self).speed_rate(i, step, t)
    }
    fn steps(&self) -> Option<usize> {
        (**self).steps()
    }
    fn as_sinusoid(&self) -> Option<&Sinusoid> {
        (**self).as_sinusoid()
    }
    fn held_over_step(&self) -> bool {
        (**self).held_over_step()
    }
}

/// One input per trajectory of a batch.
pub trait InputBatch: Sync {
    /// The input of one trajectory.
    type Item<'a>: RotorInput
    where
        Self: 'a;
    /// Number of trajectories it has inputs for (`None`: the same input for any number).
    fn len(&self) -> Option<usize>;
    /// `true` when it has inputs for no trajectory.
    fn is_empty(&self) -> bool {
        self.len() == Some(0)
    }
    /// The input of trajectory `b`.
    fn get(&self, b: usize) -> Self::Item<'_>;
    /// Trajectory `b`'s speeds as held rows in place, if the batch is an array of them
    /// ([`HeldBatch`]): the fast kernels then gather them into lanes straight from memory
    /// (`rollout/inputs.rs`) rather than asking [`RotorInput::speed`] rotor by rotor. `None`
    /// (the default): ask.
    fn held_rows(&self, _b: usize) -> Option<HeldSpeeds<'_>> {
        None
    }
    /// Checks the speeds of trajectory `b` (of every trajectory: `None`) if they are still to
    /// be checked ([`HeldBatch::deferred`]); the error names the first bad one. `Ok` (the
    /// default) for inputs checked when they were made.
    fn check_deferred(&self, _b: Option<usize>) -> Result<()> {
        Ok(())
    }
}

/// The same input for every trajectory of a batch.
#[derive(Clone, Copy, Debug)]
pub struct Shared<I>(pub I);

impl<I: RotorInput> InputBatch for Shared<I> {
    type Item<'a>
        = &'a I
    where
        Self: 'a;
    fn len(&self) -> Option<usize> {
        None
    }
    fn get(&self, _b: usize) -> &I {
        &self.0
    }
}

/// Held speeds for a batch: `u[b, step, rotor]`, in memory row-major `(batch, steps,
/// n_rotors)` or, time-major, `(steps, batch, n_rotors)` ([`HeldBatch::time_major`]).
#[derive(Clone, Copy, Debug)]
pub struct HeldBatch<'a> {
    data: &'a [f64],
    batch: usize,
    steps: usize,
    n_rotors: usize,
    /// The speeds are checked by the rollout that reads them ([`HeldBatch::deferred`]).
    deferred: bool,
    /// `data` is `(steps, batch, n_rotors)`.
    time_major: bool,
}

impl<'a> HeldBatch<'a> {
    /// Wraps `data` of shape `(batch, steps, n_rotors)`, checking its length and every speed.
    pub fn new(data: &'a [f64], batch: usize, steps: usize, n_rotors: usize) -> Result<Self> {
        let held = Self::deferred(data, batch, steps, n_rotors)?;
        held.check_deferred(None)?;
        Ok(Self {
            deferred: false,
            ..held
        })
    }

    /// As [`HeldBatch::new`], checking the length now and the speeds only when a rollout
    /// reads them: the fast kernels test every row as they gather it (`rollout/inputs.rs`),
    /// every other path checks them all before it starts, and either fails with the error
    /// `new` would have returned (the first bad speed in row-major order, named
    /// `u[trajectory, step, rotor]`). One pass over the inputs fewer: for a large batch that
    /// pass is a tenth of the rollout or more (docs/design.md section 6, *Inputs checked as read*).
    pub fn deferred(data: &'a [f64], batch: usize, steps: usize, n_rotors: usize) -> Result<Self> {
        if data.len() != batch * steps * n_rotors || n_rotors == 0 {
            return Err(Error::shape(
                "u",
                format!("({batch}, {steps}, {n_rotors})"),
                format!("{} values", data.len()),
            ));
        }
        Ok(Self {
            data,
            batch,
            steps,
            n_rotors,
            deferred: true,
            time_major: false,
        })
    }

    /// As [`HeldBatch::deferred`], `data` time-major: row-major `(steps, batch, n_rotors)`, so
    /// `u[b, step, rotor]` is `data[(step * batch + b) * n_rotors + rotor]` (what numpy's
    /// `u.transpose(1, 0, 2)` of a C-contiguous `(steps, batch, n_rotors)` array views). A
    /// step's rows of neighbouring trajectories are neighbours in memory, as a chunk of the
    /// fast kernels reads them.
    pub fn time_major(
        data: &'a [f64],
        batch: usize,
        steps: usize,
        n_rotors: usize,
    ) -> Result<Self> {
        Ok(Self {
            time_major: true,
            ..Self::deferred(data, batch, steps, n_rotors)?
        })
    }

    /// The first bad speed of trajectory `b`: its step and rotor.
    fn first_bad(&self, b: usize) -> Option<(usize, usize)> {
        let rows = self.trajectory(b);
        let n = self.n_rotors;
        if rows.stride == n {
            let pos = first_bad_speed(&rows.data[..self.steps * n])?;
            return Some((pos / n, pos % n));
        }
        (0..self.steps).find_map(|t| {
            let at = t * rows.stride;
            first_bad_speed(&rows.data[at..at + n]).map(|i| (t, i))
        })
    }

    /// Trajectory `b`'s speeds in place.
    fn trajectory(&self, b: usize) -> HeldSpeeds<'a> {
        let n = self.n_rotors;
        let (from, stride) = if self.time_major {
            (b * n, self.batch * n)
        } else {
            (b * self.steps * n, n)
        };
        HeldSpeeds {
            data: &self.data[from.min(self.data.len())..],
            n_rotors: n,
            stride,
            steps: self.steps,
        }
    }
}

impl<'a> InputBatch for HeldBatch<'a> {
    type Item<'b>
        = HeldSpeeds<'b>
    where
        Self: 'b;
    fn len(&self) -> Option<usize> {
        Some(self.batch)
    }
    fn get(&self, b: usize) -> HeldSpeeds<'_> {
        self.trajectory(b)
    }
    fn held_rows(&self, b: usize) -> Option<HeldSpeeds<'_>> {
        Some(self.trajectory(b))
    }
    fn check_deferred(&self, b: Option<usize>) -> Result<()> {
        if !self.deferred {
            return Ok(());
        }
        let bad = match b {
            Some(b) => self.first_bad(b).map(|at| (b, at)),
            // Any bad speed at all (one pass in memory order), then the first in `u`'s order.
            None => first_bad_speed(self.data)
                .and_then(|_| (0..self.batch).find_map(|b| self.first_bad(b).map(|at| (b, at)))),
        };
        let Some((b, (step, rotor))) = bad else {
            return Ok(());
        };
        Err(bad_speed(
            format!("u[{b}, {step}, {rotor}]"),
            self.trajectory(b).speed(rotor, step, 0.0),
        ))
    }
}
