//! r-E-L and N-E are the same dynamics (docs/design.md section 3), through the public API; and a
//! trajectory is the same bits alone, inside a batch and on any number of threads.
//!
//! Equivalence norm: the canonical derivative has four blocks of different units (`p_dot`,
//! `eta_dot`, `p_ddot`, `eta_ddot`); per state and per block,
//! `max|a - b| <= 1e-10 (max|a| + max|b|)`.

use crate::common;

use common::{random_skewed_vehicle, state_away_from_singularity};
use fastrotor_dynamics::nalgebra::Matrix3;
use fastrotor_dynamics::{
    Error, EulerSequence, GyroscopicSum, HeldBatch, ModelKind, ModelOptions, Scheme, Shared,
    SimConfig, Simulator, Sinusoid, State, Vehicle,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const RTOL: f64 = 1e-10;
const MARGIN: f64 = 0.1;

/// The worst over the four blocks of `max|a - b| / (max|a| + max|b|)`.
fn block_error(a: &State, b: &State) -> f64 {
    (0..4)
        .map(|k| {
            let (x, y) = (a.fixed_rows::<3>(3 * k), b.fixed_rows::<3>(3 * k));
            let den = x.amax() + y.amax();
            if den == 0.0 {
                0.0
            } else {
                (x - y).amax() / den
            }
        })
        .fold(0.0, f64::max)
}

fn simulator(vehicle: &Vehicle, model: ModelKind, options: ModelOptions) -> Simulator {
    let config = SimConfig {
        model,
        options,
        ..SimConfig::default()
    };
    Simulator::new(vehicle.clone(), config).unwrap()
}

#[test]
fn rel_equals_ne_at_random_states_for_all_sequences() {
    const VEHICLES: usize = 10;
    const STATES: usize = 50; // x 4 option sets x 10 vehicles = 2,000 states per sequence
    let mut overall: f64 = 0.0;
    for (s, seq) in EulerSequence::ALL.into_iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + s as u64);
        let mut worst: f64 = 0.0;
        let mut checked = 0;
        for _ in 0..VEHICLES {
            let veh = random_skewed_vehicle(&mut rng);
            let n = veh.n_rotors();
            for (gyroscopic, rotor_acceleration) in
                [(true, false), (false, false), (true, true), (false, true)]
            {
                let options = ModelOptions {
                    sequence: seq,
                    gyroscopic,
                    rotor_acceleration,
                };
                let ne = simulator(&veh, ModelKind::NewtonEuler, options);
                let rel = simulator(&veh, ModelKind::RevisedEulerLagrange, options);
                let el = simulator(&veh, ModelKind::EulerLagrange, options);
                for _ in 0..STATES {
                    let q = state_away_from_singularity(&mut rng, seq, MARGIN);
                    let u: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..900.0)).collect();
                    let ud: Vec<f64> = (0..n).map(|_| rng.random_range(-2000.0..2000.0)).collect();
                    let a = ne.derivative(&q, &u, Some(&ud)).unwrap();
                    let b = rel.derivative(&q, &u, Some(&ud)).unwrap();
                    assert!(a.iter().chain(b.iter()).all(|x| x.is_finite()));
                    worst = worst.max(block_error(&a, &b));
                    checked += 1;
                    // The literature model is different dynamics at a generic state.
                    let c = el.derivative(&q, &u, Some(&ud)).unwrap();
                    assert!(
                        block_error(&c, &b) > 1e-6,
                        "{seq}: E-L equals r-E-L at {q:?}"
                    );
                }
            }
        }
        assert!(checked >= 2000);
        assert!(
            worst <= RTOL,
            "{seq}: worst N-E vs r-E-L block error {worst:e}"
        );
        overall = overall.max(worst);
    }
    println!("worst N-E vs r-E-L block-relative difference: {overall:e}");
}

