//! The three models of `models/*.rs`, per lane (structure of arrays), for the fast kernels.
//!
//! These are the reference equations written over [`Lane`] vectors, with `R` and `W` applied
//! rotation by rotation ([`Kinematics`]) instead of as matrices. `models/*.rs` stay the
//! reference, with the paper's equation numbers; the glue around the equations (the mixer, the
//! body torque, the sines and cosines) is the reference's own, over [`Lane`]. The unit tests
//! below check each model's derivative against the reference, `tests/simd_kernels.rs` the
//! rollouts. They differ from the reference by rounding only (fused multiply-adds, the
//! vectorized `sin_cos`, the order of the algebra).

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use nalgebra::Matrix3;

use super::kinematics::{
    add, axpy, cross, cross_unit, dot, mat_vec, scale, sub, unit, unit_cross, Kinematics,
    SequenceAxes, Vec3,
};
use super::lane_effects::EffectLanes;
use crate::lanes::Lane;
use crate::models::{body_torque_lanes, ModelOptions};
use crate::sequence::Trig;
use crate::vehicle::{Drive, RigidBody, RotorColumn, Vehicle};

/// One state per lane, by component: `x[i]` holds component `i` of every lane's state.
pub type LaneState<L> = [L; 12];

/// The vehicle parameters of `W` trajectories, one per lane.
#[derive(Clone, Debug)]
pub struct VehicleLanes<L: Lane> {
    /// `1/m`.
    pub inv_mass: L,
    /// `g`.
    pub gravity: L,
    /// `Jr`.
    pub rotor_inertia: L,
    /// `J` (columns).
    pub inertia: [[L; 3]; 3],
    /// `J^-1` (columns).
    pub inertia_inv: [[L; 3]; 3],
    /// Per rotor: its column of the mixer (`Mixer`'s, lane by lane).
    pub rotors: Vec<RotorColumn<L>>,
}

/// The columns of the matrices `m(l)`, lane `l` holding `m(l)`.
fn matrix_lanes<L: Lane>(m: impl Fn(usize) -> Matrix3<f64>) -> [[L; 3]; 3] {
    std::array::from_fn(|c| std::array::from_fn(|r| L::from_fn(|l| m(l)[(r, c)])))
}

impl<L: Lane> VehicleLanes<L> {
    /// Lane `l` takes the (validated) vehicle `vehicle(l)` with its rigid-body part; every
    /// lane's vehicle has the same number of rotors.
    pub fn new<'a>(vehicle: impl Fn(usize) -> (&'a RigidBody, &'a Vehicle)) -> Self {
        let n = vehicle(0).1.n_rotors();
        let column = |l: usize, i: usize| RotorColumn::of(vehicle(l).1, i);
        Self {
            inv_mass: L::from_fn(|l| 1.0 / vehicle(l).0.mass),
            gravity: L::from_fn(|l| vehicle(l).0.gravity),
            rotor_inertia: L::from_fn(|l| vehicle(l).0.rotor_inertia),
            inertia: matrix_lanes(|l| vehicle(l).0.inertia),
            inertia_inv: matrix_lanes(|l| vehicle(l).0.inertia_inv),
            rotors: (0..n)
                .map(|i| RotorColumn {
                    thrust: L::from_fn(|l| column(l, i).thrust),
                    moment: std::array::from_fn(|k| L::from_fn(|l| column(l, i).moment[k])),
                    spin: L::from_fn(|l| column(l, i).spin),
                })
                .collect(),
        }
    }
}

/// A state's four 3-vectors (`p`, `eta`, then `p_dot`, `eta_dot` or `v`, `omega`), as
/// `models::split`.
#[inline(always)]
fn split<L: Lane>(x: &LaneState<L>) -> [Vec3<L>; 4] {
    [
        [x[0], x[1], x[2]],
        [x[3], x[4], x[5]],
        [x[6], x[7], x[8]],
        [x[9], x[10], x[11]],
    ]
}

/// The state of four 3-vectors, as `models::join`.
#[inline(always)]
fn join<L: Lane>(a: Vec3<L>, b: Vec3<L>, c: Vec3<L>, d: Vec3<L>) -> LaneState<L> {
    [
        a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2], d[0], d[1], d[2],
    ]
}

