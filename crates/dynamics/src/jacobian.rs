//! Exact Jacobians by forward-mode automatic differentiation (docs/design.md section 8).
//!
//! The equations are the reference's own (`models/*.rs`, `sequence.rs`, the mixer, the effects,
//! the stage loop of `scheme.rs`), written once over a real scalar `T` and run here on the dual
//! numbers `a + b eps`, `eps^2 = 0`, of the `num-dual` crate: seeding input `j` with `eps = 1`
//! makes every output carry its exact partial derivative with respect to input `j` in its `eps`
//! part (no truncation error, rounding only). There is no hand-derived second copy of the
//! equations; the value returned with the Jacobians is the same code on `f64`, bit for bit the
//! public path's ([`crate::Simulator::derivative_with`], a one-step rollout).
//!
//! **Continuous** ([`jacobian`]): `z_dot = f(z, u)` in canonical coordinates, `z = q` (12) with
//! the ideal motor, `z = [q, u_r]` (`12 + n`) with a first-order motor (`u_r` the rotor speeds,
//! `u` the command, `u_r_dot = (clamp(u) - u_r) / tau_m`): `A = df/dz`, `B = df/du`, at a
//! given (constant) wind. For `ne` it is the chain rule of N-E's native equations into `q`
//! (`p_ddot = R (v_dot + omega x v)`, `eta_ddot = W^-1 (omega_dot - W_dot eta_dot)`), which
//! `ne-quat` shares (the same dynamics).
//!
//! **Discrete** ([`step_jacobian`]): `z_next = F(z, u)`, one step of the simulator's scheme
//! with the command held, exactly as the reference rollout takes it: `q` to the model's native
//! coordinates, the tableau's stages, back to `q` (for `ne-quat`: the quaternion step, the
//! renormalization and the continued Euler angles, whose differential is
//! `d eta = W(eta)^-1 vee(R^T dR)`, the definition of `W`).
//!
//! Both are batched over rayon ([`jacobians`]); each column is one dual evaluation (`12 + n`,
//! or `12 + 2 n` with motors), with the seed set and cleared in place; the mixer's dual
//! columns are built once per batch and the buffers once per rayon work split, so no
//! evaluation allocates.

use nalgebra::{DMatrix, DVector, SVector, Vector3};
use num_dual::Dual64;
use rayon::prelude::*;

use crate::effects::Motor;
use crate::error::{Error, Result};
use crate::lanes::Lane;
use crate::models::{
    c, split, Equations, EulerLagrange, ModelKind, ModelOptions, NewtonEuler, NewtonEulerQuat,
    Real, RevisedEulerLagrange, State,
};
use crate::rollout::Simulator;
use crate::scheme::Tableau;
use crate::sequence::Trig;
use crate::vehicle::{Mixer, RigidBody, RotorColumn, MAX_MOTOR_ROTORS};

/// Which map to differentiate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Map {
    /// The continuous dynamics `z_dot = f(z, u)`.
    Continuous,
    /// One step of the simulator's scheme, `z_next = F(z, u)`.
    Step,
}

/// A linearization at `(z, u)`: the map's value and its two Jacobians.
#[derive(Clone, Debug, PartialEq)]
pub struct Linearization {
    /// `f(z, u)` (continuous) or `F(z, u)` (step), `(nz,)`.
    pub value: DVector<f64>,
    /// `A = d value / dz`, `(nz, nz)`.
    pub a: DMatrix<f64>,
    /// `B = d value / du`, `(nz, n)`.
    pub b: DMatrix<f64>,
}

/// The dimension of `z`: 12, or `12 + n` with a first-order motor.
pub fn state_dim(sim: &Simulator) -> usize {
    12 + motor_states(sim)
}

fn motor_states(sim: &Simulator) -> usize {
    if sim.vehicle().motor.is_ideal() {
        0
    } else {
        sim.mixer().n_rotors()
    }
}

