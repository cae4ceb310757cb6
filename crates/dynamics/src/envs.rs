//! The per-step arithmetic of the reinforcement-learning environments (`fastrotor.envs`,
//! issue 12), for all `B` environments of a batch in one call: how an action becomes rotor
//! speeds ([`map_actions`]), and how the stepped vehicles become the observation, the reward and
//! the episode flags ([`evaluate`]). The stepping itself is the [`Stepper`](crate::Stepper)'s;
//! the episode bookkeeping (seeding, resets, domain randomization) stays with the caller.
//!
//! Plain slices in, slices out: every per-environment array is row-major with `B` rows, checked
//! for its length before any work, and a batch of [`PARALLEL_ROWS`] rows or more is shared out
//! over rayon's pool in chunks of [`CHUNK_ROWS`] rows (each row's arithmetic is independent, so
//! the result does not depend on the split). No allocation.
//!
//! # Inputs
//!
//! The state of environment `b` is its **frame** row (`FRAME` = 18 values, the layout of the
//! stepper's frame readout): `[p (3), v (3), R (9), omega (3)]`, the position and the velocity
//! in the world frame (m, m/s), the rotation body to world row-major (`x_world = R x_body`,
//! docs/design.md section 1.1) and the body rates (rad/s, `omega = W(eta) eta_dot`, paper
//! eq. 9, section 1.3). A row with any non-finite value is a trajectory the stepper stopped
//! (it reads NaN): it is **terminated** and read as the vehicle at rest at the origin, level
//! (`p = v = omega = 0`, `R = I`), so that its observation stays finite.
//!
//! # Actions ([`map_actions`])
//!
//! An action `a` (`A` values, [`EnvSpec::action_size`]) is clipped to `[-1, 1]` (the clipped
//! values are written out: the next observation's "last action"), then, by [`ActionMode`]:
//!
//! - [`ActionMode::RotorSpeeds`] (`A = n`): `u_i = (0.5 a_i + 1) u_hover` rad/s, so `a = 0`
//!   hovers and the thrust `k u^2` spans `0.25 .. 2.25` times the weight.
//! - [`ActionMode::Ctbr`] (`A = 4`), collective thrust and body rates through a proportional
//!   rate controller with the gyroscopic feed-forward of the Newton-Euler rotation equation
//!   (paper eq. 3, `J omega_dot + omega x J omega = M`):
//!
//!   ```text
//!   T = m g (1 + a_0),   omega_cmd = 4 rad/s (a_1, a_2, a_3),
//!   M = J (15 (omega_cmd - omega)) + omega x (J omega),
//!   u_i = sqrt(clamp((A^+ [T, M])_i, 0, (2 u_hover)^2))
//!   ```
//!
//!   with `A` the allocation matrix (`(T, M) = A u^2`, docs/design.md section 2) of the
//!   environment's vehicle and `A^+` its pseudo-inverse, both given by the caller, and `omega`
//!   from the frame row of the current state.
//!
//! # Observation, reward, flags ([`evaluate`])
//!
//! With the reference `p_ref(t), p_dot_ref(t)` of the [`Task`] at the environment's time
//! `t = steps * step_time` (steps since its reset):
//!
//! - **observation** (`f32`, [`EnvSpec::obs_size`] = `18 + A (+ n)` values):
//!   `[e_p = p - p_ref (3), e_v = v - p_dot_ref (3), R (9), omega (3), a_last (A)]`, and with
//!   first-order motors the motor speeds relative to hover `u_i / u_hover - 1` (n; NaN read as
//!   0); every value clipped to `[-OBS_BOUND, OBS_BOUND]` in `f64`, then rounded to `f32`.
//! - **reward**: `exp(-(|e_p| + 0.1 |e_v| + 0.05 |omega| + 0.01 |a_last|^2))` (Euclidean norms, the
//!   unclipped values), in `(0, 1]`; 0 (and terminated) should it not be finite.
//! - **terminated**: a stopped trajectory, `p_z < 0` (below the ground), `|e_p|_inf > box`, or
//!   `R_33 < cos(max_tilt)` (`R_33` is the cosine of the angle between body z and world z).
//! - **truncated**: `steps >= max_episode_steps` and not terminated.
//! - rows being reset (`resetting`, the next-step autoreset): reward 0, neither flag (their
//!   observation is their episode's first).

// Per-row loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

use crate::error::{Error, Result, G};

/// Values in a frame row: `p (3), v_world (3), R row-major (9), omega_body (3)`.
pub const FRAME: usize = 18;
/// Observations are clipped to `[-OBS_BOUND, OBS_BOUND]`.
pub const OBS_BOUND: f64 = 100.0;
/// Rotor-speed actions: `u = (SPEED_SPAN a + 1) u_hover`.
pub const SPEED_SPAN: f64 = 0.5;
/// The body-rate command at a full action, rad/s.
pub const MAX_RATE: f64 = 4.0;
/// The rate controller's proportional gain, 1/s.
pub const RATE_GAIN: f64 = 15.0;
/// The reward's weights of `|e_p|`, `|e_v|`, `|omega|` and `|a|^2`.
pub const REWARD_WEIGHTS: [f64; 4] = [1.0, 0.1, 0.05, 0.01];
/// Batches of at least this many rows are shared out over rayon's pool. A row costs 30-150 ns
/// (benches/rl.py); below this, handing chunks to the pool and waiting for them costs more than
/// it saves, and on a loaded machine a descheduled worker stalls the whole call
/// (benches/rl.py --parts: 1.2-4 ms per call at B = 1024 with 2 threads at load 7-10, against
/// 0.15-0.25 ms of CPU time on one thread).
pub const PARALLEL_ROWS: usize = 4096;
/// Rows per task of a shared-out batch.
pub const CHUNK_ROWS: usize = 256;