/// A model's right-hand side and coordinate maps, per lane. Rows `0..6` of every native state
/// are `(p, eta)`, as in canonical `q` (the cost relies on it: `task.rs`).
pub trait LaneModel: Copy + Send + Sync + 'static {
    /// Native state of canonical `q` (the identity for the Euler-Lagrange models).
    fn native_from_q<L: Lane>(axes: &SequenceAxes, q: &LaneState<L>) -> LaneState<L>;
    /// Canonical `q` of a native state whose sines and cosines are `trig`.
    fn q_from_native<L: Lane>(
        axes: &SequenceAxes,
        x: &LaneState<L>,
        trig: &Trig<L>,
    ) -> LaneState<L>;
    /// Native time derivative at `x` (sines and cosines `trig`) of `vehicle` under `drive`;
    /// with `FX` (the kernels with the effects of docs/design.md section 7) and `effects`, the
    /// drag of `effects` under the wind and rotor sums of `drive` too. Without `FX` the drag
    /// is compiled out: the kernels of the paper's models carry none of it.
    fn derivative<L: Lane, const FX: bool>(
        vehicle: &VehicleLanes<L>,
        options: &ModelOptions,
        axes: &SequenceAxes,
        x: &LaneState<L>,
        trig: &Trig<L>,
        drive: &Drive<L>,
        effects: Option<&EffectLanes<L>>,
    ) -> LaneState<L>;
}

/// Newton-Euler in `[p, eta, v_body, omega_body]` (`models/newton_euler.rs`).
#[derive(Clone, Copy, Debug)]
pub struct NewtonEulerLanes;

impl LaneModel for NewtonEulerLanes {
    /// `v = R^T p_dot`, `omega = W eta_dot`.
    #[inline(always)]
    fn native_from_q<L: Lane>(axes: &SequenceAxes, q: &LaneState<L>) -> LaneState<L> {
        let [p, eta, p_dot, eta_dot] = split(q);
        let trig = Trig::of(eta);
        let k = Kinematics::new(axes, &trig);
        let v = k.r_t_mul(p_dot);
        let omega = k.w_mul(&eta_dot);
        join(p, eta, v, omega)
    }

    /// `p_dot = R v`, `eta_dot = W^-1 omega`.
    #[inline(always)]
    fn q_from_native<L: Lane>(
        axes: &SequenceAxes,
        x: &LaneState<L>,
        trig: &Trig<L>,
    ) -> LaneState<L> {
        let [p, eta, v, omega] = split(x);
        let k = Kinematics::new(axes, trig);
        let p_dot = k.r_mul(v);
        let eta_dot = k.w_inv_mul(&omega);
        join(p, eta, p_dot, eta_dot)
    }

    /// `p_dot = R v`, `eta_dot = W^-1 omega` (eq. 10), `v_dot = (T/m) e3 - omega x v - g R^T e3`
    /// (eq. 3), `omega_dot = J^-1 (M + M_g - omega x J omega)` (eq. 2); with drag (section 7)
    /// `v_dot += (F_b + R^T F_w) / m` and the drag moment joins `M`.
    #[inline(always)]
    fn derivative<L: Lane, const FX: bool>(
        vehicle: &VehicleLanes<L>,
        options: &ModelOptions,
        axes: &SequenceAxes,
        x: &LaneState<L>,
        trig: &Trig<L>,
        drive: &Drive<L>,
        effects: Option<&EffectLanes<L>>,
    ) -> LaneState<L> {
        let [_, _, v, omega] = split(x);
        let k = Kinematics::new(axes, trig);
        let p_dot = k.r_mul(v);
        let eta_dot = k.w_inv_mul(&omega);
        let (v_dot, omega_dot) = body_accelerations::<L, FX>(
            vehicle,
            options,
            #[inline(always)]
            |w| k.r_t_mul(w),
            k.r_t_e3(),
            &p_dot,
            &v,
            &omega,
            drive,
            effects,
        );
        join(p_dot, eta_dot, v_dot, omega_dot)
    }
}

