//! `"ne-quat"` per lane (`models/newton_euler_quat.rs`): N-E with the attitude as a unit
//! quaternion, native state `[p, quat (w, x, y, z), v_body, omega_body]` (13 components), and
//! its task (the step loop of `task.rs` for a 13-component native state with no Euler
//! singularity).
//!
//! ```text
//! p_dot     = R(quat) v,   R of the normalized quaternion (s = 2 / |quat|^2)
//! quat_dot  = 1/2 quat (x) (0, omega)
//! v_dot, omega_dot: N-E's (eqs. 2-3, `lane_models::body_accelerations`), with the drag
//! ```
//!
//! The quaternion is renormalized after each step and only finiteness is checked, as on the
//! reference path. The conversions to and from canonical `q` are the reference's own,
//! [`NewtonEulerQuat::native_from_q`] and [`NewtonEulerQuat::q_from_native`], lane by lane in
//! plain doubles: the output angles are continued from the previous step's (docs/design.md
//! section 7), which needs the branch choice of the reference at every step; they cost a few
//! hundred flops per trajectory and step next to the vectorized integration.

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use nalgebra::Vector3;

use super::inputs::SpeedSource;
use super::kinematics::{dot, mat_vec, Vec3};
use super::lane_effects::EffectLanes;
use super::lane_models::{body_accelerations, VehicleLanes};
use super::schedule::GROUP;
use super::task::{finite_rows, Job, TaskOutput};
use super::task_inputs::{chunk_trajectories, TaskInputs};
use crate::error::Result;
use crate::lanes::{Lane, Shuffle};
use crate::models::{ModelOptions, NewtonEulerQuat, QuatState};
use crate::vehicle::Drive;

/// Components of the native state.
pub(super) const NATIVE: usize = 13;

/// `R(quat / |quat|)` (columns) of `quat = (w, x, y, z)` per lane, as `newton_euler_quat::rotation`.
#[inline(always)]
pub(super) fn rotation<L: Lane>(q: [L; 4]) -> [Vec3<L>; 3] {
    let [w, x, y, z] = q;
    let s = L::splat(2.0) / q[3].mul_add(q[3], q[2].mul_add(q[2], q[1].mul_add(q[1], w * w)));
    let one = L::splat(1.0);
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (wx, wy, wz) = (w * x, w * y, w * z);
    [
        [(-s).mul_add(yy + zz, one), s * (xy + wz), s * (xz - wy)],
        [s * (xy - wz), (-s).mul_add(xx + zz, one), s * (yz + wx)],
        [s * (xz + wy), s * (yz - wx), (-s).mul_add(xx + yy, one)],
    ]
}

/// The native time derivative (module docs) at `x` (rows `0..13` of a state) of `vehicle` under
/// `drive`, with the drag of `effects` if `FX`.
#[inline(always)]
pub(super) fn derivative<L: Lane, const FX: bool>(
    vehicle: &VehicleLanes<L>,
    options: &ModelOptions,
    x: &[L],
    drive: &Drive<L>,
    effects: Option<&EffectLanes<L>>,
) -> [L; NATIVE] {
    let quat = [x[3], x[4], x[5], x[6]];
    let v = [x[7], x[8], x[9]];
    let omega = [x[10], x[11], x[12]];
    let r = rotation(quat);
    let p_dot = mat_vec(&r, &v);
    // R^T v: the columns' dot products; R^T e3: the columns' third components.
    let (v_dot, omega_dot) = body_accelerations::<L, FX>(
        vehicle,
        options,
        #[inline(always)]
        |a: Vec3<L>| [dot(&r[0], &a), dot(&r[1], &a), dot(&r[2], &a)],
        [r[0][2], r[1][2], r[2][2]],
        &p_dot,
        &v,
        &omega,
        drive,
        effects,
    );
    let [w0, w1, w2] = omega;
    let [a, b, c, d] = quat;
    let half = L::splat(0.5);
    let quat_dot = [
        half * (-b).mul_add(w0, (-c).mul_add(w1, -(d * w2))),
        half * a.mul_add(w0, c.mul_add(w2, -(d * w1))),
        half * a.mul_add(w1, d.mul_add(w0, -(b * w2))),
        half * a.mul_add(w2, b.mul_add(w1, -(c * w0))),
    ];
    [
        p_dot[0],
        p_dot[1],
        p_dot[2],
        quat_dot[0],
        quat_dot[1],
        quat_dot[2],
        quat_dot[3],
        v_dot[0],
        v_dot[1],
        v_dot[2],
        omega_dot[0],
        omega_dot[1],
        omega_dot[2],
    ]
}

