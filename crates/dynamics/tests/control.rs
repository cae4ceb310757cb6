//! Tests of the tracking controller (`fastrotor_dynamics::control`): the inversions, the
//! allocation, tracking, the designed error dynamics, margins and batches.

use crate::common;

use approx::assert_relative_eq;
use common::uniform_state;
use fastrotor_dynamics::control::*;
use fastrotor_dynamics::models::lagrange::LagrangeTerms;
use fastrotor_dynamics::vehicle::alternating_spins;
use fastrotor_dynamics::{
    layout, Error, EulerSequence, Model, ModelOptions, NewtonEuler, State, Vehicle,
};
use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::ops::AddAssign;

fn wide(v: &Vehicle, compensation: Compensation) -> ControllerConfig {
    ControllerConfig {
        compensation,
        speed_limits: SpeedLimits::new(0.0, 50.0 * v.hover_speed()).unwrap(),
        ..ControllerConfig::for_vehicle(v)
    }
}

/// The paper's vehicle with a full (non-diagonal) inertia, to exercise every term.
fn skewed() -> Vehicle {
    Vehicle {
        inertia: Matrix3::new(
            0.0131, 0.0007, -0.0004, 0.0007, 0.0142, 0.0009, -0.0004, 0.0009, 0.0234,
        ),
        ..Vehicle::paper()
    }
}

#[test]
fn rel_inversion_is_the_newton_euler_inversion() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let j = skewed().inertia;
    for seq in EulerSequence::ALL {
        for _ in 0..20 {
            let q = uniform_state(&mut rng, 1.0);
            let (eta, eta_dot) = (
                q.fixed_rows::<3>(3).into_owned(),
                q.fixed_rows::<3>(9).into_owned(),
            );
            if seq.singularity_distance(&eta) < 0.2 {
                continue;
            }
            let a = Vector3::new(
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
            );
            let t = LagrangeTerms::new(seq, &j, &eta, &eta_dot);
            let ne = j * (t.w_mat * a + t.w_dot_eta_dot) + t.omega.cross(&(j * t.omega));
            let rel = attitude_torque(Compensation::Rel, &j, &t, &a);
            assert_relative_eq!(rel, ne, epsilon = 1e-14, max_relative = 1e-12);
            // E-L is a different torque wherever W != I.
            let el = attitude_torque(Compensation::El, &j, &t, &a);
            assert!((el - ne).norm() > 1e-6 * ne.norm(), "{seq}");
        }
    }
}

#[test]
fn rel_on_the_ne_plant_gives_the_commanded_eta_ddot() {
    // Continuous control (the output evaluated at the state itself), no saturation: the N-E
    // plant's eta_ddot equals eta_ddot_cmd, gyroscopic torque included.
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let v = skewed();
    let hover = Hover {
        position: Vector3::new(0.3, -0.2, 1.0),
        yaw: 0.4,
    };
    // Gentle gains keep the random states away from the (weak) yaw-torque saturation.
    let gains = Gains::triple_pole(0.5, 1.5);
    for compensation in [Compensation::Rel, Compensation::El] {
        let ctl = Controller::new(&v, EulerSequence::Zyx, wide(&v, compensation)).unwrap();
        let ne = NewtonEuler::new(v.body().unwrap(), ModelOptions::default());
        let mixer = v.mixer().unwrap();
        let mut worst: f64 = 0.0;
        for _ in 0..50 {
            let mut q = uniform_state(&mut rng, 1.0) * 0.5;
            q[5] += 0.4;
            let mut st = ctl.start(&q);
            let out = ctl.update(&mut st, 0.0, 2e-3, &q, &hover, &gains);
            assert_eq!(out.saturated, 0);
            let qd = ne.q_derivative(&q, &mixer.drive(|i| st.u[i]));
            let eta_ddot = qd.fixed_rows::<3>(9).into_owned();
            worst = worst.max((eta_ddot - out.eta_ddot_cmd).norm() / out.eta_ddot_cmd.norm());
        }
        match compensation {
            Compensation::Rel => assert!(worst < 1e-10, "rel: {worst:e}"),
            _ => assert!(worst > 1e-3, "el should not invert N-E: {worst:e}"),
        }
    }
}