/// N-E's body-frame accelerations (`models/newton_euler.rs`, `NewtonEuler::body_accelerations`),
/// whatever holds the attitude (Euler angles here, a quaternion in `lane_quat.rs`): `r_t_mul`
/// is `R^T`, `r_t_e3 = R^T e3`, `p_dot = R v` the world velocity.
///
/// `v_dot = (T/m) e3 - omega x v - g R^T e3` (eq. 3), `omega_dot = J^-1 (M + M_g - omega x J
/// omega)` (eq. 2); with drag (section 7) `v_dot += (F_b + R^T F_w) / m` (an isotropic `F_w`
/// taken in the body frame: `R^T (-A (R v - w)) = -A v_a`) and the drag moment joins `M`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn body_accelerations<L: Lane, const FX: bool>(
    vehicle: &VehicleLanes<L>,
    options: &ModelOptions,
    r_t_mul: impl Fn(Vec3<L>) -> Vec3<L>,
    r_t_e3: Vec3<L>,
    p_dot: &Vec3<L>,
    v: &Vec3<L>,
    omega: &Vec3<L>,
    drive: &Drive<L>,
    effects: Option<&EffectLanes<L>>,
) -> (Vec3<L>, Vec3<L>) {
    let mut v_dot = axpy(&r_t_e3, -vehicle.gravity, &cross(v, omega));
    v_dot[2] = drive.thrust.mul_add(vehicle.inv_mass, v_dot[2]);
    let mut m = body_torque_lanes(vehicle.rotor_inertia, options, omega, drive);
    if let (true, Some(fx)) = (FX, effects)
        && fx.any_drag
    {
        // A closure of its own, inlined: `&r_t_mul` would be called through `&F`'s `Fn`
        // impl, which may stay out of line and so lack the kernel's target features.
        #[allow(clippy::redundant_closure)]
        let v_a = fx.air_velocity(
            drive,
            #[inline(always)]
            |w| r_t_mul(w),
            v,
        );
        let mut force = None;
        if let Some((body_force, moment)) = fx.body_drag(drive, &v_a, omega) {
            force = Some(body_force);
            if let Some(moment) = moment {
                m = add(&m, &moment);
            }
        }
        if fx.any_linear {
            // R^T F_l; isotropic: -A v_a, the same without the rotation.
            let linear = if fx.linear_isotropic {
                fx.linear_force(&v_a)
            } else {
                r_t_mul(fx.linear_force(&fx.relative_velocity(drive, p_dot)))
            };
            force = Some(match force {
                Some(f) => add(&f, &linear),
                None => linear,
            });
        }
        if let Some(f) = force {
            for j in 0..3 {
                v_dot[j] = f[j].mul_add(vehicle.inv_mass, v_dot[j]);
            }
        }
    }
    let gyro = cross(omega, &mat_vec(&vehicle.inertia, omega));
    let omega_dot = mat_vec(&vehicle.inertia_inv, &sub(&m, &gyro));
    (v_dot, omega_dot)
}