/// A stopped trajectory's frame row as it is read: at rest at the origin, level.
const REST: [f64; FRAME] = [
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
];

/// How an action becomes rotor speeds (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActionMode {
    /// Normalized rotor speeds, one per rotor.
    RotorSpeeds,
    /// Collective thrust and body rates through the rate controller (4 values).
    Ctbr,
}

impl ActionMode {
    /// The names [`ActionMode::from_name`] accepts.
    pub const NAMES: [&str; 2] = ["rotor_speeds", "ctbr"];

    /// `"rotor_speeds"` or `"ctbr"`.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "rotor_speeds" => Ok(Self::RotorSpeeds),
            "ctbr" => Ok(Self::Ctbr),
            other => Err(Error::invalid(
                "action_mode",
                "one of 'rotor_speeds', 'ctbr'",
                format!("{other:?}"),
            )),
        }
    }
}

/// The reference an environment's vehicle must follow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Task {
    /// Hold `position` (m, world frame) at rest.
    Hover {
        /// The set point, m.
        position: [f64; 3],
    },
    /// A helix about the world z axis, with a phase `phi` per environment:
    /// `p_ref(t) = (r cos(w t + phi), r sin(w t + phi), height + climb t)`,
    /// `p_dot_ref(t) = (-r w sin(w t + phi), r w cos(w t + phi), climb)`.
    Helix {
        /// `r`, m.
        radius: f64,
        /// `w`, rad/s.
        rate: f64,
        /// The height at `t = 0`, m.
        height: f64,
        /// The climb rate, m/s.
        climb: f64,
    },
}

impl Task {
    /// `(p_ref, p_dot_ref)` at time `t` (s) for the phase `phase` (rad; the helix only).
    pub fn reference(&self, t: f64, phase: f64) -> ([f64; 3], [f64; 3]) {
        match *self {
            Self::Hover { position } => (position, [0.0; 3]),
            Self::Helix {
                radius: r,
                rate: w,
                height,
                climb,
            } => {
                let (s, c) = (w * t + phase).sin_cos();
                (
                    [r * c, r * s, height + climb * t],
                    [-r * w * s, r * w * c, climb],
                )
            }
        }
    }
}

/// The fixed settings of a batch of environments (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvSpec {
    /// Rotors per vehicle (the width of a row of rotor speeds).
    pub n_rotors: usize,
    /// How actions become rotor speeds.
    pub action_mode: ActionMode,
    /// Whether the vehicles have first-order motors (their speeds are observed).
    pub motor: bool,
    /// The reference.
    pub task: Task,
    /// Seconds per environment step (the stepper's `dt` times its steps per action).
    pub step_time: f64,
    /// The half-width of the box around the reference, m (`|e_p|_inf > box` terminates).
    pub box_half_width: f64,
    /// The largest tilt, rad, in `(0, pi]`.
    pub max_tilt: f64,
    /// Steps per episode before truncation.
    pub max_episode_steps: u64,
}

impl EnvSpec {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        if self.n_rotors == 0 {
            return Err(Error::invalid("n_rotors", "at least 1", 0));
        }
        if self.action_mode == ActionMode::Ctbr && self.n_rotors < 4 {
            // Fewer rotors than wrench components: the allocation cannot follow the controller.
            return Err(Error::invalid(
                "action_mode",
                "'rotor_speeds' for a vehicle of fewer than 4 rotors ('ctbr' allocates a 4-component wrench)",
                format!("'ctbr' with {} rotors", self.n_rotors),
            ));
        }
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(name, "a finite number > 0", G(v)))
            }
        };
        positive("step_time", self.step_time)?;
        positive("box", self.box_half_width)?;
        if !(self.max_tilt > 0.0 && self.max_tilt <= std::f64::consts::PI) {
            return Err(Error::invalid(
                "max_tilt",
                "an angle in (0, pi] rad",
                G(self.max_tilt),
            ));
        }
        if self.max_episode_steps == 0 {
            return Err(Error::invalid("max_episode_steps", "at least 1", 0));
        }
        match self.task {
            Task::Hover { position } if !position.iter().all(|x| x.is_finite()) => Err(
                Error::invalid("position", "finite values", format!("{position:?}")),
            ),
            Task::Helix {
                radius,
                rate,
                height,
                climb,
            } if ![radius, rate, height, climb].iter().all(|x| x.is_finite()) => {
                Err(Error::invalid(
                    "helix",
                    "finite radius, rate, height and climb",
                    format!("{:?}", (radius, rate, height, climb)),
                ))
            }
            _ => Ok(()),
        }
    }

    /// Values per action: `n_rotors` for rotor speeds, 4 for `ctbr`.
    pub fn action_size(&self) -> usize {
        match self.action_mode {
            ActionMode::RotorSpeeds => self.n_rotors,
            ActionMode::Ctbr => 4,
        }
    }

    /// Values per observation: `18 + A`, plus `n_rotors` with first-order motors.
    pub fn obs_size(&self) -> usize {
        FRAME + self.action_size() + if self.motor { self.n_rotors } else { 0 }
    }
}

