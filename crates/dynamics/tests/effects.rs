//! The effects of DESIGN.md section 7 on the reference path: first-order motors, rotor,
//! parasitic and linear drag, wind. Off means bit-identical; on, each effect does what its
//! equation says, and the motor state converges at the scheme's order.

use fastrotor_dynamics::nalgebra::{Matrix3, Vector3};
use fastrotor_dynamics::{
    BatchExtras, Drag, Error, Extras, HeldSpeeds, Kernel, Model, ModelKind, ModelOptions, Motor,
    NewtonEuler, Scheme, Shared, SimConfig, Simulator, Sinusoid, State, Vehicle, Wind,
};

fn sim(
    veh: Vehicle,
    model: ModelKind,
    scheme: Scheme,
    dt: f64,
    options: ModelOptions,
) -> Simulator {
    let config = SimConfig {
        model,
        scheme,
        dt,
        options,
        ..SimConfig::default()
    };
    Simulator::new(veh, config).unwrap()
}

fn tumbling() -> State {
    State::from_column_slice(&[
        0.1, -0.2, 0.3, 0.2, -0.3, 0.4, 1.0, -0.5, 0.2, 0.6, -0.4, 0.8,
    ])
}

fn all_options() -> ModelOptions {
    ModelOptions {
        gyroscopic: true,
        rotor_acceleration: true,
        ..ModelOptions::default()
    }
}

fn every_effect() -> Vehicle {
    Vehicle {
        motor: Motor {
            time_constant: 0.03,
            speed_min: 0.0,
            speed_max: 900.0,
        },
        drag: Drag {
            linear: [0.25, 0.2, 0.3],
            parasitic: [0.01, 0.012, 0.02],
            rotor: [2e-4, 1e-4],
        },
        ..Vehicle::paper()
    }
}

#[test]
fn zero_coefficients_are_bit_identical_to_the_paper_models() {
    // A wind takes the rollout onto the effects path; with zero drag it must change no bit.
    let held: Vec<f64> = (0..40 * 4)
        .map(|i| 476.0 + ((i * 37) % 11) as f64 - 5.0)
        .collect();
    let wind = Extras {
        wind: Wind::Constant([3.0, -2.0, 1.0]),
        ..Extras::default()
    };
    for model in ModelKind::ALL {
        for scheme in Scheme::ALL {
            for options in [ModelOptions::default(), all_options()] {
                let s = sim(Vehicle::paper(), model, scheme, 0.01, options)
                    .with_kernel(Kernel::Reference)
                    .unwrap();
                let input = HeldSpeeds::new(&held, 4).unwrap();
                let today = s.rollout(&tumbling(), &input, 40).unwrap();
                let (with, speeds) = s.rollout_with(&tumbling(), &input, 40, &wind).unwrap();
                assert!(speeds.is_none());
                assert_eq!(today, with, "{model} {scheme} {options:?}");
                let sine = Sinusoid::paper();
                let today = s.rollout(&tumbling(), &sine, 40).unwrap();
                let (with, _) = s.rollout_with(&tumbling(), &sine, 40, &wind).unwrap();
                assert_eq!(today, with, "{model} {scheme} {options:?} sinusoid");
            }
        }
    }
}