/// The linearization of `map` at one point: canonical `q`, command `u` (rad/s), with a
/// first-order motor the rotor speeds (default: the command clamped to the motor's bounds;
/// `None` is required with the ideal motor), and the wind (world frame, m/s; default calm).
///
/// ```
/// use fastrotor_dynamics::jacobian::{linearize, Map};
/// use fastrotor_dynamics::{SimConfig, Simulator, State, Vehicle};
/// let veh = Vehicle::paper();
/// let u = [veh.hover_speed(); 4];
/// let sim = Simulator::new(veh, SimConfig::default()).unwrap();
/// let lin = linearize(&sim, Map::Continuous, &State::zeros(), &u, None, None).unwrap();
/// // At hover: p_dot = velocity, a thrust change accelerates along z only.
/// assert_eq!(lin.a[(0, 6)], 1.0);
/// assert!(lin.b[(8, 0)] > 0.0 && lin.b[(6, 0)] == 0.0);
/// ```
pub fn linearize(
    sim: &Simulator,
    map: Map,
    q: &State,
    u: &[f64],
    rotor_speeds: Option<&[f64]>,
    wind: Option<[f64; 3]>,
) -> Result<Linearization> {
    let nz = state_dim(sim);
    let n = sim.mixer().n_rotors();
    let mut a = vec![0.0; nz * nz];
    let mut b = vec![0.0; nz * n];
    let mut value = vec![0.0; nz];
    let wind = wind.map(|w| w.to_vec());
    jacobians(
        sim,
        map,
        q.as_slice(),
        u,
        rotor_speeds,
        wind.as_deref(),
        &mut value,
        &mut a,
        &mut b,
    )?;
    Ok(Linearization {
        value: DVector::from_vec(value),
        a: DMatrix::from_row_slice(nz, nz, &a),
        b: DMatrix::from_row_slice(nz, n, &b),
    })
}

/// [`linearize`] of the continuous dynamics: `(A, B)` with `value = f(z, u)`.
pub fn jacobian(
    sim: &Simulator,
    q: &State,
    u: &[f64],
    rotor_speeds: Option<&[f64]>,
    wind: Option<[f64; 3]>,
) -> Result<Linearization> {
    linearize(sim, Map::Continuous, q, u, rotor_speeds, wind)
}

/// [`linearize`] of one step of the simulator's scheme: `(A_d, B_d)` with `value = F(z, u)`.
pub fn step_jacobian(
    sim: &Simulator,
    q: &State,
    u: &[f64],
    rotor_speeds: Option<&[f64]>,
    wind: Option<[f64; 3]>,
) -> Result<Linearization> {
    linearize(sim, Map::Step, q, u, rotor_speeds, wind)
}