/// The vehicle-derived values of each environment (`B` rows each), as the actions need them.
#[derive(Clone, Copy, Debug)]
pub struct EnvVehicles<'a> {
    /// Hover speed `sqrt(m g / (n k))`, rad/s (B); its length is the batch size `B`.
    pub hover: &'a [f64],
    /// Weight `m g`, N (B).
    pub weight: &'a [f64],
    /// Inertia `J`, body axes, row-major (B x 9).
    pub inertia: &'a [f64],
    /// The allocation matrix's pseudo-inverse `A^+` (n x 4 each, row-major; B x n x 4).
    pub alloc_pinv: &'a [f64],
}

/// What [`evaluate`] reads (`B` rows each, `B` the length of `hover`).
#[derive(Clone, Copy, Debug)]
pub struct StepInputs<'a> {
    /// Frame rows (B x 18, module docs).
    pub frame: &'a [f64],
    /// The hover speed of each vehicle, rad/s (B).
    pub hover: &'a [f64],
    /// The motor speeds, rad/s (B x n): `Some` exactly with first-order motors.
    pub rotor_speeds: Option<&'a [f64]>,
    /// The clipped action applied in the step just taken (B x A; zeros for a reset row).
    pub last_action: &'a [f64],
    /// Environment steps since each environment's reset (B).
    pub steps: &'a [i64],
    /// The helix phase of each environment, rad (B; may be empty for [`Task::Hover`]).
    pub phase: &'a [f64],
    /// The environments whose episode starts at this step (B), if any.
    pub resetting: Option<&'a [bool]>,
}

/// What [`evaluate`] writes (`B` rows each).
#[derive(Debug)]
pub struct StepOutputs<'a> {
    /// Observations (B x [`EnvSpec::obs_size`]).
    pub obs: &'a mut [f32],
    /// Rewards (B).
    pub reward: &'a mut [f64],
    /// Episode ended in a terminal state (B).
    pub terminated: &'a mut [bool],
    /// Episode cut by the time limit (B).
    pub truncated: &'a mut [bool],
}

fn check_len(name: &str, len: usize, rows: usize, per: usize, what: &str) -> Result<()> {
    if len == rows * per {
        Ok(())
    } else {
        Err(Error::shape(
            name,
            format!("{} values ({rows} rows of {per}: {what})", rows * per),
            format!("{len} values"),
        ))
    }
}

/// `x` clipped to `[-1, 1]`.
fn clip_action(x: f64) -> f64 {
    x.clamp(-1.0, 1.0)
}

/// `m v` for the row-major 3x3 `m`.
fn mat3_vec(m: &[f64], v: [f64; 3]) -> [f64; 3] {
    [
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    ]
}

/// The frame row `b` as it is read: the rest row for a stopped one (one with a non-finite
/// value), and whether it was. The check is an `&` over every value (no short-circuit, no
/// chain of sums), the row is not copied.
#[inline(always)]
fn frame_row(frame: &[f64], b: usize) -> (&[f64; FRAME], bool) {
    let row: &[f64; FRAME] = frame[b * FRAME..(b + 1) * FRAME]
        .try_into()
        .expect("a frame row is FRAME values");
    let finite = row.iter().fold(true, |ok, x| ok & x.is_finite());
    (if finite { row } else { &REST }, !finite)
}

/// Rotor speeds (B x n) of the actions (B x A) into `speeds`, the clipped actions into
/// `applied` (B x A), for [`EnvSpec`] `spec` (module docs, "Actions"). `frame` (B x 18, the
/// current state's) is read by the rate controller ([`ActionMode::Ctbr`]) only and may be empty
/// for [`ActionMode::RotorSpeeds`].
///
/// Errors (before anything is written): a slice of the wrong length, naming it; a non-finite
/// action, naming its row and column.
pub fn map_actions<T: Copy + Into<f64> + Sync>(
    spec: &EnvSpec,
    vehicles: &EnvVehicles<'_>,
    actions: &[T],
    frame: &[f64],
    applied: &mut [f64],
    speeds: &mut [f64],
) -> Result<()> {
    let (b, n, na) = (vehicles.hover.len(), spec.n_rotors, spec.action_size());
    check_len("actions", actions.len(), b, na, "batch x action size")?;
    check_len("weight", vehicles.weight.len(), b, 1, "batch")?;
    check_len("inertia", vehicles.inertia.len(), b, 9, "batch x 3 x 3")?;
    check_len(
        "alloc_pinv",
        vehicles.alloc_pinv.len(),
        b,
        n * 4,
        "batch x n_rotors x 4",
    )?;
    if spec.action_mode == ActionMode::Ctbr || !frame.is_empty() {
        check_len("frame", frame.len(), b, FRAME, "batch x 18")?;
    }
    check_len("applied", applied.len(), b, na, "batch x action size")?;
    check_len("speeds", speeds.len(), b, n, "batch x n_rotors")?;
    // A branch-free pass first (it vectorizes), the search only on failure.
    if !actions
        .iter()
        .fold(true, |ok, &x| ok & x.into().is_finite())
    {
        let k = actions
            .iter()
            .position(|&x| !x.into().is_finite())
            .unwrap_or(0);
        return Err(Error::invalid(
            "actions",
            "finite values",
            format!(
                "{} at row {}, column {}",
                G(actions[k].into()),
                k / na,
                k % na
            ),
        ));
    }
    let work = |first: usize, (applied, speeds): (&mut [f64], &mut [f64])| {
        for k in 0..applied.len() / na {
            let row = first + k;
            let (ap, u) = (
                &mut applied[k * na..(k + 1) * na],
                &mut speeds[k * n..(k + 1) * n],
            );
            let a = &actions[row * na..(row + 1) * na];
            for i in 0..na {
                ap[i] = clip_action(a[i].into());
            }
            act_row(spec, vehicles, frame, row, ap, u);
        }
    };
    if b >= PARALLEL_ROWS {
        applied
            .par_chunks_mut(CHUNK_ROWS * na)
            .zip(speeds.par_chunks_mut(CHUNK_ROWS * n))
            .enumerate()
            .for_each(|(k, chunk)| work(k * CHUNK_ROWS, chunk));
    } else {
        work(0, (applied, speeds));
    }
    Ok(())
}