#[test]
fn allocation_round_trips_away_from_saturation() {
    let cases = [
        (
            "quad plus",
            layout::quad_plus(0.225, &alternating_spins(4)).unwrap(),
        ),
        (
            "quad x",
            layout::quad_x(0.2, &alternating_spins(4)).unwrap(),
        ),
        (
            "hexa x",
            layout::hexa_x(0.3, &alternating_spins(6)).unwrap(),
        ),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (name, rotors) in cases {
        let v = Vehicle {
            rotors,
            ..Vehicle::paper()
        };
        let alloc = Allocator::new(&v, SpeedLimits::new(0.0, 1e4).unwrap()).unwrap();
        let n = alloc.n_rotors();
        let mut u = vec![0.0; n];
        for _ in 0..100 {
            let t = v.mass * v.gravity * rng.random_range(0.7..1.5);
            let m = Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.02..0.02),
            );
            assert_eq!(alloc.allocate(t, &m, &mut u), 0, "{name}");
            let (t2, m2) = alloc.wrench(&u);
            let scale = t.abs().max(m.norm());
            assert!(
                (t2 - t).abs() <= 1e-12 * scale && (m2 - m).amax() <= 1e-12 * scale,
                "{name}: {t} {m:?} -> {t2} {m2:?}"
            );
        }
        // Clipping is counted.
        assert!(alloc.allocate(0.0, &Vector3::new(1.0, 0.0, 0.0), &mut u) > 0);
    }
    // Fewer than four independent wrench directions is rejected.
    let tri = Vehicle {
        rotors: layout::quad_plus(0.2, &alternating_spins(4)).unwrap()[..3].to_vec(),
        ..Vehicle::paper()
    };
    match Allocator::new(&tri, SpeedLimits::new(0.0, 1e4).unwrap()) {
        Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, "vehicle.rotors"),
        other => panic!("{other:?}"),
    }
}

/// The experiment's nominal gains: outer poles at 1 rad/s; inner at 10 rad/s for roll and pitch,
/// 1.5 rad/s for yaw.
fn nominal() -> Gains {
    Gains {
        position: Pid::triple_pole(1.0),
        attitude: Pid::triple_poles(&Vector3::new(10.0, 10.0, 1.5)),
    }
}

fn helix() -> Helix {
    Helix {
        start: Vector3::new(0.0, 0.0, 1.0),
        radius: 2.0,
        rate: 1.2,
        climb: 0.2,
        yaw: YawMode::Tangent,
    }
}

/// On the reference at t = 0 (position, velocity, the attitude its acceleration needs and
/// that attitude's rate) plus an attitude offset.
fn on_reference(v: &Vehicle, r: &impl Reference, offset: Vector3<f64>) -> State {
    let ctl = Controller::new(v, EulerSequence::Zyx, ControllerConfig::for_vehicle(v)).unwrap();
    let mut q = ctl.reference_state(r, 0.0);
    q.fixed_rows_mut::<3>(3).add_assign(&offset);
    q
}

fn closed_loop(v: &Vehicle, compensation: Compensation) -> ClosedLoop {
    let ctl = ControllerConfig {
        compensation,
        ..ControllerConfig::for_vehicle(v)
    };
    ClosedLoop::new(v, ClosedLoopConfig::default(), ctl).unwrap()
}

#[test]
fn every_compensation_tracks_the_helix_from_rest() {
    let v = Vehicle::paper();
    let h = helix();
    // From rest at the start point, level, facing the initial tangent.
    let mut q0 = State::zeros();
    q0.fixed_rows_mut::<3>(0).copy_from(&h.start);
    q0[5] = h.sample(0.0).yaw;
    // The start demands more than the 0.5 rad criterion at t = 0: run through it.
    let through = ClosedLoopConfig {
        criterion: Criterion {
            stop_on_violation: false,
            ..Criterion::default()
        },
        ..ClosedLoopConfig::default()
    };
    let on_ref = on_reference(&v, &h, Vector3::new(0.05, -0.05, 0.05));
    for c in Compensation::ALL {
        let ctl = ControllerConfig {
            compensation: c,
            ..ControllerConfig::for_vehicle(&v)
        };
        let cl = ClosedLoop::new(&v, through, ctl).unwrap();
        let s = cl
            .run(&q0, &h, &Gains::triple_pole(2.0, 10.0), 12_000, None)
            .unwrap()
            .summary;
        assert!(s.position_rmse < 0.05, "{c}: {s:?}");
        assert!(
            s.status.time().unwrap() < 1.0,
            "{c}: only the start violates: {s:?}"
        );
        // From the reference state (the experiment's start) it is stable throughout.
        let s = closed_loop(&v, c)
            .run(&on_ref, &h, &nominal(), 12_000, None)
            .unwrap()
            .summary;
        assert!(s.status.is_stable() && s.position_rmse < 0.05, "{c}: {s:?}");
    }
}