#[test]
fn the_motor_is_a_first_order_lag_with_bounds() {
    let veh = Vehicle {
        motor: Motor {
            time_constant: 0.03,
            speed_min: 0.0,
            speed_max: 900.0,
        },
        ..Vehicle::paper()
    };
    let s = sim(
        veh,
        ModelKind::NewtonEuler,
        Scheme::Ode4,
        1e-3,
        ModelOptions::default(),
    );
    let cmd: Vec<f64> = [500.0, 1000.0, 476.0, 300.0].repeat(200);
    let extras = Extras {
        rotor_speeds0: Some(&[476.0; 4]),
        ..Extras::default()
    };
    let (_, u) = s
        .rollout_with(
            &State::zeros(),
            &HeldSpeeds::new(&cmd, 4).unwrap(),
            200,
            &extras,
        )
        .unwrap();
    let u = u.unwrap();
    for k in [0, 10, 50, 200] {
        let decay = (-(k as f64) * 1e-3 / 0.03).exp();
        // u(t) = target + (u0 - target) exp(-t / tau); the command 1000 is clamped to 900.
        for (i, target) in [500.0, 900.0, 476.0, 300.0].into_iter().enumerate() {
            let exact = target + (476.0 - target) * decay;
            let got = u[4 * k + i];
            // RK4 on a linear lag, h / tau = 1/30: global error about 1e-9 relative.
            assert!(
                (got - exact).abs() < 1e-8 * exact,
                "k={k} i={i}: {got} vs {exact}"
            );
        }
    }
    // Default initial speeds: the first command, clamped.
    let (_, u) = s
        .rollout_with(
            &State::zeros(),
            &HeldSpeeds::new(&cmd, 4).unwrap(),
            1,
            &Extras::default(),
        )
        .unwrap();
    assert_eq!(&u.unwrap()[..4], &[500.0, 900.0, 476.0, 300.0]);
}

#[test]
fn the_motor_state_drives_thrust_and_the_rotor_acceleration_torque() {
    // Spinning up from rest: with the motor the thrust builds up, without it it is at once full.
    let cmd = [600.0; 4 * 50];
    let input = HeldSpeeds::new(&cmd, 4).unwrap();
    let extras = Extras {
        rotor_speeds0: Some(&[0.0; 4]),
        ..Extras::default()
    };
    let lag = Vehicle {
        motor: Motor {
            time_constant: 0.05,
            ..Motor::default()
        },
        ..Vehicle::paper()
    };
    let s = sim(
        lag.clone(),
        ModelKind::RevisedEulerLagrange,
        Scheme::Ode3,
        1e-3,
        all_options(),
    );
    let (q, _) = s
        .rollout_with(&State::zeros(), &input, 50, &extras)
        .unwrap();
    let ideal = sim(
        Vehicle::paper(),
        ModelKind::RevisedEulerLagrange,
        Scheme::Ode3,
        1e-3,
        all_options(),
    );
    let q_ideal = ideal.rollout(&State::zeros(), &input, 50).unwrap();
    assert!(
        q[50 * 12 + 8] < 0.5 * q_ideal[50 * 12 + 8],
        "vertical speed lags"
    );
    // Rotors 1, 3 spin +1 and 2, 4 spin -1 at different commands: their spin-up reaction yaws
    // the body, -Jr sum s_i u_dot_i e3 = J_zz psi_ddot at level attitude.
    let (q_dot, u_dot) = s
        .derivative_with(
            &State::zeros(),
            &[800.0, 400.0, 800.0, 400.0],
            Some(&[500.0; 4]),
            None,
            [0.0; 3],
        )
        .unwrap();
    let u_dot = u_dot.unwrap();
    assert_eq!(u_dot, vec![6000.0, -2000.0, 6000.0, -2000.0]);
    let spin_rate = u_dot[0] - u_dot[1] + u_dot[2] - u_dot[3];
    let expected = -lag.rotor_inertia * spin_rate / lag.inertia[(2, 2)];
    assert!((q_dot[11] - expected).abs() < 1e-12 * expected.abs());
}

/// The N-E body-frame wrench of the drag, recovered from the native derivative:
/// `m (v_dot + omega x v + g R^T e3) - T e3` and `J omega_dot + omega x J omega - M`.
fn drag_of(
    veh: &Vehicle,
    x: &State,
    speeds: &[f64],
    wind: [f64; 3],
) -> (Vector3<f64>, Vector3<f64>) {
    let opts = ModelOptions {
        gyroscopic: false,
        ..ModelOptions::default()
    };
    let mixer = veh.mixer().unwrap();
    let mut drive = mixer.drive(|i| speeds[i]);
    drive.wind = wind;
    let ne = NewtonEuler::new(veh.body().unwrap(), opts);
    let xd = ne.derivative(x, &drive);
    let r = opts.sequence.rotation(&Vector3::new(x[3], x[4], x[5]));
    let v = Vector3::new(x[6], x[7], x[8]);
    let omega = Vector3::new(x[9], x[10], x[11]);
    let v_dot = Vector3::new(xd[6], xd[7], xd[8]);
    let omega_dot = Vector3::new(xd[9], xd[10], xd[11]);
    let gravity_body = r.transpose() * Vector3::new(0.0, 0.0, veh.gravity);
    let force = (v_dot + omega.cross(&v) + gravity_body) * veh.mass - Vector3::z() * drive.thrust;
    let moment =
        veh.inertia * omega_dot + omega.cross(&(veh.inertia * omega)) - Vector3::from(drive.torque);
    (force, moment)
}