/// A batch of linearizations in parallel (rayon), row-major: `q` `(B, 12)`, `u` `(B, n)`,
/// `rotor_speeds` `(B, n)` (first-order motor only), `wind` `(B, 3)` or one `(3,)` for all;
/// out `value` `(B, nz)`, `a` `(B, nz, nz)`, `b` `(B, nz, n)`. Every input is checked before
/// any work (the error names the argument and the element); a point where the map is not
/// defined (the Euler singularity of the model's coordinates) is an error naming it.
#[allow(clippy::too_many_arguments)]
pub fn jacobians(
    sim: &Simulator,
    map: Map,
    q: &[f64],
    u: &[f64],
    rotor_speeds: Option<&[f64]>,
    wind: Option<&[f64]>,
    value: &mut [f64],
    a: &mut [f64],
    b: &mut [f64],
) -> Result<()> {
    let plant = Plant::new(sim, map)?;
    let (n, nz) = (plant.n, plant.nz);
    if !q.len().is_multiple_of(12) {
        return Err(Error::shape(
            "q",
            "(12,) or (batch, 12)",
            format!("{} values", q.len()),
        ));
    }
    let batch = q.len() / 12;
    let shape = |name: &str, got: usize, want: usize, per: &str| {
        if got == want {
            Ok(())
        } else {
            Err(Error::shape(
                name,
                format!("({batch}, {per}) for {batch} states"),
                format!("{got} values"),
            ))
        }
    };
    shape("u", u.len(), batch * n, &n.to_string())?;
    if let Some(i) = q.iter().position(|x| !x.is_finite()) {
        return Err(Error::invalid(
            format!("q[{}, {}]", i / 12, i % 12),
            "a finite state",
            q[i],
        ));
    }
    crate::input::check_speeds(u, n, "u")?;
    // The canonical dynamics hold W(eta)^-1 (N-E's chain rule, ne-quat's too) or J_R^-1
    // (E-L, r-E-L): undefined at the singularity, as for rollouts.
    let cfg = sim.config();
    for k in 0..batch {
        let eta = Vector3::new(q[12 * k + 3], q[12 * k + 4], q[12 * k + 5]);
        let distance = cfg.options.sequence.singularity_distance(&eta);
        if distance <= cfg.singularity_tolerance {
            return Err(Error::invalid(
                format!("q[{k}, 4]"),
                format!(
                    "a middle angle more than singularity_tolerance = {} rad from its singular \
                     value (the Euler singularity of {}, where W(eta) is singular)",
                    cfg.singularity_tolerance, cfg.options.sequence
                ),
                q[12 * k + 4],
            ));
        }
    }
    match (rotor_speeds, plant.motor.is_ideal()) {
        (Some(_), true) => {
            return Err(Error::invalid(
                "rotor_speeds",
                "None for a vehicle without a first-order motor (motor.time_constant = 0)",
                "rotor speeds",
            ))
        }
        (Some(s), false) => {
            shape("rotor_speeds", s.len(), batch * n, &n.to_string())?;
            crate::input::check_speeds(s, n, "rotor_speeds")?;
        }
        _ => {}
    }
    if let Some(w) = wind {
        if w.len() != 3 {
            shape("wind", w.len(), batch * 3, "3")?;
        }
        if let Some(i) = w.iter().position(|x| !x.is_finite()) {
            return Err(Error::invalid(
                format!("wind[{i}]"),
                "a finite wind (m/s)",
                w[i],
            ));
        }
    }
    shape("value", value.len(), batch * nz, &nz.to_string())?;
    shape("a", a.len(), batch * nz * nz, &format!("{nz}, {nz}"))?;
    shape("b", b.len(), batch * nz * n, &format!("{nz}, {n}"))?;
    if batch == 0 {
        return Ok(());
    }
    value
        .par_chunks_mut(nz)
        .zip(a.par_chunks_mut(nz * nz))
        .zip(b.par_chunks_mut(nz * n))
        .enumerate()
        .try_for_each_init(
            || Scratch::new(n, nz),
            |scratch, (k, ((value, a), b))| {
                let qk = State::from_column_slice(&q[12 * k..12 * k + 12]);
                let uk = &u[n * k..n * k + n];
                let speeds = &mut scratch.speeds[..nz - 12];
                match rotor_speeds {
                    _ if plant.motor.is_ideal() => {}
                    Some(s) => speeds.copy_from_slice(&s[n * k..n * k + n]),
                    None => {
                        for (s, &c) in speeds.iter_mut().zip(uk) {
                            *s = plant.clamp(c);
                        }
                    }
                }
                let wk = match wind {
                    None => [0.0; 3],
                    Some(w) if w.len() == 3 => [w[0], w[1], w[2]],
                    Some(w) => [w[3 * k], w[3 * k + 1], w[3 * k + 2]],
                };
                plant.linearize(scratch, &qk, uk, wk, value, a, b);
                let finite = value
                    .iter()
                    .chain(a.iter())
                    .chain(b.iter())
                    .all(|x| x.is_finite());
                if finite {
                    Ok(())
                } else {
                    Err(Error::invalid(
                        if batch == 1 {
                            "q".to_string()
                        } else {
                            format!("q[{k}]")
                        },
                        format!(
                            "a state where the {} dynamics are defined (away from the Euler \
                             singularity of the sequence, where W(eta) is singular)",
                            sim.config().model
                        ),
                        format!("{:?}", qk.as_slice()),
                    ))
                }
            },
        )
}

/// The buffers of one point's evaluations, made once per rayon work split and reused for every
/// point and column of it: nothing is allocated per evaluation.
struct Scratch {
    /// The rotor speeds of `z` (first-order motor; empty slice of it otherwise).
    speeds: Vec<f64>,
    /// The command as dual numbers, seeded in place column by column.
    u: Vec<Dual64>,
    /// One dual evaluation's output `(nz,)` (the f64 one is written into `value`).
    out_dual: Vec<Dual64>,
}

impl Scratch {
    fn new(n: usize, nz: usize) -> Self {
        Self {
            speeds: vec![0.0; nz - 12],
            u: vec![Dual64::from_re(0.0); n],
            out_dual: vec![Dual64::from_re(0.0); nz],
        }
    }
}

