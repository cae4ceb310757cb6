//! The stateful stepper equals the rollout of its kernel bit for bit under the same held
//! inputs: the reference stepper the reference rollout for every model and scheme, the lane
//! stepper the fast-kernel rollout (AVX2 and AVX-512, where the CPU has them) for every
//! model (`ne-quat` on its own lanes), scheme and a non-`zyx` sequence, read after each call
//! by `read_q` or by the fused `step_into`; alone and in batches (parallel from 64
//! on the reference path, 4096 on the lanes: [`PARALLEL`]), with a shared vehicle and with one vehicle per
//! trajectory; stopped trajectories, resets and bad input.

use fastrotor_dynamics::stepper::Status;
use fastrotor_dynamics::{
    BatchExtras, Drag, EulerSequence, HeldBatch, Kernel, ModelKind, ModelOptions, Motor, Scheme,
    SimConfig, Simulator, State, Vehicle, Wind,
};

fn q0s(batch: usize) -> Vec<State> {
    (0..batch)
        .map(|b| {
            // Repeating after 300 trajectories: the roll stays within a few radians.
            let s = (b % 300) as f64;
            State::from_column_slice(&[
                0.1 * s,
                -0.2,
                0.3,
                0.3 - 0.01 * s,
                -0.2,
                0.5,
                0.4,
                -0.3,
                0.2,
                0.5,
                -0.4 + 0.02 * s,
                0.3,
            ])
        })
        .collect()
}

/// Held speeds of call `c` for trajectory `b`.
fn speeds(c: usize, b: usize) -> [f64; 4] {
    let x = (c * 7 + b * 3) as f64;
    [470.0 + x % 11.0, 480.0 - x % 5.0, 476.0, 474.0 + (x % 3.0)]
}

fn check(model: ModelKind, scheme: Scheme, batch: usize, vehicles: Option<&[Vehicle]>) {
    check_on(
        Kernel::Reference,
        EulerSequence::Zyx,
        model,
        scheme,
        batch,
        vehicles,
    )
}

fn check_on(
    kernel: Kernel,
    sequence: EulerSequence,
    model: ModelKind,
    scheme: Scheme,
    batch: usize,
    vehicles: Option<&[Vehicle]>,
) {
    let config = SimConfig {
        model,
        scheme,
        dt: 0.01,
        options: ModelOptions {
            sequence,
            ..ModelOptions::default()
        },
        ..SimConfig::default()
    };
    let sim = Simulator::new(Vehicle::paper(), config)
        .unwrap()
        .with_kernel(kernel)
        .unwrap();
    let calls = [2usize, 1, 4, 3];
    let total: usize = calls.iter().sum();
    // The rollout's input: per trajectory, each call's speeds repeated over its steps.
    let mut u = vec![0.0; batch * total * 4];
    for b in 0..batch {
        let mut k = 0;
        for (c, &n) in calls.iter().enumerate() {
            for _ in 0..n {
                u[(b * total + k) * 4..(b * total + k + 1) * 4].copy_from_slice(&speeds(c, b));
                k += 1;
            }
        }
    }
    let q0 = q0s(batch);
    let held = HeldBatch::new(&u, batch, total, 4).unwrap();
    let (expected, outcomes) = match vehicles {
        None => sim.rollout_batch(&q0, &held, total, None).unwrap(),
        Some(v) => sim
            .rollout_batch_vehicles(v, &q0, &held, total, None)
            .unwrap(),
    };
    assert!(outcomes.iter().all(|o| o.is_ok()));
    let mut stepper = sim.stepper(&q0, vehicles).unwrap();
    if kernel == Kernel::Reference {
        assert_eq!(stepper.kernel(), Kernel::Reference);
    } else {
        assert_ne!(stepper.kernel(), Kernel::Reference, "{kernel:?} B={batch}");
    }
    let mut q = vec![0.0; batch * 12];
    stepper.read_q(&mut q).unwrap();
    for b in 0..batch {
        let first = &expected[b * (total + 1) * 12..(b * (total + 1) + 1) * 12];
        assert_eq!(
            q[b * 12..b * 12 + 12],
            *first,
            "q before the first step is q0 itself"
        );
    }
    let mut k = 0;
    for (c, &n) in calls.iter().enumerate() {
        let row: Vec<f64> = (0..batch).flat_map(|b| speeds(c, b)).collect();
        // Read by `read_q` after the step, or in the same pass (`step_into`).
        if c % 2 == 0 {
            stepper.step(&row, n).unwrap();
            stepper.read_q(&mut q).unwrap();
        } else {
            q.fill(-1.0);
            stepper.step_into(&row, n, Some(&mut q)).unwrap();
        }
        k += n;
        for b in 0..batch {
            let want = &expected[(b * (total + 1) + k) * 12..(b * (total + 1) + k + 1) * 12];
            let got = &q[b * 12..b * 12 + 12];
            assert!(
                want.iter()
                    .zip(got)
                    .all(|(w, g)| w.to_bits() == g.to_bits()),
                "{model} {scheme} B={batch} b={b} step {k}: {got:?} vs {want:?}"
            );
        }
    }
    let mut time = vec![0.0; batch];
    stepper.read_time(&mut time).unwrap();
    assert!(time.iter().all(|&t| t == total as f64 * 0.01));
}

