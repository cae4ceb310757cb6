//! Trim: the rotor speeds and attitude of a steady flight condition (docs/design.md section 8),
//! by Newton's method on the exact Jacobian of [`crate::jacobian`].
//!
//! A steady condition flies at the world velocity `v` (at the trim instant; heading `eta3 = 0`)
//! turning about the world vertical at the yaw rate `r`: the attitude relative to the turning
//! heading frame is constant, so
//!
//! ```text
//! p_dot = v,   eta_dot = (0, 0, r),   p_ddot = r e3 x v,   eta_ddot = 0
//! ```
//!
//! for the sequences whose first axis is `z` (`zyx`, `zxy`, `zxz`, `zyz`: `eta3` is the yaw,
//! `R = R_z(eta3) ...`; any sequence for `r = 0`; a turn also needs the world-frame linear drag
//! to be the same along x and y, else its force changes with the heading). With a first-order motor the rotors turn at
//! their command (`u_r_dot = 0`). The unknowns are the angles `eta` and the rotor speeds `u`;
//! the six equations are the rows `p_ddot`, `eta_ddot` of `f(q, u)` minus their targets.
//! Newton's step is the minimum-norm solution `J^+ r` (SVD), which resolves the directions the
//! conditions leave free (the heading; the extra rotors of a hexa- or octocopter) by not moving
//! along them, from hover (`eta = 0`, every rotor at the hover speed), with a backtracking
//! line search on `|r|`.
//!
//! Proper Euler sequences (`zxz`, `zyz`, ...) put their singularity at `eta2 = 0`, the level
//! attitude: hover and vertical climbs have no trim in them (an error naming the sequence);
//! a tilted condition (forward flight against the drag) has one.

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};
use crate::jacobian::{jacobian, state_dim};
use crate::models::State;
use crate::rollout::Simulator;

/// A steady flight condition.
#[derive(Clone, Debug, PartialEq)]
pub struct Trim {
    /// Canonical `q = [0, eta, v, eta_dot]`.
    pub q: State,
    /// The rotor speeds (and commands), rad/s.
    pub rotor_speeds: Vec<f64>,
    /// Newton iterations taken.
    pub iterations: usize,
    /// `max |r|` at the solution (m/s^2 and rad/s^2).
    pub residual: f64,
}

/// Newton's iterations before giving up.
pub const MAX_ITERATIONS: usize = 60;

/// The residual `max |r|` below which the condition is trimmed (m/s^2, rad/s^2).
pub const TOLERANCE: f64 = 1e-10;