/// N-E = r-E-L also under the unsigned gyroscopic sum (docs/design.md section 7): random skewed
/// vehicles, every sequence, gyroscopic and rotor-acceleration torques on.
#[test]
fn rel_equals_ne_under_the_unsigned_gyroscopic_sum() {
    let mut worst: f64 = 0.0;
    let mut counted = 0;
    for (s, seq) in EulerSequence::ALL.into_iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(2000 + s as u64);
        for _ in 0..5 {
            let veh = Vehicle {
                gyroscopic_sum: GyroscopicSum::Unsigned,
                ..random_skewed_vehicle(&mut rng)
            };
            let n = veh.n_rotors();
            let options = ModelOptions {
                sequence: seq,
                gyroscopic: true,
                rotor_acceleration: true,
            };
            let ne = simulator(&veh, ModelKind::NewtonEuler, options);
            let rel = simulator(&veh, ModelKind::RevisedEulerLagrange, options);
            let signed = Vehicle {
                gyroscopic_sum: GyroscopicSum::Signed,
                ..veh.clone()
            };
            let rel_signed = simulator(&signed, ModelKind::RevisedEulerLagrange, options);
            // A vehicle whose spins are all +1 has the two sums equal.
            let differs = veh.rotors.iter().any(|r| r.spin < 0.0);
            counted += usize::from(differs);
            for _ in 0..40 {
                let q = state_away_from_singularity(&mut rng, seq, MARGIN);
                let u: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..900.0)).collect();
                let ud: Vec<f64> = (0..n).map(|_| rng.random_range(-2000.0..2000.0)).collect();
                let a = ne.derivative(&q, &u, Some(&ud)).unwrap();
                let b = rel.derivative(&q, &u, Some(&ud)).unwrap();
                worst = worst.max(block_error(&a, &b));
                let c = rel_signed.derivative(&q, &u, Some(&ud)).unwrap();
                if differs {
                    assert!(
                        block_error(&b, &c) > 1e-12,
                        "{seq}: the unsigned sum changes nothing"
                    );
                } else {
                    assert_eq!(b, c);
                }
            }
        }
    }
    assert!(
        counted >= 40,
        "only {counted} vehicles with counter-rotating rotors"
    );
    assert!(
        worst <= RTOL,
        "unsigned: worst N-E vs r-E-L block error {worst:e}"
    );
}

#[test]
fn gyroscopic_and_rotor_acceleration_options_are_live() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let veh = random_skewed_vehicle(&mut rng);
    let n = veh.n_rotors();
    let q = state_away_from_singularity(&mut rng, EulerSequence::Zyx, MARGIN);
    let u: Vec<f64> = (0..n).map(|_| rng.random_range(100.0..900.0)).collect();
    let ud: Vec<f64> = (0..n).map(|_| rng.random_range(-2000.0..2000.0)).collect();
    for model in ModelKind::ALL {
        let d = |gyroscopic, rotor_acceleration| {
            let options = ModelOptions {
                sequence: EulerSequence::Zyx,
                gyroscopic,
                rotor_acceleration,
            };
            simulator(&veh, model, options)
                .derivative(&q, &u, Some(&ud))
                .unwrap()
        };
        assert!(block_error(&d(true, false), &d(false, false)) > 1e-9);
        assert!(block_error(&d(true, true), &d(true, false)) > 1e-9);
    }
}

fn tumbling_states(batch: usize, rng: &mut ChaCha8Rng) -> Vec<State> {
    (0..batch)
        .map(|_| {
            let mut q = State::zeros();
            for i in 0..3 {
                q[i] = rng.random_range(-1.0..1.0);
                q[3 + i] = rng.random_range(-0.5..0.5);
                q[6 + i] = rng.random_range(-1.0..1.0);
                q[9 + i] = rng.random_range(-1.0..1.0);
            }
            q
        })
        .collect()
}

fn full_inertia_paper() -> Vehicle {
    Vehicle {
        inertia: Matrix3::new(
            0.0131, 0.0012, -0.0008, 0.0012, 0.0150, 0.0010, -0.0008, 0.0010, 0.0234,
        ),
        ..Vehicle::paper()
    }
}

