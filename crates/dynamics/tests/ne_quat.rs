//! The singularity-free Newton-Euler model `"ne-quat"` (docs/design.md section 7): it is N-E in
//! other coordinates (agreement at the scheme's order), it flies through the Euler singularity
//! where N-E stops, and it conserves energy and angular momentum as N-E does.

use std::f64::consts::FRAC_PI_2;

use fastrotor_dynamics::nalgebra::{Matrix3, Vector3};
use fastrotor_dynamics::{
    Error, EulerSequence, HeldSpeeds, ModelKind, ModelOptions, Scheme, SimConfig, Simulator,
    Sinusoid, State, Vehicle,
};

fn sim(model: ModelKind, scheme: Scheme, dt: f64, seq: EulerSequence, veh: Vehicle) -> Simulator {
    let config = SimConfig {
        model,
        scheme,
        dt,
        options: ModelOptions {
            sequence: seq,
            ..ModelOptions::default()
        },
        ..SimConfig::default()
    };
    Simulator::new(veh, config).unwrap()
}

fn sample(q: &[f64], k: usize) -> State {
    State::from_column_slice(&q[k * 12..k * 12 + 12])
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn agrees_with_ne_at_the_schemes_order() {
    // A tumbling start away from the singularity, uneven rotor speeds, 1 s.
    let q0 = State::from_column_slice(&[
        0.1, -0.2, 0.3, 0.3, -0.2, 0.5, 0.4, -0.3, 0.2, 0.5, -0.4, 0.3,
    ]);
    let u = Sinusoid::new(
        vec![470.0, 480.0, 476.0, 474.0],
        vec![5.0, 3.0, 0.0, 4.0],
        vec![3.0, 5.0, 1.0, 2.0],
        vec![0.0, 1.0, 0.0, 2.0],
    )
    .unwrap();
    for seq in [EulerSequence::Zyx, EulerSequence::Xyz, EulerSequence::Zxz] {
        for scheme in [Scheme::Ode1, Scheme::Ode2, Scheme::Ode3, Scheme::Ode4] {
            let err = |dt: f64| {
                let steps = (0.5 / dt).round() as usize;
                let run = |m| {
                    sim(m, scheme, dt, seq, Vehicle::paper())
                        .rollout(&q0, &u, steps)
                        .unwrap()
                };
                max_diff(
                    &run(ModelKind::NewtonEulerQuat),
                    &run(ModelKind::NewtonEuler),
                )
            };
            let (coarse, fine) = (err(0.02), err(0.01));
            let slope = (coarse / fine).log2();
            let order = scheme.order() as f64;
            assert!(coarse < 1e-2, "{seq} {scheme}: difference {coarse:e}");
            assert!(
                (slope - order).abs() < 0.5,
                "{seq} {scheme}: difference {coarse:e} -> {fine:e}, slope {slope:.2}, order {order}"
            );
        }
    }
}

/// Hover speeds, a rotation about the middle axis `b` at `rate`: `omega = rate e_b` is a
/// principal axis of the diagonal inertia and the rotors exert no torque (`Omega_r = 0`), so the
/// exact solution is `eta = (0, eta2_0 + rate t, 0)`.
fn pitch_through(eta2_0: f64, rate: f64) -> State {
    let mut q = State::zeros();
    q[4] = eta2_0;
    q[10] = rate;
    q
}

#[test]
fn flies_through_the_singularity_where_ne_stops() {
    let veh = Vehicle::paper();
    let steps = 100;
    let dt = 0.01;
    let hover = vec![veh.hover_speed(); 4 * steps];
    let u = HeldSpeeds::new(&hover, 4).unwrap();
    for seq in EulerSequence::ALL {
        let singular = if seq.is_proper() { 0.0 } else { FRAC_PI_2 };
        for (start, rate) in [
            (singular - 0.37, 2.0),
            (singular + 0.41, -2.0),
            (singular, 2.0),
        ] {
            let q0 = pitch_through(start, rate);
            let exact = |k: usize| start + rate * k as f64 * dt;
            if start != singular {
                // N-E stops with a singularity error (a sample near the singular value, or a
                // step too large to resolve the dynamics there), or leaves the exact solution.
                let ne = sim(ModelKind::NewtonEuler, Scheme::Ode4, dt, seq, veh.clone());
                match ne.rollout(&q0, &u, steps) {
                    Err(Error::Singularity { .. } | Error::Unresolved { .. }) => {}
                    Err(e) => panic!("{seq}: {e}"),
                    Ok(q) => {
                        let off = (0..=steps)
                            .map(|k| (q[k * 12 + 4] - exact(k)).abs())
                            .fold(0.0, f64::max);
                        assert!(
                            off > 0.1,
                            "{seq}: N-E followed the exact solution ({off:e})"
                        );
                    }
                }
            }
            let quat = sim(
                ModelKind::NewtonEulerQuat,
                Scheme::Ode4,
                dt,
                seq,
                veh.clone(),
            );
            let q = quat.rollout(&q0, &u, steps).unwrap();
            for k in 0..=steps {
                let s = sample(&q, k);
                let eta2 = exact(k);
                assert!(
                    (s[4] - eta2).abs() < 1e-9,
                    "{seq} k={k}: eta2 {} vs {eta2}",
                    s[4]
                );
                assert!(s[3].abs() < 1e-9 && s[5].abs() < 1e-9, "{seq} k={k}: {s}");
                let distance = seq.singularity_distance(&Vector3::new(0.0, s[4], 0.0));
                if distance > 1e-3 {
                    let rates = Vector3::new(s[9], s[10], s[11]);
                    assert!(
                        (rates - Vector3::new(0.0, rate, 0.0)).amax() < 1e-9,
                        "{seq} k={k}: {s}"
                    );
                }
                assert!(s.iter().all(|v| v.is_finite()), "{seq} k={k}: {s}");
            }
            // The continued angle really crossed the singular value.
            let last = sample(&q, steps)[4];
            assert!((last - singular).signum() == rate.signum() && (last - singular).abs() > 1.0);
        }
    }
}

/// Total energy and world-frame angular momentum of canonical `q` with the rotors off.
fn invariants(veh: &Vehicle, seq: EulerSequence, q: &State) -> (f64, Vector3<f64>) {
    let eta = Vector3::new(q[3], q[4], q[5]);
    let omega = seq.w_matrix(&eta) * Vector3::new(q[9], q[10], q[11]);
    let p_dot = Vector3::new(q[6], q[7], q[8]);
    let j = veh.inertia;
    let energy = 0.5 * veh.mass * p_dot.norm_squared()
        + veh.mass * veh.gravity * q[2]
        + 0.5 * omega.dot(&(j * omega));
    (energy, seq.rotation(&eta) * (j * omega))
}

#[test]
fn conserves_energy_and_angular_momentum_like_ne() {
    // A free tumble (rotors off) of a body with a full inertia matrix.
    let veh = Vehicle {
        inertia: Matrix3::new(
            0.02, 0.002, -0.001, 0.002, 0.015, 0.0015, -0.001, 0.0015, 0.03,
        ),
        ..Vehicle::paper()
    };
    let seq = EulerSequence::Zyx;
    let q0 = State::from_column_slice(&[
        0.0, 0.0, 0.0, 0.2, 1.1, -0.3, 1.0, -0.5, 2.0, 0.7, 1.6, -0.9,
    ]);
    let dt = 1e-3;
    let (e0, l0) = invariants(&veh, seq, &q0);
    let drift = |q: &[f64], samples: usize| {
        (0..samples)
            .map(|k| {
                let (e, l) = invariants(&veh, seq, &sample(q, k));
                ((e - e0).abs() / e0.abs(), (l - l0).norm() / l0.norm())
            })
            .fold((0.0, 0.0), |a: (f64, f64), b| (a.0.max(b.0), a.1.max(b.1)))
    };
    // ne-quat over a tumble that reaches the singularity; N-E over the stretch before it
    // comes within 0.2 rad.
    let steps = 4000;
    let off = vec![0.0; 4 * steps];
    let u = HeldSpeeds::new(&off, 4).unwrap();
    let quat = sim(
        ModelKind::NewtonEulerQuat,
        Scheme::Ode4,
        dt,
        seq,
        veh.clone(),
    );
    let q = quat.rollout(&q0, &u, steps).unwrap();
    let distance = |k: usize| seq.singularity_distance(&Vector3::new(0.0, q[k * 12 + 4], 0.0));
    let closest = (0..=steps).map(distance).fold(f64::INFINITY, f64::min);
    assert!(
        closest < 0.02,
        "the tumble was meant to reach the singularity ({closest})"
    );
    let ne_samples = (0..=steps).position(|k| distance(k) < 0.2).unwrap();
    assert!(ne_samples > 100, "{ne_samples}");
    let ne = sim(ModelKind::NewtonEuler, Scheme::Ode4, dt, seq, veh.clone());
    let ne_q = ne.rollout(&q0, &u, ne_samples).unwrap();
    let (ne_e, ne_l) = drift(&ne_q, ne_samples + 1);
    let (qe_short, ql_short) = drift(&q, ne_samples + 1);
    assert!(ne_e < 1e-10 && ne_l < 1e-10, "N-E drift {ne_e:e} {ne_l:e}");
    assert!(
        qe_short < 1e-10 && ql_short < 1e-10,
        "ne-quat drift {qe_short:e} {ql_short:e}"
    );
    // Both are the same dynamics: over that stretch they agree to integration error.
    assert!(max_diff(&ne_q, &q[..ne_q.len()]) < 1e-8);
    // Over the whole tumble, through the singularity, read from the native state (its canonical
    // rates near the singularity carry the Euler angles' 1/distance round-off).
    let model =
        fastrotor_dynamics::NewtonEulerQuat::new(veh.body().unwrap(), quat.config().options);
    let mut x = model.native_from_q(&q0);
    let drive = veh.mixer().unwrap().drive(|_| 0.0);
    let mut worst: f64 = 0.0;
    for k in 0..steps {
        x = model.step(
            &fastrotor_dynamics::scheme::ODE4,
            k as f64 * dt,
            dt,
            &x,
            |_| drive,
        );
        let omega = Vector3::new(x[10], x[11], x[12]);
        let quat_v = fastrotor_dynamics::nalgebra::Vector4::new(x[3], x[4], x[5], x[6]);
        let r = fastrotor_dynamics::models::newton_euler_quat::rotation(&quat_v);
        let l = r * (veh.inertia * omega);
        let v = Vector3::new(x[7], x[8], x[9]);
        let e = 0.5 * veh.mass * v.norm_squared()
            + veh.mass * veh.gravity * x[2]
            + 0.5 * omega.dot(&(veh.inertia * omega));
        worst = worst
            .max((e - e0).abs() / e0.abs())
            .max((l - l0).norm() / l0.norm());
    }
    assert!(
        worst < 1e-9,
        "ne-quat drift over the whole tumble {worst:e}"
    );
    eprintln!("drift: ne {ne_e:e} {ne_l:e}; ne-quat {qe_short:e} {ql_short:e}, whole {worst:e}");
}

#[test]
fn ne_quat_never_reports_a_singularity_and_runs_on_every_kernel() {
    let s = sim(
        ModelKind::NewtonEulerQuat,
        Scheme::Ode3,
        0.01,
        EulerSequence::Zyx,
        Vehicle::paper(),
    );
    // The fast kernels integrate it too (tests/simd_kernels.rs compares them).
    assert_eq!(s.kernel(), fastrotor_dynamics::Kernel::Auto.resolve());
    for k in fastrotor_dynamics::Kernel::ALL {
        assert_eq!(s.clone().with_kernel(k).is_ok(), k.is_supported());
    }
    assert_eq!(
        "ne-quat".parse::<ModelKind>().unwrap(),
        ModelKind::NewtonEulerQuat
    );
    assert_eq!(
        "Newton_Euler_Quaternion".parse::<ModelKind>().unwrap(),
        ModelKind::NewtonEulerQuat
    );
}