/// The trim of `sim`'s model at world velocity `velocity` (m/s) and yaw rate `yaw_rate`
/// (rad/s), in a constant `wind` (m/s).
///
/// ```
/// use fastrotor_dynamics::{trim::trim, SimConfig, Simulator, Vehicle};
/// let veh = Vehicle::paper();
/// let hover = veh.hover_speed();
/// let sim = Simulator::new(veh, SimConfig::default()).unwrap();
/// let t = trim(&sim, [0.0; 3], 0.0, [0.0; 3]).unwrap();
/// assert!(t.rotor_speeds.iter().all(|u| (u - hover).abs() < 1e-9 * hover));
/// ```
pub fn trim(sim: &Simulator, velocity: [f64; 3], yaw_rate: f64, wind: [f64; 3]) -> Result<Trim> {
    let vehicle = sim.vehicle();
    let cfg = sim.config();
    let seq = cfg.options.sequence;
    for (name, v) in [("velocity", &velocity), ("wind", &wind)] {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::invalid(
                format!("{name}[{i}]"),
                "a finite number (m/s)",
                v[i],
            ));
        }
    }
    if !yaw_rate.is_finite() {
        return Err(Error::invalid(
            "yaw_rate",
            "a finite number (rad/s)",
            yaw_rate,
        ));
    }
    if yaw_rate != 0.0 && seq.axes()[0] != 2 {
        return Err(Error::invalid(
            "yaw_rate",
            format!(
                "0 for the sequence {seq} (a turn is trimmed for the sequences whose first \
                 axis is z, where eta3 is the heading: zyx, zxy, zxz, zyz)"
            ),
            yaw_rate,
        ));
    }
    let linear = vehicle.drag.linear;
    if yaw_rate != 0.0 && linear[0] != linear[1] {
        return Err(Error::invalid(
            "yaw_rate",
            format!(
                "0 for a linear drag that differs along world x and y (drag.linear = \
                 [{}, {}, {}]): its force changes with the heading, so no turn is steady",
                linear[0], linear[1], linear[2]
            ),
            yaw_rate,
        ));
    }
    let n = sim.mixer().n_rotors();
    // (T, M) = A (u_1^2, ..., u_n^2): without rank 4 no speeds set thrust and moments apart.
    let alloc = DMatrix::from_fn(4, n, |r, c| sim.mixer().matrix()[c][r]);
    let rank = alloc.rank(1e-12 * alloc.amax());
    if rank < 4 {
        return Err(Error::invalid(
            "vehicle",
            "rotors whose allocation matrix (thrust and moments per squared speed, 4 x n) has \
             rank 4",
            format!("a singular allocation of rank {rank}"),
        ));
    }
    let motor = vehicle.motor;
    let with_motor = !motor.is_ideal();
    let nz = state_dim(sim);
    let target = DVector::from_vec(vec![
        -yaw_rate * velocity[1],
        yaw_rate * velocity[0],
        0.0,
        0.0,
        0.0,
        0.0,
    ]);
    let state = |eta: &[f64]| {
        let mut q = State::zeros();
        q[3] = eta[0];
        q[4] = eta[1];
        q[5] = eta[2];
        q.fixed_rows_mut::<3>(6).copy_from_slice(&velocity);
        q[11] = yaw_rate;
        q
    };
    // The residual and its Jacobian in the unknowns (eta, u).
    let evaluate = |x: &DVector<f64>| -> Result<(DVector<f64>, DMatrix<f64>)> {
        let q = state(&x.as_slice()[..3]);
        let u = &x.as_slice()[3..];
        let lin = jacobian(sim, &q, u, with_motor.then_some(u), Some(wind))?;
        let r = lin.value.rows(6, 6) - &target;
        let mut j = DMatrix::zeros(6, 3 + n);
        j.columns_mut(0, 3).copy_from(&lin.a.view((6, 3), (6, 3)));
        let mut du = lin.b.rows(6, 6).into_owned();
        if with_motor {
            // The rotors turn at the command: d/du adds the speeds' columns.
            du += lin.a.view((6, 12), (6, nz - 12));
        }
        j.columns_mut(3, n).copy_from(&du);
        Ok((r, j))
    };
    let mut x = DVector::from_fn(
        3 + n,
        |i, _| if i < 3 { 0.0 } else { vehicle.hover_speed() },
    );
    if seq.is_proper() {
        // Level flight is singular for proper Euler angles (eta2 = 0): start a little off it.
        x[1] = 0.1;
    }
    let no_trim = |why: String| {
        Error::invalid(
            "velocity",
            format!("a steady flight condition the vehicle can sustain ({why})"),
            format!(
                "velocity [{}, {}, {}] m/s, yaw_rate {yaw_rate} rad/s",
                velocity[0], velocity[1], velocity[2]
            ),
        )
    };
    // Proper Euler angles (zxz, zyz, xyx, ...) have their singularity at eta2 = 0, which for
    // them is the level attitude (eta2 is the tilt of the thrust axis): every condition that
    // flies level (hover, a vertical climb, no horizontal drag force to tilt against) sits on
    // it, where W(eta) and J_R are singular and no trim exists in these coordinates.
    let proper_singular = |x: &DVector<f64>| {
        seq.is_proper()
            && seq.singularity_distance(&nalgebra::Vector3::new(x[0], x[1], x[2])) < 1e-3
    };
    let on_singularity = |x: &DVector<f64>| {
        Error::invalid(
            "sequence",
            format!(
                "a sequence whose Euler singularity is away from this trim's attitude: for the \
                 proper Euler sequence {seq} the middle angle is the tilt and eta2 = 0 (level \
                 flight: hover, a vertical climb) is its singularity, where W(eta) is singular; \
                 trim with a Tait-Bryan sequence such as zyx"
            ),
            format!("{seq}, driven to eta2 = {:e} rad", x[1]),
        )
    };
    let mut best = evaluate(&x).map_err(|e| no_trim(format!("no linearization at hover: {e}")))?;
    for iteration in 0..=MAX_ITERATIONS {
        let (r, j) = &best;
        let size = r.amax();
        if size <= TOLERANCE {
            let speeds = x.as_slice()[3..].to_vec();
            if let Some(i) = speeds.iter().position(|&u| u < 0.0) {
                return Err(no_trim(format!(
                    "rotor {i} would turn backwards, at {} rad/s",
                    speeds[i]
                )));
            }
            if with_motor
                && let Some(i) = speeds
                    .iter()
                    .position(|&u| u < motor.speed_min || u > motor.speed_max)
            {
                return Err(no_trim(format!(
                    "rotor {i} needs {} rad/s, outside the motor's [{}, {}] rad/s",
                    speeds[i], motor.speed_min, motor.speed_max
                )));
            }
            return Ok(Trim {
                q: state(&x.as_slice()[..3]),
                rotor_speeds: speeds,
                iterations: iteration,
                residual: size,
            });
        }
        if iteration == MAX_ITERATIONS {
            break;
        }
        let step = j
            .clone()
            .svd(true, true)
            .solve(r, 1e-12 * j.amax())
            .map_err(|e| no_trim(format!("singular Newton system: {e}")))?;
        // Backtracking: halve the step until the residual decreases.
        let mut scale = 1.0;
        let mut accepted = None;
        while scale > 1e-6 {
            let trial = &x - &step * scale;
            if let Ok(next) = evaluate(&trial)
                && next.0.amax() < size
                && next.0.iter().all(|v| v.is_finite())
            {
                accepted = Some((trial, next));
                break;
            }
            scale *= 0.5;
        }
        match accepted {
            Some((trial, next)) => {
                x = trial;
                best = next;
            }
            None if proper_singular(&x) => return Err(on_singularity(&x)),
            None => {
                return Err(no_trim(format!(
                    "Newton's method stalls at residual {size:e} (tilt {:.3} rad): no nearby \
                     attitude and rotor speeds balance the forces",
                    x[0].hypot(x[1])
                )))
            }
        }
    }
    if proper_singular(&x) {
        return Err(on_singularity(&x));
    }
    Err(no_trim(format!(
        "Newton's method did not converge in {MAX_ITERATIONS} iterations (residual {:e})",
        best.0.amax()
    )))
}