#[test]
fn stepper_is_bit_identical_to_the_reference_rollout() {
    for model in ModelKind::EVERY {
        for scheme in Scheme::ALL {
            for batch in [1, 5, 64] {
                check(model, scheme, batch, None);
            }
        }
    }
}

/// The fast kernels this CPU runs.
fn fast_kernels() -> Vec<Kernel> {
    [Kernel::Avx2, Kernel::Avx512]
        .into_iter()
        .filter(|k| k.is_supported())
        .collect()
}

#[test]
fn lane_stepper_is_bit_identical_to_the_fast_rollout() {
    for kernel in fast_kernels() {
        for model in ModelKind::EVERY {
            for scheme in Scheme::ALL {
                for batch in [1, 3, 8, 13] {
                    check_on(kernel, EulerSequence::Zyx, model, scheme, batch, None);
                }
            }
            check_on(kernel, EulerSequence::Zyx, model, Scheme::Ode3, 300, None);
            for sequence in [EulerSequence::Xyz, EulerSequence::Zxz] {
                check_on(kernel, sequence, model, Scheme::Ode4, 11, None);
            }
        }
    }
}

/// A batch the lane stepper steps in parallel (`PARALLEL_BATCH` of `rollout/stepping.rs`,
/// 4096 trajectories, and not a whole number of chunks).
const PARALLEL: usize = 4100;

#[test]
fn lane_stepper_in_parallel_is_bit_identical_too() {
    let vehicles: Vec<Vehicle> = (0..PARALLEL)
        .map(|b| Vehicle {
            mass: 1.1 + 1e-5 * b as f64,
            ..Vehicle::paper()
        })
        .collect();
    for kernel in fast_kernels() {
        for model in [ModelKind::NewtonEuler, ModelKind::NewtonEulerQuat] {
            for fleet in [None, Some(&vehicles[..])] {
                check_on(
                    kernel,
                    EulerSequence::Zyx,
                    model,
                    Scheme::Ode3,
                    PARALLEL,
                    fleet,
                );
            }
            check_effects(
                kernel,
                model,
                Scheme::Ode4,
                PARALLEL,
                true,
                true,
                true,
                false,
                true,
            );
        }
    }
}

#[test]
fn lane_stepper_with_one_vehicle_per_trajectory_is_bit_identical_too() {
    let vehicles: Vec<Vehicle> = (0..300)
        .map(|b| Vehicle {
            mass: 1.1 + 0.001 * b as f64,
            ..Vehicle::paper()
        })
        .collect();
    for kernel in fast_kernels() {
        for model in [
            ModelKind::NewtonEuler,
            ModelKind::RevisedEulerLagrange,
            ModelKind::NewtonEulerQuat,
        ] {
            check_on(
                kernel,
                EulerSequence::Zyx,
                model,
                Scheme::Ode3,
                300,
                Some(&vehicles),
            );
            let few = Some(&vehicles[..3]);
            check_on(kernel, EulerSequence::Zyx, model, Scheme::Ode4, 3, few);
        }
    }
}