/// Per-axis sampled prediction of the designed error dynamics: with the output held over the
/// period, `e'' = -a_k`, `a_k = kp e_k + ki I_k + kd e'_k`, `I_{k+1} = I_k + T e_k`.
fn predicted(e0: Vector3<f64>, pid: &Pid, period: f64, samples: usize) -> Vec<Vector3<f64>> {
    let (mut e, mut ed, mut i) = (e0, Vector3::zeros(), Vector3::zeros());
    let mut out = vec![e];
    for _ in 0..samples {
        let a = pid.kp.component_mul(&e) + pid.ki.component_mul(&i) + pid.kd.component_mul(&ed);
        i += e * period;
        e += ed * period - a * (0.5 * period * period);
        ed -= a * period;
        out.push(e);
    }
    out
}

#[test]
fn rel_attitude_error_follows_the_designed_linear_dynamics() {
    let v = Vehicle::paper();
    let hover = Hover {
        position: Vector3::new(0.0, 0.0, 1.0),
        yaw: 0.0,
    };
    // No position feedback: the desired attitude stays level, so e obeys the inner loop alone.
    let gains = Gains {
        position: Pid::triple_pole(0.0),
        attitude: Pid::triple_pole(8.0),
    };
    let mut q0 = State::zeros();
    q0[2] = 1.0;
    q0.fixed_rows_mut::<3>(3)
        .copy_from(&Vector3::new(0.15, -0.1, 0.01));
    let steps = 2000; // 2 s
    let mut deviation = [0.0; 2];
    for (k, c) in [Compensation::Rel, Compensation::El]
        .into_iter()
        .enumerate()
    {
        let cl = closed_loop(&v, c);
        let out = cl.run(&q0, &hover, &gains, steps, Some(1)).unwrap();
        assert_eq!(out.summary.saturated_samples, 0, "{c}");
        let rec = out.records.unwrap();
        let period = cl.config().period();
        let pred = predicted(
            -q0.fixed_rows::<3>(3).into_owned(),
            &gains.attitude,
            period,
            rec.rows - 1,
        );
        let e0 = pred[0].norm();
        for (row, p) in pred.iter().enumerate() {
            let m = Vector3::from_column_slice(&rec.attitude_error[3 * row..3 * row + 3]);
            // Decay of the error norm, measured vs predicted, relative to the prediction.
            let t = rec.t[row];
            if [0.1, 0.2, 0.4, 0.8].iter().any(|&x| (t - x).abs() < 1e-9) {
                let rel = (m.norm() - p.norm()).abs() / p.norm();
                if c == Compensation::Rel {
                    assert!(
                        rel < 0.05,
                        "t = {t}: measured {} predicted {}",
                        m.norm(),
                        p.norm()
                    );
                }
            }
            deviation[k] = f64::max(deviation[k], (m - p).norm() / e0);
        }
    }
    // r-E-L realizes the design to well within 1 % of the initial error; E-L does not.
    assert!(deviation[0] < 1e-2, "rel deviation {}", deviation[0]);
    assert!(
        deviation[1] > 5.0 * deviation[0],
        "el {} vs rel {}",
        deviation[1],
        deviation[0]
    );
}

#[test]
fn margin_is_monotone_at_plus_minus_five_percent() {
    let v = Vehicle::paper();
    let h = helix();
    let q0 = on_reference(&v, &h, Vector3::new(0.05, -0.05, 0.05));
    let g = nominal();
    let steps = 8000;
    for (c, sc) in [
        (Compensation::Rel, GainScaling::Attitude),
        (Compensation::El, GainScaling::AttitudeKi),
    ] {
        let cl = closed_loop(&v, c);
        let m = cl
            .stability_margin(
                &q0,
                &h,
                &g,
                sc,
                steps,
                &MarginSearch {
                    rel_tol: 1e-2,
                    ..MarginSearch::default()
                },
                None,
            )
            .unwrap();
        assert!(
            m.margin > 1.0 && m.unstable.is_finite(),
            "{c} {}: {m:?}",
            sc.name()
        );
        let at = |s: f64| {
            cl.run(&q0, &h, &sc.apply(&g, s), steps, None)
                .unwrap()
                .summary
                .status
        };
        assert!(at(0.95 * m.margin).is_stable(), "{c} {}: {m:?}", sc.name());
        assert!(!at(1.05 * m.margin).is_stable(), "{c} {}: {m:?}", sc.name());
    }
}