/// What one evaluation needs, fixed for a batch.
struct Plant<'a> {
    map: Map,
    model: ModelKind,
    options: ModelOptions,
    body: RigidBody,
    mixer: &'a Mixer,
    /// The mixer's columns on `f64` and on the dual numbers, built once per batch.
    columns: Vec<RotorColumn<f64>>,
    dual_columns: Vec<RotorColumn<Dual64>>,
    motor: Motor,
    tableau: &'static Tableau,
    dt: f64,
    n: usize,
    nz: usize,
}

/// The native state and the motor speeds in one vector, as the reference rollout steps them.
type Augmented<T> = SVector<T, { 12 + MAX_MOTOR_ROTORS }>;

/// The rotor speeds' rates of a first-order motor (at most [`MAX_MOTOR_ROTORS`] rotors, which
/// `Vehicle::validate` enforces), on the stack; the first `nz - 12` are used.
type Rates<T> = [T; MAX_MOTOR_ROTORS];

/// A scalar type's copy of the mixer columns (the `f64` ones or the dual ones of a [`Plant`]).
trait Columns: Real {
    fn columns<'p>(plant: &'p Plant<'_>) -> &'p [RotorColumn<Self>];
}

impl Columns for f64 {
    fn columns<'p>(plant: &'p Plant<'_>) -> &'p [RotorColumn<f64>] {
        &plant.columns
    }
}

impl Columns for Dual64 {
    fn columns<'p>(plant: &'p Plant<'_>) -> &'p [RotorColumn<Dual64>] {
        &plant.dual_columns
    }
}

impl<'a> Plant<'a> {
    fn new(sim: &'a Simulator, map: Map) -> Result<Self> {
        let vehicle = sim.vehicle();
        let cfg = sim.config();
        let quat = cfg.model == ModelKind::NewtonEulerQuat;
        if map == Map::Step && quat && (!vehicle.motor.is_ideal() || !vehicle.drag.is_zero()) {
            return Err(Error::invalid(
                "model",
                "'ne', 'el' or 'rel' for the step Jacobian with motors or drag (as rollouts: \
                 not yet built for ne-quat)",
                "\"ne-quat\"",
            ));
        }
        let mixer = sim.mixer();
        Ok(Self {
            map,
            model: cfg.model,
            options: cfg.options,
            body: vehicle.body()?,
            mixer,
            columns: mixer.columns_t(),
            dual_columns: mixer.columns_t(),
            motor: vehicle.motor,
            tableau: cfg.scheme.tableau(),
            dt: cfg.dt,
            n: mixer.n_rotors(),
            nz: state_dim(sim),
        })
    }

    fn clamp(&self, command: f64) -> f64 {
        command.clamp(self.motor.speed_min, self.motor.speed_max)
    }

    /// Value and Jacobians at one point, one dual evaluation per column, into row-major
    /// `value` `(nz,)`, `a` `(nz, nz)`, `b` `(nz, n)`; the rotor speeds in `scratch.speeds`.
    /// The seeds are set and cleared in place: no evaluation allocates.
    #[allow(clippy::too_many_arguments)]
    fn linearize(
        &self,
        scratch: &mut Scratch,
        q: &State,
        u: &[f64],
        wind: [f64; 3],
        value: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
    ) {
        let (n, nz) = (self.n, self.nz);
        let m = nz - 12;
        let hint = q.fixed_rows::<3>(3).into_owned();
        let speeds = &scratch.speeds[..m];
        // The value on f64 (the dual's value part may differ in the last bit: num-dual divides
        // by multiplying with the reciprocal), so that it is the public f64 path's, bit for bit.
        self.eval(q, speeds, u, wind, &hint, value);
        let mut qd = q.map(Dual64::from_re);
        let mut sd: Rates<Dual64> = [Dual64::from_re(0.0); MAX_MOTOR_ROTORS];
        for (d, &s) in sd.iter_mut().zip(speeds) {
            *d = Dual64::from_re(s);
        }
        let ud = &mut scratch.u;
        for (d, &x) in ud.iter_mut().zip(u) {
            *d = Dual64::from_re(x);
        }
        let out = &mut scratch.out_dual;
        let wd = wind.map(c::<Dual64>);
        for j in 0..nz + n {
            let seed = |z: &mut Dual64, eps: f64| z.eps = eps;
            match j {
                _ if j < 12 => seed(&mut qd[j], 1.0),
                _ if j < nz => seed(&mut sd[j - 12], 1.0),
                _ => seed(&mut ud[j - nz], 1.0),
            }
            self.eval(&qd, &sd[..m], ud, wd, &hint, out);
            match j {
                _ if j < 12 => seed(&mut qd[j], 0.0),
                _ if j < nz => seed(&mut sd[j - 12], 0.0),
                _ => seed(&mut ud[j - nz], 0.0),
            }
            for (i, o) in out.iter().enumerate() {
                if j < nz {
                    a[i * nz + j] = o.eps;
                } else {
                    b[i * n + (j - nz)] = o.eps;
                }
            }
        }
    }