#[test]
fn batch_equals_single_and_threads_do_not_matter() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let (batch, steps, n) = (9usize, 120usize, 4usize);
    let q0 = tumbling_states(batch, &mut rng);
    let held: Vec<f64> = (0..batch * steps * n)
        .map(|_| 476.0 + rng.random_range(-30.0..30.0))
        .collect();
    let sinusoid = Sinusoid::new(
        vec![470.0, 480.0, 475.0, 478.0],
        vec![20.0, 15.0, 10.0, 5.0],
        vec![3.0, 2.0, 5.0, 1.5],
        vec![0.0, 1.0, 2.0, 3.0],
    )
    .unwrap();
    let per = (steps + 1) * 12;
    for model in ModelKind::ALL {
        for scheme in [Scheme::Ode1, Scheme::Ode3, Scheme::Ode5] {
            let config = SimConfig {
                model,
                scheme,
                dt: 0.01,
                ..SimConfig::default()
            };
            let sim = Simulator::new(full_inertia_paper(), config).unwrap();

            let inputs = HeldBatch::new(&held, batch, steps, n).unwrap();
            let (one, outcomes) = sim.rollout_batch(&q0, &inputs, steps, Some(1)).unwrap();
            assert!(outcomes.iter().all(|r| r.is_ok()));
            let (two, _) = sim.rollout_batch(&q0, &inputs, steps, Some(2)).unwrap();
            let (global, _) = sim.rollout_batch(&q0, &inputs, steps, None).unwrap();
            assert_eq!(one.len(), batch * per);
            assert!(one == two, "{model} {scheme:?}: 1 vs 2 threads differ");
            assert!(
                one == global,
                "{model} {scheme:?}: 1 thread vs the global pool differ"
            );
            for b in 0..batch {
                let alone = sim
                    .rollout(&q0[b], &inputs_of(&held, b, steps, n), steps)
                    .unwrap();
                assert!(
                    alone[..] == one[b * per..(b + 1) * per],
                    "{model} {scheme:?}: trajectory {b} differs alone and in the batch"
                );
            }

            let (one, _) = sim
                .rollout_batch(&q0, &Shared(sinusoid.clone()), steps, Some(1))
                .unwrap();
            let (two, _) = sim
                .rollout_batch(&q0, &Shared(sinusoid.clone()), steps, Some(2))
                .unwrap();
            assert!(one == two);
            for b in 0..batch {
                let alone = sim.rollout(&q0[b], &sinusoid, steps).unwrap();
                assert!(alone[..] == one[b * per..(b + 1) * per]);
            }
            // A sub-batch gives the same trajectories as the full batch.
            let (head, _) = sim
                .rollout_batch(&q0[..3], &Shared(sinusoid.clone()), steps, Some(2))
                .unwrap();
            assert!(head[..] == one[..3 * per]);
            // Drones differ: the batch is not one trajectory copied.
            assert!(one[..per] != one[per..2 * per]);
        }
    }
}

fn inputs_of(held: &[f64], b: usize, steps: usize, n: usize) -> fastrotor_dynamics::HeldSpeeds<'_> {
    fastrotor_dynamics::HeldSpeeds::new(&held[b * steps * n..(b + 1) * steps * n], n).unwrap()
}