/// The right-hand side both Euler-Lagrange models share (`models/lagrange.rs`): generalized
/// torque `tau = W^T M` (`revised`) or `M`.
///
/// With `omega = W eta_dot` and `h = J omega` (see [`Kinematics`] for the identities):
/// `W_dot eta_dot = (omega x e_c) eta_dot1 + x2 eta_dot2`, `x2 = eta_dot3 R_c^T dg/d eta2`;
/// `sum_k (dW/d eta_k)^T h eta_dot_k = W^T (e_c x h) eta_dot1 + (0, 0, R_c^T dg/d eta2 . h) eta_dot2`;
/// `1/2 grad = ((omega x e_c) . h, x2 . h, 0)`; `C eta_dot = that sum + W^T J W_dot eta_dot - 1/2 grad`.
///
/// With drag (section 7): the drag moment joins `M` before `W^T` (r-E-L) and
/// `(R F_b + F_w) / m` joins `p_ddot`, with `v_a = R^T (p_dot - w)` (one rotation).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn lagrange<L: Lane, const FX: bool>(
    vehicle: &VehicleLanes<L>,
    options: &ModelOptions,
    axes: &SequenceAxes,
    x: &LaneState<L>,
    trig: &Trig<L>,
    drive: &Drive<L>,
    effects: Option<&EffectLanes<L>>,
    revised: bool,
) -> LaneState<L> {
    let [_, _, p_dot, eta_dot] = split(x);
    let k = Kinematics::new(axes, trig);
    let c = k.third_axis();
    let omega = k.w_mul(&eta_dot);
    let h = mat_vec(&vehicle.inertia, &omega);
    let a1 = cross_unit(&omega, c);
    let g2 = k.w_partial2_col3();
    let a2 = scale(&g2, eta_dot[2]);
    let w_dot_eta_dot = axpy(&a2, eta_dot[1], &scale(&a1, eta_dot[0]));
    let mut w_dot_t_h = scale(&k.w_t_mul(&unit_cross(c, &h)), eta_dot[0]);
    w_dot_t_h[2] = dot(&g2, &h).mul_add(eta_dot[1], w_dot_t_h[2]);
    let half_grad = [dot(&a1, &h), dot(&a2, &h), L::splat(0.0)];
    let c_eta_dot = sub(
        &add(
            &w_dot_t_h,
            &k.w_t_mul(&mat_vec(&vehicle.inertia, &w_dot_eta_dot)),
        ),
        &half_grad,
    );
    let mut m = body_torque_lanes(vehicle.rotor_inertia, options, &omega, drive);
    let mut drag_force = None;
    if let (true, Some(fx)) = (FX, effects)
        && fx.any_drag
    {
        let rel = fx.relative_velocity(drive, &p_dot);
        // v_a = R^T (p_dot - w): one rotation.
        if fx.any_parasitic || fx.any_rotor_drag {
            let v_a = k.r_t_mul(rel);
            if let Some((body_force, moment)) = fx.body_drag(drive, &v_a, &omega) {
                if let Some(moment) = moment {
                    m = add(&m, &moment);
                }
                drag_force = Some(k.r_mul(body_force));
            }
        }
        if fx.any_linear {
            let linear = fx.linear_force(&rel);
            drag_force = Some(match drag_force {
                Some(f) => add(&f, &linear),
                None => linear,
            });
        }
    }
    let tau = if revised { k.w_t_mul(&m) } else { m };
    // eta_ddot = J_R^-1 (tau - C eta_dot) with J_R = W^T J W applied as W^-1 J^-1 W^-T: the
    // same matrix, without forming J_R (whose condition number grows as 1/det W^2) or
    // factoring it (three square roots and three divisions per evaluation).
    let rhs = sub(&tau, &c_eta_dot);
    let eta_ddot = k.w_inv_mul(&mat_vec(&vehicle.inertia_inv, &k.w_inv_t_mul(&rhs)));
    // world_acceleration: (T/m) R e3 - g e3
    let mut p_ddot = scale(&k.r_mul(unit(2)), drive.thrust * vehicle.inv_mass);
    p_ddot[2] = p_ddot[2] - vehicle.gravity;
    if let Some(f) = drag_force {
        p_ddot = axpy(&f, vehicle.inv_mass, &p_ddot);
    }
    join(p_dot, eta_dot, p_ddot, eta_ddot)
}

/// The literature Euler-Lagrange model, `tau = M + M_g` (`models/euler_lagrange.rs`).
#[derive(Clone, Copy, Debug)]
pub struct EulerLagrangeLanes;

/// The revised Euler-Lagrange model, `tau = W^T (M + M_g)` (`models/revised_euler_lagrange.rs`).
#[derive(Clone, Copy, Debug)]
pub struct RevisedEulerLagrangeLanes;

macro_rules! lagrange_model {
    ($ty:ident, $revised:expr) => {
        impl LaneModel for $ty {
            #[inline(always)]
            fn native_from_q<L: Lane>(_axes: &SequenceAxes, q: &LaneState<L>) -> LaneState<L> {
                *q
            }

            #[inline(always)]
            fn q_from_native<L: Lane>(
                _axes: &SequenceAxes,
                x: &LaneState<L>,
                _trig: &Trig<L>,
            ) -> LaneState<L> {
                *x
            }

            #[inline(always)]
            fn derivative<L: Lane, const FX: bool>(
                vehicle: &VehicleLanes<L>,
                options: &ModelOptions,
                axes: &SequenceAxes,
                x: &LaneState<L>,
                trig: &Trig<L>,
                drive: &Drive<L>,
                effects: Option<&EffectLanes<L>>,
            ) -> LaneState<L> {
                lagrange::<L, FX>(vehicle, options, axes, x, trig, drive, effects, $revised)
            }
        }
    };
}
lagrange_model!(EulerLagrangeLanes, false);
lagrange_model!(RevisedEulerLagrangeLanes, true);