#[test]
fn stepper_with_one_vehicle_per_trajectory_is_bit_identical_too() {
    let vehicles: Vec<Vehicle> = (0..70)
        .map(|b| Vehicle {
            mass: 1.1 + 0.003 * b as f64,
            ..Vehicle::paper()
        })
        .collect();
    for model in ModelKind::EVERY {
        check(model, Scheme::Ode3, 70, Some(&vehicles));
        check(model, Scheme::Ode4, 3, Some(&vehicles[..3]));
    }
}

#[test]
fn a_stopped_trajectory_keeps_its_status_until_reset() {
    for kernel in [Kernel::Reference].into_iter().chain(fast_kernels()) {
        stopped_on(kernel);
    }
}

fn stopped_on(kernel: Kernel) {
    let config = SimConfig {
        model: ModelKind::NewtonEuler,
        ..SimConfig::default()
    };
    let sim = Simulator::new(Vehicle::paper(), config)
        .unwrap()
        .with_kernel(kernel)
        .unwrap();
    // Trajectory 1 pitches up into the singularity; trajectory 0 hovers.
    let mut q0 = vec![State::zeros(); 2];
    q0[1][4] = 1.5;
    q0[1][10] = 3.0;
    let mut stepper = sim.stepper(&q0, None).unwrap();
    let hover = vec![sim.vehicle().hover_speed(); 8];
    for _ in 0..10 {
        stepper.step(&hover, 1).unwrap();
    }
    let status = stepper.status();
    assert_eq!(status[0], Status::Ok);
    let Status::Singular { step } = status[1] else {
        panic!("{status:?}")
    };
    assert!(step > 0 && step < 10, "{step}");
    let mut q = vec![0.0; 24];
    stepper.read_q(&mut q).unwrap();
    assert!(q[..12].iter().all(|v| v.is_finite()) && q[12..].iter().all(|v| v.is_nan()));
    let (mut codes, mut steps) = (vec![9u8; 2], vec![9i64; 2]);
    stepper.read_status(&mut codes, &mut steps).unwrap();
    assert_eq!((codes, steps), (vec![0, 1], vec![-1, step as i64]));
    // Reset the stopped one only.
    stepper
        .reset(&[false, true], &[State::zeros(), State::zeros()])
        .unwrap();
    assert_eq!(stepper.status(), vec![Status::Ok; 2]);
    let mut time = vec![0.0; 2];
    stepper.read_time(&mut time).unwrap();
    assert_eq!(time, vec![0.1, 0.0]);
    // A singular q0 starts stopped at step 0.
    let mut singular = State::zeros();
    singular[4] = std::f64::consts::FRAC_PI_2;
    stepper
        .reset(&[true, false], &[singular, State::zeros()])
        .unwrap();
    assert_eq!(stepper.status()[0], Status::Singular { step: 0 });
}