/// The quaternion (rows `3..7`) of a state divided by its norm, as `NewtonEulerQuat::step`
/// after each step (the task's and the stepper's, `stepping.rs`).
#[inline(always)]
pub(super) fn renormalize<L: Lane, const D: usize>(x: &mut [L; D]) {
    let q = [x[3], x[4], x[5], x[6]];
    let norm = q[3]
        .mul_add(q[3], q[2].mul_add(q[2], q[1].mul_add(q[1], q[0] * q[0])))
        .sqrt();
    for i in 3..7 {
        x[i] = x[i] / norm;
    }
}

/// The task of `task.rs` for `"ne-quat"`: the job's trajectories `first ..`, a state of `D`
/// components per lane (native in `0..13`, the motor speeds in `13..13 + n` with first-order
/// motors), `FX` the effects. Each step: the quaternion renormalized, the sample checked for
/// finiteness, and its canonical `q` formed lane by lane by the reference's conversion with
/// the angles continued from the previous step's.
#[inline(always)]
pub(super) fn task<L: Shuffle, const D: usize, const FX: bool>(
    job: &Job<'_>,
    source: &dyn SpeedSource,
    first: usize,
    samples: &mut [f64],
    speeds_out: &mut [f64],
    outcomes: &mut [Result<()>],
) {
    let w = L::W;
    let count = outcomes.len();
    let chunks = count.div_ceil(w);
    let (tab, h) = (job.tableau, job.dt);
    let n_rotors = job.fleet.get(first).1.n_rotors();
    let motor = FX && job.effects.is_some_and(|e| e.motor());
    let motor_rows = if motor { n_rotors } else { 0 };
    assert!(
        D >= NATIVE + motor_rows,
        "a {D}-component state holds no {motor_rows} motor speeds"
    );
    let mut out = TaskOutput::new((job, first), samples, speeds_out, motor_rows, outcomes);
    let trajectories = chunk_trajectories(first, count, w);
    // The conversions need the sequence only.
    let model = NewtonEulerQuat::new(*job.fleet.get(first).0, job.options);
    let u0 = job.effects.map_or(&[][..], |e| e.u0);
    let mut alive = [0u32; GROUP];
    let mut x = [[L::splat(0.0); D]; GROUP];
    // Per task trajectory: the previous step's angles, from which the next are continued.
    let mut hints = vec![Vector3::zeros(); count];
    // Per task trajectory: its cost so far (with `job.cost`), summed lane by lane in the order
    // of the other kernels (`task.rs`): each sample's state term, then the step's input term.
    let mut costs = vec![0.0f64; if job.cost.is_some() { count } else { 0 }];
    for c in 0..chunks {
        let mut lanes = [[0.0; 8]; NATIVE];
        for l in 0..w {
            let local = c * w + l;
            let b = trajectories[c][l];
            let q0 = &job.q0[b];
            let native = model.native_from_q(q0);
            for i in 0..NATIVE {
                lanes[i][l] = native[i];
            }
            if local >= count {
                continue;
            }
            hints[local] = q0.fixed_rows::<3>(3).into_owned();
            match crate::rollout::check_finite(q0.as_slice(), job.first + b, 0, job.dt) {
                Ok(()) => {
                    alive[c] |= 1 << l;
                    if let Some(sink) = job.cost {
                        let q: [f64; 12] = std::array::from_fn(|i| q0[i]);
                        costs[local] += sink.cost.state(0, job.steps, &q);
                    }
                    if job.record.keeps(0, job.steps) {
                        out.write_q0(local, q0);
                        if motor_rows > 0 {
                            out.write_speeds0(local, &u0[b * motor_rows..(b + 1) * motor_rows]);
                        }
                    }
                }
                Err(e) => out.stop(local, 0, e),
            }
        }
        for i in 0..NATIVE {
            x[c][i] = L::load(&lanes[i]);
        }
        for r in 0..motor_rows {
            x[c][NATIVE + r] = L::from_fn(|l| u0[trajectories[c][l] * motor_rows + r]);
        }
    }
    let mut inputs = TaskInputs::<L, FX>::new(job, source, &trajectories[..chunks], motor_rows);
    let mut slot = 0;
    for k in 0..=job.steps {
        if job.cancel.polled_at(k) {
            out.cancel(&alive[..chunks], w, slot);
            break;
        }
        let keep = job.record.keeps(k, job.steps);
        let last = k == job.steps;
        inputs.step(tab, k, h, last);
        let mut any_alive = false;
        for c in 0..chunks {
            if alive[c] == 0 {
                continue;
            }
            any_alive = true;
            let xc = x[c];
            if k > 0 {
                let stopped = alive[c] & !finite_rows(&xc, 0, NATIVE + motor_rows);
                if stopped != 0 {
                    out.stop_non_finite::<L>(stopped, c * w, slot, k, job.dt);
                    alive[c] &= !stopped;
                }
                let cols: [[f64; 8]; NATIVE] = std::array::from_fn(|i| xc[i].to_array());
                for l in (0..w).filter(|&l| alive[c] & (1 << l) != 0) {
                    let local = c * w + l;
                    let native = QuatState::from_fn(|i, _| cols[i][l]);
                    let q = model.q_from_native(&native, &hints[local]);
                    hints[local] = q.fixed_rows::<3>(3).into_owned();
                    if let Some(sink) = job.cost {
                        let q: [f64; 12] = std::array::from_fn(|i| q[i]);
                        costs[local] += sink.cost.state(k, job.steps, &q);
                    }
                    if keep {
                        let row: &[f64; 12] = q.as_slice().try_into().expect("12 values");
                        out.write_row::<L>(local, slot, row);
                    }
                }
                if keep {
                    out.write_speeds(&xc, NATIVE, alive[c], c * w, slot);
                }
            }
            if last {
                continue;
            }
            inputs.chunk(c, k);
            if let Some(sink) = job.cost {
                let u: Vec<[f64; 8]> = (0..n_rotors)
                    .map(|r| inputs.speeds.command(0, r).to_array())
                    .collect();
                for l in (0..w).filter(|&l| alive[c] & (1 << l) != 0) {
                    costs[c * w + l] += sink.cost.input(|r| u[r][l]);
                }
            }
            let inputs = &inputs;
            let (vehicle, effect) = (&inputs.vehicles[c], inputs.effects.get(c));
            let mut next = tab.step_lanes(
                h,
                &xc,
                #[inline(always)]
                |i, zi| {
                    let mut zd = [L::splat(0.0); D];
                    let xd = match effect {
                        Some(fx) if FX => {
                            let drive = inputs.effect_drive(fx, c, i, zi, &mut zd, NATIVE);
                            derivative::<L, true>(vehicle, &job.options, zi, &drive, Some(fx))
                        }
                        _ => derivative::<L, false>(
                            vehicle,
                            &job.options,
                            zi,
                            &inputs.commanded(i).drive(),
                            None,
                        ),
                    };
                    zd[..NATIVE].copy_from_slice(&xd);
                    zd
                },
            );
            renormalize(&mut next);
            x[c] = next;
        }
        if keep {
            slot += 1;
        }
        if !any_alive {
            break;
        }
    }
    out.finish();
    inputs.finish();
    if let Some(sink) = job.cost {
        out.put_costs(sink, first, |local| costs[local]);
    }
}