    /// The map at `z = [q, speeds]` under command `u` and the wind, over any real scalar,
    /// into `out` `(nz,)`.
    fn eval<T: Columns>(
        &self,
        q: &State<T>,
        speeds: &[T],
        u: &[T],
        wind: [T; 3],
        hint: &Vector3<f64>,
        out: &mut [T],
    ) {
        let body = self.body;
        let opts = self.options;
        match (self.map, self.model) {
            (Map::Continuous, ModelKind::NewtonEuler | ModelKind::NewtonEulerQuat) => {
                self.continuous(&NewtonEuler::new(body, opts), q, speeds, u, wind, out)
            }
            (Map::Continuous, ModelKind::EulerLagrange) => {
                self.continuous(&EulerLagrange::new(body, opts), q, speeds, u, wind, out)
            }
            (Map::Continuous, ModelKind::RevisedEulerLagrange) => self.continuous(
                &RevisedEulerLagrange::new(body, opts),
                q,
                speeds,
                u,
                wind,
                out,
            ),
            (Map::Step, ModelKind::NewtonEuler) => {
                self.step(&NewtonEuler::new(body, opts), q, speeds, u, wind, out)
            }
            (Map::Step, ModelKind::EulerLagrange) => {
                self.step(&EulerLagrange::new(body, opts), q, speeds, u, wind, out)
            }
            (Map::Step, ModelKind::RevisedEulerLagrange) => self.step(
                &RevisedEulerLagrange::new(body, opts),
                q,
                speeds,
                u,
                wind,
                out,
            ),
            (Map::Step, ModelKind::NewtonEulerQuat) => {
                self.step_quat(&NewtonEulerQuat::new(body, opts), q, u, wind, hint, out)
            }
        }
    }

    /// The rotor speeds' rates (first-order motor; unused for the ideal one) and the drive of
    /// the rotors at `speeds` (the command `u` for the ideal motor), in the wind: the
    /// reference rollout's (`Run::integrate_effects`).
    fn drive<T: Columns>(
        &self,
        speeds: &[T],
        u: &[T],
        wind: [T; 3],
    ) -> (Rates<T>, crate::vehicle::Drive<T>) {
        let with_rate = self.options.rotor_acceleration;
        let columns = T::columns(self);
        let mut rates: Rates<T> = [T::zero(); MAX_MOTOR_ROTORS];
        let mut drive;
        if self.motor.is_ideal() {
            drive = self
                .mixer
                .drive_t(columns, |i| u[i], |_| T::zero(), with_rate);
        } else {
            for (i, r) in rates.iter_mut().enumerate().take(self.n) {
                *r = self.motor.speed_rate_t(u[i], speeds[i]);
            }
            drive = self
                .mixer
                .drive_t(columns, |i| speeds[i], |i| rates[i], with_rate);
        }
        drive.wind = wind;
        (rates, drive)
    }

    /// `[q_dot, speeds_dot]`.
    fn continuous<T: Columns, M: Equations>(
        &self,
        model: &M,
        q: &State<T>,
        speeds: &[T],
        u: &[T],
        wind: [T; 3],
        out: &mut [T],
    ) {
        let (rates, drive) = self.drive(speeds, u, wind);
        out[..12].copy_from_slice(model.q_derivative_t(q, &drive).as_slice());
        let m = speeds.len();
        out[12..].copy_from_slice(&rates[..m]);
    }