#[test]
fn bad_input_is_refused_naming_the_argument() {
    let sim = Simulator::new(Vehicle::paper(), SimConfig::default()).unwrap();
    let mut stepper = sim.stepper(&[State::zeros(); 2], None).unwrap();
    let e = stepper.step(&[476.0; 7], 1).unwrap_err().to_string();
    assert!(e.contains("u") && e.contains("(2, 4)"), "{e}");
    let mut u = vec![476.0; 8];
    u[5] = -1.0;
    let e = stepper.step(&u, 1).unwrap_err().to_string();
    assert!(e.contains("u[1, 1]"), "{e}");
    let mut bad = State::zeros();
    bad[3] = f64::NAN;
    let e = stepper
        .reset(&[false, true], &[State::zeros(), bad])
        .unwrap_err()
        .to_string();
    assert!(e.contains("q0[1, 3]"), "{e}");
    let e = stepper
        .reset(&[true], &[State::zeros()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("mask"), "{e}");
    let e = sim
        .stepper(&[State::zeros(); 2], Some(&[Vehicle::paper()]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("vehicles"), "{e}");
}

#[test]
fn set_vehicles_then_reset_equals_a_stepper_made_with_them() {
    for kernel in [Kernel::Reference].into_iter().chain(fast_kernels()) {
        set_vehicles_on(kernel);
    }
}

fn set_vehicles_on(kernel: Kernel) {
    let sim = Simulator::new(Vehicle::paper(), SimConfig::default())
        .unwrap()
        .with_kernel(kernel)
        .unwrap();
    let heavy = Vehicle {
        mass: 1.4,
        ..Vehicle::paper()
    };
    let q0 = q0s(3);
    let mut a = sim.stepper(&q0, None).unwrap();
    let row: Vec<f64> = (0..3).flat_map(|b| speeds(0, b)).collect();
    a.step(&row, 5).unwrap();
    let fleet = vec![Vehicle::paper(), heavy.clone(), Vehicle::paper()];
    a.set_vehicles(&[false, true, false], &fleet).unwrap();
    a.reset(&[false, true, false], &q0).unwrap();
    a.step(&row, 5).unwrap();
    let mut b = sim.stepper(&q0, Some(&fleet)).unwrap();
    b.step(&row, 5).unwrap();
    let (mut qa, mut qb) = (vec![0.0; 36], vec![0.0; 36]);
    a.read_q(&mut qa).unwrap();
    b.read_q(&mut qb).unwrap();
    assert_eq!(qa[12..24], qb[12..24]);
    let bad = vec![
        Vehicle {
            mass: -1.0,
            ..Vehicle::paper()
        };
        3
    ];
    let e = a
        .set_vehicles(&[true, false, false], &bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("vehicles[0].mass"), "{e}");
}

/// A vehicle with first-order motors (if `motor`) and every kind of drag (if `drag`), `b`
/// making each a little different.
fn effect_vehicle(b: usize, motor: bool, drag: bool) -> Vehicle {
    let s = b as f64;
    let mut v = Vehicle {
        mass: 1.1 + 0.002 * s,
        ..Vehicle::paper()
    };
    if motor {
        v.motor = Motor {
            time_constant: 0.03 + 0.001 * s,
            speed_min: 0.0,
            speed_max: 478.0,
        };
    }
    if drag {
        v.drag = Drag {
            linear: [0.25, 0.25, 0.3],
            parasitic: [0.01, 0.012, 0.02 + 0.001 * s],
            rotor: [1e-4, 2e-5],
        };
    }
    v
}

/// The stepper with motors, drag and a constant wind per trajectory equals the rollout with
/// the same held rows, `rotor_speeds0` (given, or the default first command) and winds bit
/// for bit, in `q` and in the motor speeds, after every call.
#[allow(clippy::too_many_arguments)]
fn check_effects(
    kernel: Kernel,
    model: ModelKind,
    scheme: Scheme,
    batch: usize,
    motor: bool,
    drag: bool,
    wind: bool,
    given_u0: bool,
    fleet: bool,
) {
    let config = SimConfig {
        model,
        scheme,
        dt: 0.01,
        ..SimConfig::default()
    };
    let shared = effect_vehicle(0, motor, drag);
    let sim = Simulator::new(shared.clone(), config)
        .unwrap()
        .with_kernel(kernel)
        .unwrap();
    let vehicles: Vec<Vehicle> = (0..batch).map(|b| effect_vehicle(b, motor, drag)).collect();
    let vehicles = fleet.then_some(&vehicles[..]);
    let calls = [2usize, 1, 4, 3];
    let total: usize = calls.iter().sum();
    let mut u = vec![0.0; batch * total * 4];
    for b in 0..batch {
        let mut k = 0;
        for (c, &n) in calls.iter().enumerate() {
            for _ in 0..n {
                u[(b * total + k) * 4..(b * total + k + 1) * 4].copy_from_slice(&speeds(c, b));
                k += 1;
            }
        }
    }
    let q0 = q0s(batch);
    let held = HeldBatch::new(&u, batch, total, 4).unwrap();
    let winds: Vec<[f64; 3]> = if wind {
        (0..batch)
            .map(|b| [1.5, -0.5 + 0.1 * b as f64, 0.2])
            .collect()
    } else {
        Vec::new()
    };
    let wind_of: Vec<Wind<'_>> = winds.iter().map(|w| Wind::Constant(*w)).collect();
    let u0: Vec<f64> = (0..batch * 4).map(|i| 460.0 + (i % 7) as f64).collect();
    let rotor_speeds0 = (motor && given_u0).then_some(&u0[..]);
    let extras = BatchExtras {
        rotor_speeds0,
        winds: &wind_of,
    };
    let mut expected = vec![0.0; batch * (total + 1) * 12];
    let mut expected_u = vec![0.0; if motor { batch * (total + 1) * 4 } else { 0 }];
    let outcomes = sim
        .rollout_batch_with_into(
            vehicles,
            &q0,
            &held,
            total,
            &extras,
            None,
            &mut expected,
            motor.then_some(&mut expected_u[..]),
        )
        .unwrap();
    assert!(outcomes.iter().all(|o| o.is_ok()), "{outcomes:?}");
    let mut stepper = sim
        .stepper_with(&q0, vehicles, rotor_speeds0, &winds)
        .unwrap();
    assert_eq!(stepper.has_motor(), motor);
    if kernel == Kernel::Reference {
        assert_eq!(stepper.kernel(), Kernel::Reference);
    } else {
        assert_ne!(stepper.kernel(), Kernel::Reference, "{kernel:?} {model}");
    }
    let (mut q, mut us) = (vec![0.0; batch * 12], vec![0.0; batch * 4]);
    let mut k = 0;
    let what = format!(
        "{kernel:?} {model} {scheme} B={batch} motor={motor} drag={drag} wind={wind} u0={given_u0} fleet={fleet}"
    );
    for (c, &n) in calls.iter().enumerate() {
        let row: Vec<f64> = (0..batch).flat_map(|b| speeds(c, b)).collect();
        stepper.step(&row, n).unwrap();
        k += n;
        stepper.read_q(&mut q).unwrap();
        if motor {
            stepper.read_rotor_speeds(&mut us).unwrap();
        }
        for b in 0..batch {
            let want = &expected[(b * (total + 1) + k) * 12..(b * (total + 1) + k + 1) * 12];
            let got = &q[b * 12..b * 12 + 12];
            assert!(
                want.iter()
                    .zip(got)
                    .all(|(w, g)| w.to_bits() == g.to_bits()),
                "{what} b={b} step {k}: {got:?} vs {want:?}"
            );
            if motor {
                let want = &expected_u[(b * (total + 1) + k) * 4..(b * (total + 1) + k + 1) * 4];
                let got = &us[b * 4..b * 4 + 4];
                assert!(
                    want.iter()
                        .zip(got)
                        .all(|(w, g)| w.to_bits() == g.to_bits()),
                    "{what} motor speeds b={b} step {k}: {got:?} vs {want:?}"
                );
            }
        }
    }
}

#[test]
fn stepper_with_motors_drag_and_wind_is_bit_identical_to_the_rollout() {
    for kernel in [Kernel::Reference].into_iter().chain(fast_kernels()) {
        for model in ModelKind::EVERY {
            for scheme in [Scheme::Ode1, Scheme::Ode4, Scheme::Ode5] {
                for batch in [1, 7, 64] {
                    check_effects(kernel, model, scheme, batch, true, true, true, true, false);
                }
            }
            check_effects(
                kernel,
                model,
                Scheme::Ode3,
                7,
                true,
                true,
                false,
                false,
                true,
            );
            check_effects(
                kernel,
                model,
                Scheme::Ode4,
                5,
                false,
                true,
                true,
                false,
                true,
            );
            check_effects(
                kernel,
                model,
                Scheme::Ode4,
                3,
                true,
                false,
                false,
                false,
                false,
            );
            check_effects(
                kernel,
                model,
                Scheme::Ode4,
                300,
                true,
                true,
                true,
                false,
                true,
            );
        }
    }
}

#[test]
fn bad_motor_input_is_refused_naming_the_argument() {
    let motor = effect_vehicle(0, true, false);
    let sim = Simulator::new(motor.clone(), SimConfig::default()).unwrap();
    let ideal = Simulator::new(Vehicle::paper(), SimConfig::default()).unwrap();
    let q0 = [State::zeros(); 2];
    let e = ideal
        .stepper_with(&q0, None, Some(&[400.0; 8]), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("rotor_speeds0") && e.contains("ideal"), "{e}");
    let e = sim
        .stepper_with(&q0, None, Some(&[400.0; 7]), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("rotor_speeds0") && e.contains("(2, 4)"), "{e}");
    let mut u0 = [400.0; 8];
    u0[6] = -1.0;
    let e = sim
        .stepper_with(&q0, None, Some(&u0), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("rotor_speeds0[1, 2]"), "{e}");
    let e = sim
        .stepper_with(&q0, None, None, &[[0.0, f64::NAN, 0.0]])
        .unwrap_err()
        .to_string();
    assert!(e.contains("wind[0, 1]"), "{e}");
    let e = sim
        .stepper_with(&q0, None, None, &[[0.0; 3]; 3])
        .unwrap_err()
        .to_string();
    assert!(e.contains("wind"), "{e}");
    let mixed = [motor.clone(), Vehicle::paper()];
    let e = sim.stepper(&q0, Some(&mixed)).unwrap_err().to_string();
    assert!(e.contains("vehicles[1].motor.time_constant"), "{e}");
    let mut s = sim.stepper(&q0, None).unwrap();
    let mut out = [0.0; 8];
    s.read_rotor_speeds(&mut out).unwrap();
    assert!(
        out.iter().all(|u| u.is_nan()),
        "unknown before the first call"
    );
    s.step(&[500.0; 8], 1).unwrap();
    s.read_rotor_speeds(&mut out).unwrap();
    assert!(out.iter().all(|&u| u > 477.0 && u <= 478.0), "{out:?}");
    let e = s
        .set_vehicles(&[true, false], &[Vehicle::paper(), Vehicle::paper()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("vehicles[0].motor.time_constant"), "{e}");
    let e = s
        .reset_with(&[true, true], &q0, Some(&[1.0; 3]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("rotor_speeds0"), "{e}");
    let i = ideal.stepper(&q0, None).unwrap();
    let e = i.read_rotor_speeds(&mut out).unwrap_err().to_string();
    assert!(e.contains("rotor_speeds"), "{e}");
}

#[test]
fn reset_with_rotor_speeds_restarts_the_motors_too() {
    for kernel in [Kernel::Reference].into_iter().chain(fast_kernels()) {
        let sim = Simulator::new(effect_vehicle(0, true, true), SimConfig::default())
            .unwrap()
            .with_kernel(kernel)
            .unwrap();
        let q0 = q0s(3);
        let u0 = [450.0; 12];
        let row: Vec<f64> = (0..3).flat_map(|b| speeds(0, b)).collect();
        let mut a = sim.stepper_with(&q0, None, Some(&u0), &[]).unwrap();
        a.step(&row, 7).unwrap();
        a.reset_with(&[false, true, false], &q0, Some(&u0)).unwrap();
        a.step(&row, 7).unwrap();
        let mut b = sim.stepper_with(&q0, None, Some(&u0), &[]).unwrap();
        b.step(&row, 7).unwrap();
        let (mut qa, mut qb) = (vec![0.0; 36], vec![0.0; 36]);
        a.read_q(&mut qa).unwrap();
        b.read_q(&mut qb).unwrap();
        assert_eq!(qa[12..24], qb[12..24], "{kernel:?}");
        assert_ne!(qa[..12], qb[..12], "{kernel:?}");
        let (mut ua, mut ub) = (vec![0.0; 12], vec![0.0; 12]);
        a.read_rotor_speeds(&mut ua).unwrap();
        b.read_rotor_speeds(&mut ub).unwrap();
        assert_eq!(ua[4..8], ub[4..8], "{kernel:?}");
    }
}