#[test]
fn drag_forces_are_applied_where_the_design_says() {
    let x = tumbling(); // native N-E state [p, eta, v, omega]
    let speeds = [470.0, 480.0, 490.0, 500.0];
    let wind = [2.0, -1.0, 0.5];
    let rot = ModelOptions::default()
        .sequence
        .rotation(&Vector3::new(x[3], x[4], x[5]));
    let v = Vector3::new(x[6], x[7], x[8]);
    let omega = Vector3::new(x[9], x[10], x[11]);
    let v_a = v - rot.transpose() * Vector3::from(wind);
    // Rotor drag, hub by hub.
    let veh = Vehicle {
        drag: Drag {
            rotor: [3e-4, 1e-4],
            ..Drag::default()
        },
        ..Vehicle::paper()
    };
    let d = Matrix3::from_diagonal(&Vector3::new(3e-4, 3e-4, 1e-4));
    let (mut f, mut m) = (Vector3::zeros(), Vector3::zeros());
    for (rotor, u) in veh.rotors.iter().zip(speeds) {
        let h = -(d * (v_a + omega.cross(&rotor.position))) * u;
        f += h;
        m += rotor.position.cross(&h);
    }
    let (force, moment) = drag_of(&veh, &x, &speeds, wind);
    assert!((force - f).norm() < 1e-12 * f.norm(), "{force} vs {f}");
    assert!((moment - m).norm() < 1e-9 * m.norm(), "{moment} vs {m}");
    // Parasitic drag at the centre of mass: no moment.
    let c = Vector3::new(0.01, 0.02, 0.03);
    let veh = Vehicle {
        drag: Drag {
            parasitic: c.into(),
            ..Drag::default()
        },
        ..Vehicle::paper()
    };
    let (force, moment) = drag_of(&veh, &x, &speeds, wind);
    let expected = -c.component_mul(&v_a) * v_a.norm();
    assert!((force - expected).norm() < 1e-12 * expected.norm());
    assert!(moment.norm() < 1e-12);
    // Linear drag in the world frame, against p_dot - w.
    let a = Vector3::new(0.2, 0.3, 0.4);
    let veh = Vehicle {
        drag: Drag {
            linear: a.into(),
            ..Drag::default()
        },
        ..Vehicle::paper()
    };
    let (force, _) = drag_of(&veh, &x, &speeds, wind);
    let expected = rot.transpose() * -a.component_mul(&(rot * v - Vector3::from(wind)));
    assert!((force - expected).norm() < 1e-12 * expected.norm());
}

#[test]
fn a_hovering_vehicle_with_linear_drag_drifts_with_the_wind() {
    let a = 0.3;
    let veh = Vehicle {
        drag: Drag {
            linear: [a, a, a],
            ..Drag::default()
        },
        ..Vehicle::paper()
    };
    let hover = [veh.hover_speed(); 4 * 500];
    for model in ModelKind::ALL {
        let s = sim(
            veh.clone(),
            model,
            Scheme::Ode4,
            0.01,
            ModelOptions::default(),
        );
        let extras = Extras {
            wind: Wind::Constant([4.0, -2.0, 0.0]),
            ..Extras::default()
        };
        let (q, _) = s
            .rollout_with(
                &State::zeros(),
                &HeldSpeeds::new(&hover, 4).unwrap(),
                500,
                &extras,
            )
            .unwrap();
        // m v_dot = -a (v - w): v(t) = w (1 - exp(-a t / m)).
        let decay = 1.0 - (-a * 5.0 / veh.mass).exp();
        assert!((q[500 * 12 + 6] - 4.0 * decay).abs() < 1e-8, "{model}");
        assert!((q[500 * 12 + 7] + 2.0 * decay).abs() < 1e-8, "{model}");
        assert!(q[500 * 12 + 3..500 * 12 + 6]
            .iter()
            .all(|e| e.abs() < 1e-12));
    }
}