#[test]
fn batch_equals_one_by_one() {
    let v = Vehicle::paper();
    let h = helix();
    let q0 = on_reference(&v, &h, Vector3::new(0.05, -0.05, 0.05));
    let base = nominal();
    let gains: Vec<Gains> = [0.5, 1.0, 3.0, 30.0, 80.0]
        .iter()
        .map(|&s| base.scale_attitude(s))
        .collect();
    let cl = closed_loop(&v, Compensation::El);
    let batch = cl
        .run_batch(&q0, &h, &gains, 3000, Some(5), Some(2))
        .unwrap();
    assert!(batch.iter().any(|o| o.summary.status.is_stable()));
    assert!(batch.iter().any(|o| !o.summary.status.is_stable()));
    for (g, b) in gains.iter().zip(&batch) {
        let one = cl.run(&q0, &h, g, 3000, Some(5)).unwrap();
        // Debug strings compare NaN (no samples after the transient yet) as equal.
        assert_eq!(format!("{:?}", one.summary), format!("{:?}", b.summary));
        let (r1, r2) = (one.records.unwrap(), b.records.clone().unwrap());
        let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(
            same(&r1.q, &r2.q)
                && same(&r1.u, &r2.u)
                && same(&r1.attitude_error, &r2.attitude_error)
        );
    }
}

#[test]
fn a_diverging_trajectory_is_reported_not_raised() {
    let v = Vehicle::paper();
    let h = helix();
    let q0 = on_reference(&v, &h, Vector3::new(0.05, -0.05, 0.05));
    let cl = closed_loop(&v, Compensation::El);
    let out = cl
        .run(&q0, &h, &nominal().scale_attitude_ki(50.0), 4000, Some(1))
        .unwrap();
    let s = out.summary;
    assert!(!s.status.is_stable(), "{s:?}");
    let stop = s.status.time().unwrap();
    let rec = out.records.unwrap();
    for row in 0..rec.rows {
        let finite = rec.q[12 * row..12 * row + 12].iter().all(|x| x.is_finite());
        assert_eq!(
            finite,
            rec.t[row].is_finite() && rec.t[row] <= stop,
            "row {row}"
        );
    }
    // Without stopping at the violation it runs on; the verdict is the first violation.
    let cfg = ClosedLoopConfig {
        criterion: Criterion {
            stop_on_violation: false,
            ..Criterion::default()
        },
        ..ClosedLoopConfig::default()
    };
    let cl2 = ClosedLoop::new(
        &v,
        cfg,
        ControllerConfig {
            compensation: Compensation::El,
            ..ControllerConfig::for_vehicle(&v)
        },
    )
    .unwrap();
    let out2 = cl2
        .run(&q0, &h, &nominal().scale_attitude_ki(50.0), 4000, None)
        .unwrap();
    assert_eq!(out2.summary.status, s.status);
    assert!(out2.summary.control_samples > s.control_samples);
}

#[test]
fn bad_arguments_name_themselves() {
    let v = Vehicle::paper();
    let name_of = |r: Result<(), Error>| match r {
        Err(Error::InvalidParameter { name, .. }) | Err(Error::Shape { name, .. }) => name,
        other => panic!("{other:?}"),
    };
    let cl = closed_loop(&v, Compensation::Rel);
    let h = helix();
    let mut g = nominal();
    g.attitude.ki[1] = -1.0;
    assert_eq!(
        name_of(cl.run(&State::zeros(), &h, &g, 10, None).map(|_| ())),
        "gains.attitude.ki[1]"
    );
    let g = nominal();
    assert_eq!(
        name_of(cl.run(&State::zeros(), &h, &g, 11, None).map(|_| ())),
        "steps"
    );
    assert_eq!(
        name_of(cl.run(&State::zeros(), &h, &g, 10, Some(2)).map(|_| ())),
        "record_every"
    );
    assert_eq!(name_of(SpeedLimits::new(10.0, 5.0).map(|_| ())), "u_max");
    assert_eq!(name_of(SpeedLimits::new(-1.0, 5.0).map(|_| ())), "u_min");
    let bad_tilt = ControllerConfig {
        max_tilt: 2.0,
        ..ControllerConfig::for_vehicle(&v)
    };
    assert_eq!(
        name_of(Controller::new(&v, EulerSequence::Zyx, bad_tilt).map(|_| ())),
        "max_tilt"
    );
    assert_eq!(
        name_of(
            ClosedLoop::new(
                &v,
                ClosedLoopConfig {
                    control_every: 0,
                    ..ClosedLoopConfig::default()
                },
                ControllerConfig::for_vehicle(&v)
            )
            .map(|_| ())
        ),
        "control_every"
    );
    assert_eq!(
        name_of("nope".parse::<Compensation>().map(|_| ())),
        "compensation"
    );
    assert_eq!(
        name_of(
            Helix {
                radius: -1.0,
                ..helix()
            }
            .validate()
        ),
        "radius"
    );
}