/// The rotor speeds `u` of environment `b` for its clipped action `a` (module docs).
fn act_row(spec: &EnvSpec, v: &EnvVehicles<'_>, frame: &[f64], b: usize, a: &[f64], u: &mut [f64]) {
    let hover = v.hover[b];
    match spec.action_mode {
        ActionMode::RotorSpeeds => {
            for i in 0..u.len() {
                u[i] = (a[i] * SPEED_SPAN + 1.0) * hover;
            }
        }
        ActionMode::Ctbr => {
            let row = frame_row(frame, b).0;
            let w = [row[15], row[16], row[17]];
            let j = &v.inertia[b * 9..(b + 1) * 9];
            let jw = mat3_vec(j, w);
            let error = [
                RATE_GAIN * (MAX_RATE * a[1] - w[0]),
                RATE_GAIN * (MAX_RATE * a[2] - w[1]),
                RATE_GAIN * (MAX_RATE * a[3] - w[2]),
            ];
            let je = mat3_vec(j, error);
            // M = J (15 (omega_cmd - omega)) + omega x J omega (paper eq. 3 solved for M).
            let wrench = [
                v.weight[b] * (1.0 + a[0]),
                je[0] + (w[1] * jw[2] - w[2] * jw[1]),
                je[1] + (w[2] * jw[0] - w[0] * jw[2]),
                je[2] + (w[0] * jw[1] - w[1] * jw[0]),
            ];
            let top = (2.0 * hover) * (2.0 * hover);
            let n = u.len();
            let pinv = &v.alloc_pinv[b * n * 4..(b + 1) * n * 4];
            for (u, p) in u.iter_mut().zip(pinv.chunks_exact(4)) {
                let squared =
                    p[0] * wrench[0] + p[1] * wrench[1] + p[2] * wrench[2] + p[3] * wrench[3];
                *u = squared.clamp(0.0, top).sqrt();
            }
        }
    }
}

/// The observation, reward and flags of every environment (module docs, "Observation, reward,
/// flags") into `out`.
///
/// Errors (before anything is written): a slice of the wrong length, or rotor speeds given
/// without first-order motors or missing with them, naming the argument.
pub fn evaluate(spec: &EnvSpec, input: &StepInputs<'_>, out: StepOutputs<'_>) -> Result<()> {
    let (b, n, na, no) = (
        input.hover.len(),
        spec.n_rotors,
        spec.action_size(),
        spec.obs_size(),
    );
    check_len("frame", input.frame.len(), b, FRAME, "batch x 18")?;
    match (spec.motor, input.rotor_speeds) {
        (true, Some(u)) => check_len("rotor_speeds", u.len(), b, n, "batch x n_rotors")?,
        (true, None) => {
            return Err(Error::invalid(
                "rotor_speeds",
                "the motor speeds (first-order motors)",
                "None",
            ));
        }
        (false, Some(_)) => {
            return Err(Error::invalid(
                "rotor_speeds",
                "None (ideal motors: the speeds are the commands)",
                "an array",
            ));
        }
        (false, None) => {}
    }
    check_len(
        "last_action",
        input.last_action.len(),
        b,
        na,
        "batch x action size",
    )?;
    check_len("steps", input.steps.len(), b, 1, "batch")?;
    if matches!(spec.task, Task::Helix { .. }) || !input.phase.is_empty() {
        check_len("phase", input.phase.len(), b, 1, "batch")?;
    }
    if let Some(r) = input.resetting {
        check_len("resetting", r.len(), b, 1, "batch")?;
    }
    check_len("obs", out.obs.len(), b, no, "batch x observation size")?;
    check_len("reward", out.reward.len(), b, 1, "batch")?;
    check_len("terminated", out.terminated.len(), b, 1, "batch")?;
    check_len("truncated", out.truncated.len(), b, 1, "batch")?;
    let cos_tilt = spec.max_tilt.cos();
    type Chunk<'c> = (&'c mut [f32], &'c mut [f64], &'c mut [bool], &'c mut [bool]);
    let work = |first: usize, (obs, reward, terminated, truncated): Chunk<'_>| {
        for k in 0..reward.len() {
            let o = &mut obs[k * no..(k + 1) * no];
            (reward[k], terminated[k], truncated[k]) =
                evaluate_row(spec, input, cos_tilt, first + k, o);
        }
    };
    let StepOutputs {
        obs,
        reward,
        terminated,
        truncated,
    } = out;
    if b >= PARALLEL_ROWS {
        (
            obs.par_chunks_mut(CHUNK_ROWS * no),
            reward.par_chunks_mut(CHUNK_ROWS),
            terminated.par_chunks_mut(CHUNK_ROWS),
            truncated.par_chunks_mut(CHUNK_ROWS),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(k, chunk)| work(k * CHUNK_ROWS, chunk));
    } else {
        work(0, (obs, reward, terminated, truncated));
    }
    Ok(())
}