/// The observed order of `scheme` with every effect on: errors at `dt` and `dt / 2` against
/// a fine ode5 solution.
fn observed_order(model: ModelKind, scheme: Scheme) -> f64 {
    let (t_end, dt) = (0.4, 0.02);
    let sine = Sinusoid::new(
        vec![470.0, 480.0, 475.0, 478.0],
        vec![40.0, 30.0, 35.0, 20.0],
        vec![9.0, 13.0, 7.0, 11.0],
        vec![0.0, 1.0, 2.0, 3.0],
    )
    .unwrap();
    let wind = Wind::Sinusoid {
        offset: [3.0, -1.0, 0.5],
        amplitude: [1.0, 0.5, 0.2],
        omega: [2.0, 3.0, 5.0],
        phase: [0.0, 0.3, 0.7],
    };
    let extras = Extras {
        rotor_speeds0: Some(&[476.0; 4]),
        wind,
    };
    let end = |scheme: Scheme, h: f64| {
        let steps = (t_end / h).round() as usize;
        let s = sim(every_effect(), model, scheme, h, all_options());
        let (q, u) = s.rollout_with(&tumbling(), &sine, steps, &extras).unwrap();
        let mut z = q[steps * 12..].to_vec();
        z.extend(u.unwrap()[steps * 4..].iter().map(|u| u * 1e-3));
        z
    };
    let exact = end(Scheme::Ode5, dt / 64.0);
    let err = |h: f64| {
        end(scheme, h)
            .iter()
            .zip(&exact)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    (err(dt) / err(dt / 2.0)).log2()
}

#[test]
fn motor_states_converge_at_the_schemes_order() {
    for model in [ModelKind::NewtonEuler, ModelKind::RevisedEulerLagrange] {
        for scheme in [Scheme::Ode1, Scheme::Ode2, Scheme::Ode3, Scheme::Ode4] {
            let p = observed_order(model, scheme);
            let order = scheme.order() as f64;
            assert!(
                (p - order).abs() < 0.35,
                "{model} {scheme}: order {p:.2}, expected {order}"
            );
        }
    }
}

#[test]
fn bad_effect_inputs_name_the_field() {
    let name_of = |e: Error| match e {
        Error::InvalidParameter { name, .. } | Error::Shape { name, .. } => name,
        other => panic!("{other:?}"),
    };
    let veh = Vehicle {
        motor: Motor {
            time_constant: -1.0,
            ..Motor::default()
        },
        ..Vehicle::paper()
    };
    let e = Simulator::new(veh, SimConfig::default()).unwrap_err();
    assert_eq!(name_of(e), "motor.time_constant");
    // A motor too fast for the explicit step.
    let fast = Vehicle {
        motor: Motor {
            time_constant: 0.004,
            ..Motor::default()
        },
        ..Vehicle::paper()
    };
    let e = Simulator::new(fast.clone(), SimConfig::default()).unwrap_err();
    assert_eq!(name_of(e), "motor.time_constant");
    Simulator::new(
        fast,
        SimConfig {
            dt: 0.008,
            ..SimConfig::default()
        },
    )
    .unwrap();
    let ideal = Simulator::new(Vehicle::paper(), SimConfig::default()).unwrap();
    let cmd = [476.0; 4 * 3];
    let input = HeldSpeeds::new(&cmd, 4).unwrap();
    let extras = Extras {
        rotor_speeds0: Some(&[476.0; 4]),
        ..Extras::default()
    };
    let e = ideal
        .rollout_with(&State::zeros(), &input, 3, &extras)
        .unwrap_err();
    assert_eq!(name_of(e), "rotor_speeds0");
    let short = [0.0; 6];
    let extras = Extras {
        wind: Wind::Held(&short),
        ..Extras::default()
    };
    let e = ideal
        .rollout_with(&State::zeros(), &input, 3, &extras)
        .unwrap_err();
    assert_eq!(name_of(e), "wind");
    let motor = Simulator::new(every_effect(), SimConfig::default()).unwrap();
    let extras = Extras {
        rotor_speeds0: Some(&[476.0; 3]),
        ..Extras::default()
    };
    let e = motor
        .rollout_with(&State::zeros(), &input, 3, &extras)
        .unwrap_err();
    assert_eq!(name_of(e), "rotor_speeds0");
    // The fast kernels carry the effects: an explicit one runs them, as the reference does to
    // rounding (tests/simd_kernels.rs compares them in depth).
    let reference = motor
        .clone()
        .with_kernel(Kernel::Reference)
        .unwrap()
        .rollout(&State::zeros(), &input, 3)
        .unwrap();
    for k in [Kernel::Avx2, Kernel::Avx512] {
        if k.is_supported() {
            let fast = motor.clone().with_kernel(k).unwrap();
            let q = fast.rollout(&State::zeros(), &input, 3).unwrap();
            for (a, b) in q.iter().zip(&reference) {
                assert!(
                    (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                    "{k:?}: {a} vs {b}"
                );
            }
            let e = fast
                .rollout_with(&State::zeros(), &input, 3, &extras)
                .unwrap_err();
            assert_eq!(name_of(e), "rotor_speeds0");
        }
    }
    // A vehicle with effects, alone or in a batch: the same bits.
    let single = motor.rollout(&State::zeros(), &input, 3).unwrap();
    let (batch, outcomes) = motor
        .rollout_batch(
            &[State::zeros(); 2],
            &fastrotor_dynamics::Shared(input),
            3,
            None,
        )
        .unwrap();
    assert!(outcomes.iter().all(|r| r.is_ok()));
    assert_eq!(&batch[..single.len()], &single[..]);
    assert_eq!(&batch[single.len()..], &single[..]);
}

#[test]
fn the_closed_loop_flies_the_motor_state() {
    use fastrotor_dynamics::control::{
        ClosedLoop, ClosedLoopConfig, ControllerConfig, Gains, Helix, YawMode,
    };
    let helix = Helix {
        start: Vector3::zeros(),
        radius: 1.0,
        rate: 0.5,
        climb: 0.1,
        yaw: YawMode::Held(0.0),
    };
    let rmse = |tau: f64| {
        let v = Vehicle {
            motor: Motor {
                time_constant: tau,
                ..Motor::default()
            },
            ..Vehicle::paper()
        };
        let cl = ClosedLoop::new(
            &v,
            ClosedLoopConfig::default(),
            ControllerConfig::for_vehicle(&v),
        )
        .unwrap();
        let out = cl
            .run(
                &State::zeros(),
                &helix,
                &Gains::triple_pole(2.0, 10.0),
                6000,
                None,
            )
            .unwrap();
        assert!(out.summary.status.is_stable(), "tau_m = {tau}");
        out.summary.position_rmse
    };
    let (ideal, fast, slow) = (rmse(0.0), rmse(1e-3), rmse(0.04));
    // A motor much faster than the control period is nearly ideal; a slow one lags.
    assert!((fast - ideal).abs() < 0.02 * ideal, "{fast} vs {ideal}");
    assert!(slow > 1.05 * ideal, "{slow} vs {ideal}");
}

/// `ne-quat` with every effect on (motor states, rotor, parasitic and linear drag, a wind, the
/// rotor-acceleration torque): the same dynamics as N-E in other coordinates, so the two agree
/// to integration error away from the singularity (q and the motor speeds), and it flies on
/// through pitch = 90 deg, in a batch with per-trajectory vehicles and winds too.
#[test]
fn ne_quat_carries_every_effect() {
    let cmd: Vec<f64> = (0..400 * 4)
        .map(|i| 476.0 + 8.0 * ((i * 37 % 23) as f64 / 23.0 - 0.5))
        .collect();
    let extras = Extras {
        rotor_speeds0: Some(&[470.0, 480.0, 476.0, 478.0]),
        wind: Wind::Sinusoid {
            offset: [2.0, -1.0, 0.5],
            amplitude: [1.0, 0.5, 0.2],
            omega: [0.7, 1.3, 2.1],
            phase: [0.0, 0.5, 1.0],
        },
    };
    let s_ne = sim(
        every_effect(),
        ModelKind::NewtonEuler,
        Scheme::Ode4,
        1e-3,
        all_options(),
    );
    let s_quat = sim(
        every_effect(),
        ModelKind::NewtonEulerQuat,
        Scheme::Ode4,
        1e-3,
        all_options(),
    );
    let input_1k = HeldSpeeds::new(&cmd, 4).unwrap();
    let (qn, un) = s_ne
        .rollout_with(&tumbling(), &input_1k, 400, &extras)
        .unwrap();
    let (qq, uq) = s_quat
        .rollout_with(&tumbling(), &input_1k, 400, &extras)
        .unwrap();
    let (un, uq) = (un.unwrap(), uq.unwrap());
    let worst = qn
        .iter()
        .zip(&qq)
        .map(|(a, b)| (a - b).abs() / (1.0 + a.abs()))
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "ne vs ne-quat with effects: {worst:e}");
    let worst_u = un
        .iter()
        .zip(&uq)
        .map(|(a, b)| (a - b).abs() / a.abs())
        .fold(0.0, f64::max);
    assert!(worst_u < 1e-12, "motor speeds: {worst_u:e}");
    // The effects matter: without them the trajectory differs.
    let plain = sim(
        Vehicle::paper(),
        ModelKind::NewtonEulerQuat,
        Scheme::Ode4,
        1e-3,
        all_options(),
    )
    .rollout(&tumbling(), &input_1k, 400)
    .unwrap();
    assert!((plain[plain.len() - 12] - qq[qq.len() - 12]).abs() > 1e-3);
    // Through the singularity: pitching up at 3 rad/s from 1.2 rad, with drag and a motor.
    let mut q0 = State::zeros();
    q0[4] = 1.2;
    q0[10] = 3.0;
    let hover = [every_effect().hover_speed(); 4 * 100];
    let hover = HeldSpeeds::new(&hover, 4).unwrap();
    let s = sim(
        every_effect(),
        ModelKind::NewtonEulerQuat,
        Scheme::Ode4,
        0.01,
        all_options(),
    );
    let (q, _) = s.rollout_with(&q0, &hover, 100, &extras).unwrap();
    assert!(q.iter().all(|v| v.is_finite()));
    assert!(q
        .chunks(12)
        .any(|x| x[4] > std::f64::consts::FRAC_PI_2 + 0.2));
    // In a batch with per-trajectory vehicles and winds: each trajectory as it alone.
    let vehicles = [
        every_effect(),
        Vehicle {
            mass: 1.4,
            ..every_effect()
        },
    ];
    let winds = [Wind::Constant([1.0, 2.0, 0.0]), extras.wind];
    let samples = 101;
    let mut out = vec![0.0; 2 * samples * 12];
    let mut speeds = vec![0.0; 2 * samples * 4];
    let outcomes = s
        .rollout_batch_with_into(
            Some(&vehicles),
            &[q0; 2],
            &Shared(hover),
            100,
            &BatchExtras {
                rotor_speeds0: None,
                winds: &winds,
            },
            Some(2),
            &mut out,
            Some(&mut speeds),
        )
        .unwrap();
    assert!(outcomes.iter().all(|r| r.is_ok()));
    for b in 0..2 {
        let alone = sim(
            vehicles[b].clone(),
            ModelKind::NewtonEulerQuat,
            Scheme::Ode4,
            0.01,
            all_options(),
        );
        let (q, u) = alone
            .rollout_with(
                &q0,
                &hover,
                100,
                &Extras {
                    rotor_speeds0: None,
                    wind: winds[b],
                },
            )
            .unwrap();
        assert_eq!(q[..], out[b * samples * 12..(b + 1) * samples * 12]);
        assert_eq!(
            u.unwrap()[..],
            speeds[b * samples * 4..(b + 1) * samples * 4]
        );
    }
}