    /// `[q_next, speeds_next]` after one step of the tableau (the reference rollout's step).
    fn step<T: Columns, M: Equations>(
        &self,
        model: &M,
        q: &State<T>,
        speeds: &[T],
        u: &[T],
        wind: [T; 3],
        out: &mut [T],
    ) {
        let m = speeds.len();
        let mut z = Augmented::<T>::zeros();
        z.fixed_rows_mut::<12>(0)
            .copy_from(&model.native_from_q_t(q));
        z.rows_mut(12, m).copy_from_slice(speeds);
        let z = self.tableau.step_t(0.0, self.dt, &z, |_, zs| {
            let x: State<T> = zs.fixed_rows::<12>(0).into_owned();
            let s: &[T] = &zs.as_slice()[12..12 + m];
            let (rates, drive) = self.drive(s, u, wind);
            let mut zd = Augmented::<T>::zeros();
            zd.fixed_rows_mut::<12>(0)
                .copy_from(&model.derivative_t(&x, &drive));
            zd.rows_mut(12, m).copy_from_slice(&rates[..m]);
            zd
        });
        let x: State<T> = z.fixed_rows::<12>(0).into_owned();
        out[..12].copy_from_slice(model.q_from_native_t(&x).as_slice());
        out[12..].copy_from_slice(&z.as_slice()[12..12 + m]);
    }

    /// `q_next` of the quaternion model (ideal motor, no drag): the step with the quaternion
    /// renormalized, then canonical `q` with the angles continued from `hint` (the reference's
    /// values), their differential `d eta = W(eta)^-1 vee(R^T dR)` and `p_dot = R v`,
    /// `eta_dot = W(eta)^-1 omega` on the dual numbers.
    fn step_quat<T: Columns>(
        &self,
        model: &NewtonEulerQuat,
        q: &State<T>,
        u: &[T],
        wind: [T; 3],
        hint: &Vector3<f64>,
        out: &mut [T],
    ) {
        let x0 = model.native_from_q_t(q);
        let (_, drive) = self.drive(&[], u, wind);
        let x = model.step_t(self.tableau, 0.0, self.dt, &x0, |_| drive);
        let value = |t: T| t.to_array()[0];
        let q_re = model.q_from_native(&x.map(value), hint);
        let [p, _, v, omega] = {
            let xs: State<T> = State::from_fn(|i, _| match i {
                0..3 => x[i],
                3..6 => T::zero(),
                _ => x[i + 1],
            });
            split(&xs)
        };
        let quat = x.fixed_rows::<4>(3).into_owned();
        let r = crate::models::newton_euler_quat::rotation_t(&quat);
        let r_re = r.map(|t| c::<T>(value(t)));
        let s = r_re.tr_mul(&(r - r_re));
        let half = c::<T>(0.5);
        let d_theta = Vector3::new(
            (s[(2, 1)] - s[(1, 2)]) * half,
            (s[(0, 2)] - s[(2, 0)]) * half,
            (s[(1, 0)] - s[(0, 1)]) * half,
        );
        let seq = self.options.sequence;
        let eta_re: Vector3<T> = q_re.fixed_rows::<3>(3).map(c::<T>);
        let w_re = seq.w_matrix_trig(&Trig::of([eta_re[0], eta_re[1], eta_re[2]]));
        let eta = eta_re + NewtonEuler::w_inv(&w_re) * d_theta;
        let w = seq.w_matrix_trig(&Trig::of([eta[0], eta[1], eta[2]]));
        let eta_dot = NewtonEuler::w_inv(&w) * omega;
        let p_dot: Vector3<T> = r * v;
        out.copy_from_slice(crate::models::join(&p, &eta, &p_dot, &eta_dot).as_slice());
    }
}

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
    /// `sqrt(x)` with its derivative `x' / (2 sqrt(x))` (value: correctly rounded, as `f64`).
    #[inline(always)]
    fn sqrt(self) -> Self {
        let r = self.re.sqrt();
        Dual64::new(r, self.eps / (2.0 * r))
    }
    /// `lo`, `self` or `hi` by the value parts, as `f64::clamp`: the derivative is the chosen
    /// one's (zero slope outside `[lo, hi]` for constant bounds).
    #[inline(always)]
    fn clamp(self, lo: Self, hi: Self) -> Self {
        if self.re < lo.re {
            lo
        } else if self.re > hi.re {
            hi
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
        let cos = if q.wrapping_add(1) & 2 != 0 {
            -cos
        } else {
            cos
        };
        (sin, cos)
    }
    /// `(sin x, cos x)` with their derivatives `(cos x, -sin x) x'` (values: the C library's).
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        (Dual64::new(s, c * self.eps), Dual64::new(c, -s * self.eps))
    }
}