/// The lane models against the scalar reference of `models/*.rs` (the tolerance is stated in
/// `crates/dynamics/tests/simd_kernels.rs`).
#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::lanes::F64x4;
    use crate::test_common::{assert_close, near_centre_state, random_vehicle_with};
    use crate::vehicle::mix;
    use crate::{
        EulerLagrange, EulerSequence, Model, ModelKind, NewtonEuler, RevisedEulerLagrange, State,
    };
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const W: usize = 4;

    fn lane_derivative<M: LaneModel>(
        seq: EulerSequence,
        veh: &[Vehicle; W],
        opts: &ModelOptions,
        q: &[State; W],
        u: &[Vec<f64>; W],
        u_dot: &[Vec<f64>; W],
    ) -> [State; W] {
        let bodies: Vec<_> = veh.iter().map(|v| v.body().unwrap()).collect();
        let p = VehicleLanes::<F64x4>::new(|l| (&bodies[l], &veh[l]));
        let ax = SequenceAxes::new(seq);
        let ql: [F64x4; 12] = std::array::from_fn(|i| F64x4::from_fn(|l| q[l][i]));
        let x = M::native_from_q(&ax, &ql);
        let n = veh[0].n_rotors();
        let ul: Vec<F64x4> = (0..n).map(|i| F64x4::from_fn(|l| u[l][i])).collect();
        let rl: Vec<F64x4> = (0..n).map(|i| F64x4::from_fn(|l| u_dot[l][i])).collect();
        let d = mix(&p.rotors, |i| ul[i], |i| rl[i], opts.rotor_acceleration);
        let t = Trig::of([x[3], x[4], x[5]]);
        let xd = M::derivative::<F64x4, false>(&p, opts, &ax, &x, &t, &d, None);
        let xd = xd.map(|v| v.to_array());
        std::array::from_fn(|l| State::from_fn(|i, _| xd[i][l]))
    }

    /// Native derivatives, lane form vs `Model::derivative`, at native states.
    #[test]
    fn derivatives_agree_with_the_reference_models() {
        if !F64x4::supported() {
            eprintln!("no AVX2 + FMA on this CPU: nothing to compare");
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut worst = 0.0f64;
        for seq in EulerSequence::ALL {
            for rotor_acceleration in [false, true] {
                let opts = ModelOptions {
                    sequence: seq,
                    gyroscopic: true,
                    rotor_acceleration,
                };
                for _ in 0..25 {
                    let n = rng.random_range(3..9);
                    let veh: [Vehicle; W] =
                        std::array::from_fn(|_| random_vehicle_with(&mut rng, n));
                    let q: [State; W] = std::array::from_fn(|_| near_centre_state(&mut rng, seq));
                    let u: [Vec<f64>; W] = std::array::from_fn(|_| {
                        (0..n).map(|_| rng.random_range(0.0..900.0)).collect()
                    });
                    let ud: [Vec<f64>; W] = std::array::from_fn(|_| {
                        (0..n).map(|_| rng.random_range(-500.0..500.0)).collect()
                    });
                    for kind in ModelKind::ALL {
                        let fast = match kind {
                            ModelKind::NewtonEuler => {
                                lane_derivative::<NewtonEulerLanes>(seq, &veh, &opts, &q, &u, &ud)
                            }
                            ModelKind::EulerLagrange => {
                                lane_derivative::<EulerLagrangeLanes>(seq, &veh, &opts, &q, &u, &ud)
                            }
                            ModelKind::RevisedEulerLagrange => {
                                lane_derivative::<RevisedEulerLagrangeLanes>(
                                    seq, &veh, &opts, &q, &u, &ud,
                                )
                            }
                            // Not in ALL: no lane model.
                            ModelKind::NewtonEulerQuat => continue,
                        };
                        for l in 0..W {
                            let body = veh[l].body().unwrap();
                            let drive = veh[l]
                                .mixer()
                                .unwrap()
                                .drive_with_rate(|i| u[l][i], |i| ud[l][i]);
                            let reference = match kind {
                                ModelKind::NewtonEuler => {
                                    let m = NewtonEuler::new(body, opts);
                                    m.derivative(&m.native_from_q(&q[l]), &drive)
                                }
                                ModelKind::EulerLagrange => {
                                    EulerLagrange::new(body, opts).derivative(&q[l], &drive)
                                }
                                ModelKind::RevisedEulerLagrange => {
                                    RevisedEulerLagrange::new(body, opts).derivative(&q[l], &drive)
                                }
                                ModelKind::NewtonEulerQuat => continue,
                            };
                            let what = format!("{kind} {seq} lane {l}");
                            worst = worst.max(assert_close(
                                fast[l].as_slice(),
                                reference.as_slice(),
                                1e-13,
                                &what,
                            ));
                        }
                    }
                }
            }
        }
        eprintln!("worst relative derivative difference {worst:e}");
    }
}