/// `(reward, terminated, truncated)` of environment `b`, its observation into `obs`. Written
/// over fixed-size arrays (no chained iterators), so that the compiler unrolls and vectorizes
/// the copies and clips.
#[inline]
fn evaluate_row(
    spec: &EnvSpec,
    input: &StepInputs<'_>,
    cos_tilt: f64,
    b: usize,
    obs: &mut [f32],
) -> (f64, bool, bool) {
    let (o, stopped) = frame_row(input.frame, b);
    let below = o[2] < 0.0; // below the ground
    let steps = input.steps[b];
    let phase = input.phase.get(b).copied().unwrap_or(0.0);
    let (p_ref, v_ref) = spec.task.reference(steps as f64 * spec.step_time, phase);
    let e_p = [o[0] - p_ref[0], o[1] - p_ref[1], o[2] - p_ref[2]];
    let e_v = [o[3] - v_ref[0], o[4] - v_ref[1], o[5] - v_ref[2]];
    let na = spec.action_size();
    let a = &input.last_action[b * na..(b + 1) * na];
    let put = |x: f64| x.clamp(-OBS_BOUND, OBS_BOUND) as f32;
    // Index loops over fixed lengths: per-row iterator adaptors (zip) can stay out of line.
    let (head, tail) = obs.split_at_mut(FRAME);
    for k in 0..3 {
        head[k] = put(e_p[k]);
        head[3 + k] = put(e_v[k]);
    }
    for k in 6..FRAME {
        head[k] = put(o[k]);
    }
    for k in 0..na {
        tail[k] = put(a[k]);
    }
    if let Some(u) = input.rotor_speeds {
        let n = spec.n_rotors;
        let (u, motors) = (&u[b * n..(b + 1) * n], &mut tail[na..na + n]);
        let hover = input.hover[b];
        for i in 0..n {
            let relative = u[i] / hover - 1.0;
            motors[i] = put(if relative.is_nan() { 0.0 } else { relative });
        }
    }
    if input.resetting.is_some_and(|r| r[b]) {
        return (0.0, false, false);
    }
    let squares = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
    let [wp, wv, ww, wa] = REWARD_WEIGHTS;
    let cost = wp * squares(&e_p).sqrt()
        + wv * squares(&e_v).sqrt()
        + ww * squares(&o[15..FRAME]).sqrt()
        + wa * squares(a);
    let reward = (-cost).exp();
    let outside = e_p[0].abs().max(e_p[1].abs()).max(e_p[2].abs()) > spec.box_half_width;
    let terminated = stopped || below || outside || o[14] < cos_tilt || !reward.is_finite();
    let reward = if reward.is_finite() { reward } else { 0.0 };
    let truncated = !terminated && steps >= 0 && steps as u64 >= spec.max_episode_steps;
    (reward, terminated, truncated)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vehicle;
    use nalgebra::DMatrix;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn spec(action_mode: ActionMode, motor: bool, task: Task) -> EnvSpec {
        EnvSpec {
            n_rotors: 4,
            action_mode,
            motor,
            task,
            step_time: 0.01,
            box_half_width: 3.0,
            max_tilt: 1.2,
            max_episode_steps: 5,
        }
    }

    const HOVER: Task = Task::Hover {
        position: [0.0, 0.0, 2.0],
    };
    const HELIX: Task = Task::Helix {
        radius: 1.5,
        rate: 0.5,
        height: 2.0,
        climb: 0.1,
    };

    /// The paper vehicle's values, `b` times: hover, weight, inertia, pseudo-inverse.
    fn fleet(b: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let v = Vehicle::paper();
        let cols = v.mixer().unwrap().matrix();
        let a = DMatrix::from_fn(4, cols.len(), |r, c| cols[c][r]);
        let pinv = a.pseudo_inverse(1e-15).unwrap();
        let pinv_rows: Vec<f64> = (0..4)
            .flat_map(|i| (0..4).map(move |k| (i, k)))
            .map(|(i, k)| pinv[(i, k)])
            .collect();
        let j: Vec<f64> = (0..9).map(|k| v.inertia[(k / 3, k % 3)]).collect();
        (
            vec![v.hover_speed(); b],
            vec![v.mass * v.gravity; b],
            j.repeat(b),
            pinv_rows.repeat(b),
        )
    }

    /// The [`EnvVehicles`] of [`fleet`]'s arrays.
    fn vehicles<'a>(h: &'a [f64], w: &'a [f64], j: &'a [f64], pinv: &'a [f64]) -> EnvVehicles<'a> {
        EnvVehicles {
            hover: h,
            weight: w,
            inertia: j,
            alloc_pinv: pinv,
        }
    }

    fn level(p: [f64; 3]) -> Vec<f64> {
        let mut f = REST.to_vec();
        f[..3].copy_from_slice(&p);
        f
    }

    #[test]
    fn rotor_speed_actions_scale_hover_and_are_clipped() {
        let (h, w, j, pinv) = fleet(2);
        let veh = vehicles(&h, &w, &j, &pinv);
        let s = spec(ActionMode::RotorSpeeds, false, HOVER);
        let a = [0.0_f32, 1.0, -1.0, 3.0, 0.5, -0.5, -7.0, 0.25];
        let (mut applied, mut u) = (vec![0.0; 8], vec![0.0; 8]);
        map_actions(&s, &veh, &a, &[], &mut applied, &mut u).unwrap();
        assert_eq!(applied, [0.0, 1.0, -1.0, 1.0, 0.5, -0.5, -1.0, 0.25]);
        for (u, x) in u.iter().zip(&applied) {
            assert_eq!(*u, (0.5 * x + 1.0) * h[0]);
        }
    }

    #[test]
    fn the_rate_controller_hovers_at_rest_and_turns_towards_its_command() {
        let (h, w, j, pinv) = fleet(2);
        let veh = vehicles(&h, &w, &j, &pinv);
        let s = spec(ActionMode::Ctbr, false, HOVER);
        let frame = [level([0.0, 0.0, 2.0]), level([0.0, 0.0, 2.0])].concat();
        let a = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.02];
        let (mut applied, mut u) = (vec![0.0; 8], vec![0.0; 8]);
        map_actions(&s, &veh, &a, &frame, &mut applied, &mut u).unwrap();
        for x in &u[..4] {
            assert!((x / h[0] - 1.0).abs() < 1e-12, "{u:?}");
        }
        // A yaw-rate command (small: no speed clipped): the allocated speeds make the commanded
        // yaw moment, J_zz 15 (4 * 0.02) rad/s^2.
        let v = Vehicle::paper();
        let cols = v.mixer().unwrap().matrix();
        let wrench: Vec<f64> = (0..4)
            .map(|r| (0..4).map(|i| cols[i][r] * u[4 + i] * u[4 + i]).sum())
            .collect();
        let expected = [
            v.mass * v.gravity,
            0.0,
            0.0,
            v.inertia[(2, 2)] * 15.0 * 0.08,
        ];
        for (got, want) in wrench.iter().zip(expected) {
            assert!((got - want).abs() < 1e-9 * (1.0 + want.abs()), "{wrench:?}");
        }
    }

    #[test]
    fn at_the_reference_at_rest_the_reward_is_one_and_nothing_ends() {
        let s = spec(ActionMode::RotorSpeeds, false, HOVER);
        let frame = level([0.0, 0.0, 2.0]);
        let (mut obs, mut r, mut te, mut tr) = (vec![9.0_f32; 22], [0.0], [true], [true]);
        let input = StepInputs {
            frame: &frame,
            hover: &[400.0],
            rotor_speeds: None,
            last_action: &[0.0; 4],
            steps: &[1],
            phase: &[],
            resetting: None,
        };
        let out = StepOutputs {
            obs: &mut obs,
            reward: &mut r,
            terminated: &mut te,
            truncated: &mut tr,
        };
        evaluate(&s, &input, out).unwrap();
        assert_eq!((r[0], te[0], tr[0]), (1.0, false, false));
        let mut want = vec![0.0_f32; 22];
        for k in [6, 10, 14] {
            want[k] = 1.0;
        }
        assert_eq!(obs, want);
    }

    /// One evaluation of `frame` rows, returned.
    fn run(s: &EnvSpec, input: StepInputs<'_>) -> (Vec<f32>, Vec<f64>, Vec<bool>, Vec<bool>) {
        let b = input.hover.len();
        let mut o = (
            vec![0.0; b * s.obs_size()],
            vec![0.0; b],
            vec![false; b],
            vec![false; b],
        );
        let out = StepOutputs {
            obs: &mut o.0,
            reward: &mut o.1,
            terminated: &mut o.2,
            truncated: &mut o.3,
        };
        evaluate(s, &input, out).unwrap();
        o
    }

    #[test]
    fn each_flag_has_its_cause() {
        let s = spec(ActionMode::RotorSpeeds, false, HOVER);
        let tilt = |t: f64| {
            let mut f = level([0.0, 0.0, 2.0]);
            // About body x by t: R = R_x(t), R_33 = cos t.
            f[10] = t.cos();
            f[11] = -t.sin();
            f[13] = t.sin();
            f[14] = t.cos();
            f
        };
        let mut nan = level([0.0, 0.0, 2.0]);
        nan[7] = f64::NAN;
        let rows = [
            level([0.0, 0.0, 2.0]),  // fine
            level([0.0, 0.0, -0.1]), // below the ground (and 2.1 m away: inside the box)
            level([3.1, 0.0, 2.0]),  // outside the box
            tilt(1.19),              // tilted less than 1.2
            tilt(1.21),              // tilted more
            nan,                     // stopped
            level([0.0, 0.0, 2.0]),  // the time limit
            level([0.0, 0.0, -1.0]), // being reset: no flag
        ];
        let b = rows.len();
        let frame = rows.concat();
        let mut steps = vec![1_i64; b];
        steps[6] = 5;
        let mut resetting = vec![false; b];
        resetting[7] = true;
        let input = StepInputs {
            frame: &frame,
            hover: &vec![400.0; b],
            rotor_speeds: None,
            last_action: &vec![0.5; b * 4],
            steps: &steps,
            phase: &[],
            resetting: Some(&resetting),
        };
        let (obs, reward, te, tr) = run(&s, input);
        assert_eq!(te, [false, true, true, false, true, true, false, false]);
        assert_eq!(tr, [false, false, false, false, false, false, true, false]);
        assert_eq!(reward[7], 0.0);
        assert!(
            reward[..7].iter().all(|r| *r > 0.0 && *r < 1.0),
            "{reward:?}"
        );
        // The stopped row reads as level at rest at the origin.
        let o = &obs[5 * 22..6 * 22];
        assert_eq!(&o[..3], &[0.0, 0.0, -2.0]);
        assert_eq!(&o[6..15], &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn motors_are_observed_relative_to_hover_and_nan_reads_zero() {
        let s = spec(ActionMode::RotorSpeeds, true, HOVER);
        let frame = [level([0.0, 0.0, 2.0]), level([0.0, 0.0, 2.0])].concat();
        let speeds = [400.0, 600.0, 200.0, 1e9, f64::NAN, 0.0, 400.0, 400.0];
        let input = StepInputs {
            frame: &frame,
            hover: &[400.0, 400.0],
            rotor_speeds: Some(&speeds),
            last_action: &[0.0; 8],
            steps: &[0, 0],
            phase: &[],
            resetting: None,
        };
        let obs = run(&s, input).0;
        assert_eq!(&obs[22..26], &[0.0, 0.5, -0.5, 100.0]);
        assert_eq!(&obs[26 + 22..26 + 26], &[0.0, -1.0, 0.0, 0.0]);
    }

    #[test]
    fn the_helix_reference_is_at_the_environments_time_and_phase() {
        let s = spec(ActionMode::RotorSpeeds, false, HELIX);
        let frame = [level([0.0; 3]), level([0.0; 3])].concat();
        let input = StepInputs {
            frame: &frame,
            hover: &[400.0, 400.0],
            rotor_speeds: None,
            last_action: &[0.0; 8],
            steps: &[0, 200],
            phase: &[0.0, 1.0],
            resetting: None,
        };
        let obs = run(&s, input).0;
        assert_eq!(&obs[..6], &[-1.5, 0.0, -2.0, 0.0, -0.75, -0.1]);
        let (t, phi) = (2.0_f64, 1.0_f64);
        let ang = 0.5 * t + phi;
        let want = [
            -1.5 * ang.cos(),
            -1.5 * ang.sin(),
            -(2.0 + 0.1 * t),
            0.75 * ang.sin(),
            -0.75 * ang.cos(),
            -0.1,
        ];
        for (got, want) in obs[22..28].iter().zip(want) {
            assert!((f64::from(*got) - want).abs() < 1e-6, "{got} {want}");
        }
    }

    #[test]
    fn a_batch_shared_out_over_threads_gives_each_rows_own_result() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let b = PARALLEL_ROWS + CHUNK_ROWS + 17;
        assert!(b >= PARALLEL_ROWS);
        for (mode, motor, task) in [
            (ActionMode::Ctbr, true, HELIX),
            (ActionMode::RotorSpeeds, false, HOVER),
        ] {
            let s = spec(mode, motor, task);
            let (h, w, j, pinv) = fleet(b);
            let frame: Vec<f64> = (0..b * FRAME)
                .map(|_| rng.random_range(-3.0..3.0))
                .collect();
            let actions: Vec<f32> = (0..b * 4).map(|_| rng.random_range(-1.5..1.5)).collect();
            let speeds: Vec<f64> = (0..b * 4).map(|_| rng.random_range(0.0..900.0)).collect();
            let steps: Vec<i64> = (0..b).map(|_| rng.random_range(0..8)).collect();
            let phase: Vec<f64> = (0..b).map(|_| rng.random_range(-3.0..3.0)).collect();
            let resetting: Vec<bool> = (0..b).map(|_| rng.random_range(0.0..1.0) < 0.1).collect();
            let veh = vehicles(&h, &w, &j, &pinv);
            let (mut applied, mut u) = (vec![0.0; b * 4], vec![0.0; b * 4]);
            map_actions(&s, &veh, &actions, &frame, &mut applied, &mut u).unwrap();
            let input = |r: std::ops::Range<usize>| StepInputs {
                frame: &frame[r.start * FRAME..r.end * FRAME],
                hover: &h[r.clone()],
                rotor_speeds: motor.then(|| &speeds[r.start * 4..r.end * 4]),
                last_action: &applied[r.start * 4..r.end * 4],
                steps: &steps[r.clone()],
                phase: &phase[r.clone()],
                resetting: Some(&resetting[r]),
            };
            let all = run(&s, input(0..b));
            let no = s.obs_size();
            for row in 0..b {
                let veh1 = EnvVehicles {
                    hover: &h[row..row + 1],
                    weight: &w[row..row + 1],
                    inertia: &j[row * 9..row * 9 + 9],
                    alloc_pinv: &pinv[row * 16..row * 16 + 16],
                };
                let (mut ap, mut u1) = ([0.0; 4], [0.0; 4]);
                let a = &actions[row * 4..row * 4 + 4];
                map_actions(
                    &s,
                    &veh1,
                    a,
                    &frame[row * FRAME..(row + 1) * FRAME],
                    &mut ap,
                    &mut u1,
                )
                .unwrap();
                assert_eq!(
                    (&ap[..], &u1[..]),
                    (&applied[row * 4..row * 4 + 4], &u[row * 4..row * 4 + 4])
                );
                let one = run(&s, input(row..row + 1));
                assert_eq!(one.0, &all.0[row * no..(row + 1) * no]);
                assert_eq!(
                    (one.1[0].to_bits(), one.2[0], one.3[0]),
                    (all.1[row].to_bits(), all.2[row], all.3[row])
                );
            }
        }
    }

    #[test]
    fn bad_input_is_refused_naming_it() {
        let (h, w, j, pinv) = fleet(2);
        let veh = vehicles(&h, &w, &j, &pinv);
        let s = spec(ActionMode::Ctbr, false, HOVER);
        let frame = [level([0.0; 3]), level([0.0; 3])].concat();
        let (mut ap, mut u) = (vec![7.0; 8], vec![7.0; 8]);
        let name = |e: Error| match e {
            Error::InvalidParameter { name, got, .. } => (name, got),
            Error::Shape { name, got, .. } => (name, got),
            other => panic!("{other}"),
        };
        let mut a = [0.0; 8];
        a[6] = f64::NAN;
        let e = map_actions(&s, &veh, &a, &frame, &mut ap, &mut u).unwrap_err();
        assert_eq!(name(e), ("actions".into(), "NaN at row 1, column 2".into()));
        assert!(
            ap.iter().chain(&u).all(|x| *x == 7.0),
            "written before the check"
        );
        let e = map_actions(&s, &veh, &[0.0; 7], &frame, &mut ap, &mut u).unwrap_err();
        assert_eq!(name(e).0, "actions");
        let e = map_actions(&s, &veh, &[0.0; 8], &frame[..18], &mut ap, &mut u).unwrap_err();
        assert_eq!(name(e).0, "frame");
        let e = map_actions(&s, &veh, &[0.0; 8], &frame, &mut ap, &mut u[..4]).unwrap_err();
        assert_eq!(name(e).0, "speeds");
        let motor = spec(ActionMode::RotorSpeeds, true, HELIX);
        let input = StepInputs {
            frame: &frame,
            hover: &h,
            rotor_speeds: None,
            last_action: &[0.0; 8],
            steps: &[0, 0],
            phase: &[0.0, 0.0],
            resetting: None,
        };
        let mut o = (vec![0.0_f32; 52], [0.0; 2], [false; 2], [false; 2]);
        fn out(o: &mut (Vec<f32>, [f64; 2], [bool; 2], [bool; 2])) -> StepOutputs<'_> {
            StepOutputs {
                obs: &mut o.0,
                reward: &mut o.1,
                terminated: &mut o.2,
                truncated: &mut o.3,
            }
        }
        let e = evaluate(&motor, &input, out(&mut o)).unwrap_err();
        assert_eq!(name(e).0, "rotor_speeds");
        let no_phase = StepInputs {
            phase: &[],
            rotor_speeds: Some(&[0.0; 8]),
            ..input
        };
        assert_eq!(
            name(evaluate(&motor, &no_phase, out(&mut o)).unwrap_err()).0,
            "phase"
        );
        let short = StepInputs {
            steps: &[0],
            ..no_phase
        };
        let no_steps = evaluate(
            &motor,
            &StepInputs {
                phase: &[0.0; 2],
                ..short
            },
            out(&mut o),
        );
        assert_eq!(name(no_steps.unwrap_err()).0, "steps");
        for (field, bad) in [
            ("max_tilt", EnvSpec { max_tilt: 4.0, ..s }),
            ("max_tilt", EnvSpec { max_tilt: 0.0, ..s }),
            (
                "box",
                EnvSpec {
                    box_half_width: f64::NAN,
                    ..s
                },
            ),
            (
                "step_time",
                EnvSpec {
                    step_time: 0.0,
                    ..s
                },
            ),
            (
                "max_episode_steps",
                EnvSpec {
                    max_episode_steps: 0,
                    ..s
                },
            ),
            ("action_mode", EnvSpec { n_rotors: 3, ..s }),
        ] {
            assert_eq!(name(bad.validate().unwrap_err()).0, field);
        }
        assert!(s.validate().is_ok());
    }
}