#[test]
fn a_failing_trajectory_is_reported_and_the_others_are_untouched() {
    // zyx, pitch rate 5 rad/s about a principal axis, no torque and no gravity: theta = 5 t
    // crosses pi/2 at t = 0.314 s; step 32 is the first sample past it.
    let veh = Vehicle {
        gravity: 0.0,
        ..Vehicle::paper()
    };
    let config = SimConfig {
        scheme: Scheme::Ode4,
        ..SimConfig::default()
    };
    let sim = Simulator::new(veh, config).unwrap();
    let mut q0 = vec![State::zeros(); 3];
    q0[1][10] = 5.0;
    let steps = 50;
    let zeros = vec![0.0; 3 * steps * 4];
    let inputs = HeldBatch::new(&zeros, 3, steps, 4).unwrap();
    for threads in [Some(1), Some(2)] {
        let (out, outcomes) = sim.rollout_batch(&q0, &inputs, steps, threads).unwrap();
        assert!(outcomes[0].is_ok() && outcomes[2].is_ok());
        match &outcomes[1] {
            Err(Error::Singularity {
                trajectory, step, ..
            }) => assert_eq!((*trajectory, *step), (1, 32)),
            other => panic!("expected a singularity, got {other:?}"),
        }
        let per = (steps + 1) * 12;
        let t1 = &out[per..2 * per];
        assert!(t1[..32 * 12].iter().all(|x| x.is_finite()));
        assert!(t1[32 * 12..].iter().all(|x| x.is_nan()));
        assert!(out[..per]
            .iter()
            .chain(&out[2 * per..])
            .all(|x| x.is_finite()));
    }
}

/// Random drag coefficients (all effects on) of the magnitudes of RotorPy's vehicles.
fn random_drag(rng: &mut ChaCha8Rng) -> fastrotor_dynamics::Drag {
    fastrotor_dynamics::Drag {
        linear: [0; 3].map(|_| rng.random_range(0.0..0.5)),
        parasitic: [0; 3].map(|_| rng.random_range(0.0..0.05)),
        rotor: [rng.random_range(1e-5..1e-3), rng.random_range(1e-5..1e-3)],
    }
}

#[test]
fn rel_equals_ne_with_motors_drag_and_wind_for_all_sequences() {
    // DESIGN.md section 7: every effect enters both models where thrust and M do, so N-E and
    // r-E-L stay the same dynamics, motor state and its rate included.
    let mut worst: f64 = 0.0;
    for (s, seq) in EulerSequence::ALL.into_iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(7000 + s as u64);
        for _ in 0..8 {
            let veh = Vehicle {
                motor: fastrotor_dynamics::Motor {
                    time_constant: rng.random_range(0.01..0.08),
                    speed_min: 50.0,
                    speed_max: 900.0,
                },
                drag: random_drag(&mut rng),
                ..random_skewed_vehicle(&mut rng)
            };
            let n = veh.n_rotors();
            let options = ModelOptions {
                sequence: seq,
                gyroscopic: true,
                rotor_acceleration: true,
            };
            let ne = simulator(&veh, ModelKind::NewtonEuler, options);
            let rel = simulator(&veh, ModelKind::RevisedEulerLagrange, options);
            let el = simulator(&veh, ModelKind::EulerLagrange, options);
            for _ in 0..25 {
                let q = state_away_from_singularity(&mut rng, seq, MARGIN);
                let cmd: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1000.0)).collect();
                let speeds: Vec<f64> = (0..n).map(|_| rng.random_range(100.0..800.0)).collect();
                let wind = [0; 3].map(|_| rng.random_range(-8.0..8.0));
                let (a, ua) = ne
                    .derivative_with(&q, &cmd, Some(&speeds), None, wind)
                    .unwrap();
                let (b, ub) = rel
                    .derivative_with(&q, &cmd, Some(&speeds), None, wind)
                    .unwrap();
                let (c, _) = el
                    .derivative_with(&q, &cmd, Some(&speeds), None, wind)
                    .unwrap();
                assert_eq!(ua, ub);
                let e = block_error(&a, &b);
                assert!(e <= RTOL, "{seq}: N-E vs r-E-L {e:e} at {q:?}");
                // The literature model is not equivalent (sanity: the test can fail).
                assert!(block_error(&a, &c) > 1e-6, "{seq}: E-L agrees with N-E");
                worst = worst.max(e);
            }
        }
    }
    eprintln!("worst N-E vs r-E-L with every effect on: {worst:e}");
}