#[test]
fn public_types_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<ClosedLoop>();
    check::<Controller>();
    check::<Session>();
    check::<Trajectory>();
    check::<Outcome>();
}

#[test]
fn attitude_hold_is_the_inner_loop_alone() {
    let v = Vehicle::paper();
    let hold = Vector3::new(0.4, -0.3, 0.7);
    let cfg = ControllerConfig {
        attitude_hold: Some(hold),
        ..ControllerConfig::for_vehicle(&v)
    };
    let ctl = Controller::new(&v, EulerSequence::Zyx, cfg).unwrap();
    let h = helix();
    let g = nominal();
    let mut q = State::zeros();
    q.fixed_rows_mut::<3>(0)
        .copy_from(&Vector3::new(5.0, -3.0, 2.0));
    q.fixed_rows_mut::<3>(3)
        .copy_from(&(hold + Vector3::new(0.05, -0.05, 0.05)));
    q.fixed_rows_mut::<3>(9)
        .copy_from(&Vector3::new(0.1, 0.2, -0.1));
    let mut st = ctl.start(&q);
    let out = ctl.update(&mut st, 0.3, 2e-3, &q, &h, &g);
    // The held attitude, no feed-forward, the PID law on the attitude alone.
    assert_eq!(out.eta_ref, hold);
    assert_eq!(out.eta_dot_ref, Vector3::zeros());
    let e = hold - q.fixed_rows::<3>(3).into_owned();
    let e_dot = -q.fixed_rows::<3>(9).into_owned();
    let cmd = g.attitude.kp.component_mul(&e) + g.attitude.kd.component_mul(&e_dot);
    assert_relative_eq!(out.eta_ddot_cmd, cmd, epsilon = 1e-12);
    // The thrust's vertical part balances the weight; the position loop does not integrate.
    let z = EulerSequence::Zyx.rotation(&q.fixed_rows::<3>(3).into_owned())[(2, 2)];
    assert_relative_eq!(out.thrust * z, v.mass * v.gravity, epsilon = 1e-12);
    assert_eq!(st.position_integral, Vector3::zeros());
    assert_relative_eq!(st.attitude_integral, e * 2e-3, epsilon = 1e-15);
    // Flown with r-E-L on the N-E plant, the held attitude is reached.
    let cl = ClosedLoop::new(&v, ClosedLoopConfig::default(), cfg).unwrap();
    let mut q0 = State::zeros();
    q0.fixed_rows_mut::<3>(3)
        .copy_from(&(hold + Vector3::new(0.05, -0.05, 0.05)));
    let rec = cl.run(&q0, &h, &g, 6000, Some(1)).unwrap();
    assert!(rec.summary.status.is_stable(), "{:?}", rec.summary);
    let r = rec.records.unwrap();
    let last = &r.attitude_error[3 * (r.rows - 1)..];
    // roll and pitch poles at 10 rad/s, yaw at 1.5 rad/s: 6 s leave < 1e-3 rad of every axis.
    assert!(last.iter().all(|x| x.abs() < 1e-3), "{last:?}");
    // A held attitude beyond max_tilt is refused, naming the field.
    let bad = ControllerConfig {
        attitude_hold: Some(Vector3::new(0.9, 0.0, 0.0)),
        ..ControllerConfig::for_vehicle(&v)
    };
    match Controller::new(&v, EulerSequence::Zyx, bad) {
        Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, "attitude_hold"),
        other => panic!("{other:?}"),
    }
}
