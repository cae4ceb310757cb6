//! Criterion benchmarks (`cargo bench`): the derivative of each model, one step of each scheme,
//! and batched rollouts of the paper vehicle for B in {1, 64, 1024, 8192}, with throughput in
//! steps per second (criterion's "elements/s"): the paper's models (`rollout_ode4`) and the same
//! rollouts with every effect of docs/design.md section 7 on (`rollout_ode4_effects`: first-order
//! motors, rotor, parasitic and linear drag, a sinusoidal wind). Each bench is kept short (small
//! samples, short measurement); `benches/peers.py` makes the comparison with other simulators.
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use fastrotor_dynamics::rollout::Kernel;
use fastrotor_dynamics::scheme::{ODE1, ODE2, ODE3, ODE4, ODE5};
use fastrotor_dynamics::{
    BatchExtras, Drag, EulerLagrange, Model, ModelKind, ModelOptions, Motor, NewtonEuler, Record,
    RevisedEulerLagrange, Scheme, Shared, SimConfig, Simulator, Sinusoid, State, Tableau, Vehicle,
    Wind,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_states(n: usize) -> Vec<State> {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    (0..n)
        .map(|_| State::from_fn(|i, _| rng.random_range(-0.3..0.3) * if i < 6 { 1.0 } else { 2.0 }))
        .collect()
}

/// The reference right-hand side of each model (scalar, `models/*.rs`).
fn derivative(c: &mut Criterion) {
    let veh = Vehicle::paper();
    let body = veh.body().unwrap();
    let drive = veh.mixer().unwrap().drive(|i| 470.0 + i as f64);
    let opts = ModelOptions::default();
    let xs = random_states(256);
    let mut group = c.benchmark_group("derivative");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(1))
        .warm_up_time(Duration::from_millis(300));
    group.throughput(Throughput::Elements(xs.len() as u64));
    fn bench<M: Model>(
        g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
        m: M,
        xs: &[State],
        d: &fastrotor_dynamics::Drive,
    ) {
        g.bench_function(M::KIND.name(), |b| {
            b.iter(|| {
                xs.iter().fold(0.0, |acc, x| {
                    acc + m.derivative(std::hint::black_box(x), d)[11]
                })
            })
        });
    }
    bench(&mut group, NewtonEuler::new(body, opts), &xs, &drive);
    bench(&mut group, EulerLagrange::new(body, opts), &xs, &drive);
    bench(
        &mut group,
        RevisedEulerLagrange::new(body, opts),
        &xs,
        &drive,
    );
    group.finish();
}

/// One reference step of each scheme (N-E, scalar).
fn step(c: &mut Criterion) {
    let veh = Vehicle::paper();
    let ne = NewtonEuler::new(veh.body().unwrap(), ModelOptions::default());
    let mixer = veh.mixer().unwrap();
    let x = ne.native_from_q(&random_states(1)[0]);
    let mut group = c.benchmark_group("step_ne");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(1))
        .warm_up_time(Duration::from_millis(300));
    group.throughput(Throughput::Elements(1));
    fn bench(
        g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
        t: &Tableau,
        ne: &NewtonEuler,
        mixer: &fastrotor_dynamics::Mixer,
        x: &State,
    ) {
        let u = Sinusoid::paper();
        g.bench_function(t.name, |b| {
            b.iter(|| {
                t.step(0.0, 0.01, std::hint::black_box(x), |ts, xs| {
                    ne.derivative(
                        xs,
                        &mixer.drive(|i| fastrotor_dynamics::RotorInput::speed(&u, i, 0, ts)),
                    )
                })
            })
        });
    }
    bench(&mut group, &ODE1, &ne, &mixer, &x);
    bench(&mut group, &ODE2, &ne, &mixer, &x);
    bench(&mut group, &ODE3, &ne, &mixer, &x);
    bench(&mut group, &ODE4, &ne, &mixer, &x);
    bench(&mut group, &ODE5, &ne, &mixer, &x);
    group.finish();
}

/// Batched `ode4` rollouts, trajectories stored, on the best kernel (and the reference path
/// for comparison).
fn rollout(c: &mut Criterion) {
    let steps = 200;
    let mut group = c.benchmark_group("rollout_ode4");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(300));
    for kernel in [Kernel::Auto, Kernel::Reference] {
        for model in ModelKind::ALL {
            for batch in [1usize, 64, 1024, 8192] {
                if kernel == Kernel::Reference && batch > 1024 {
                    continue;
                }
                let sim = Simulator::new(
                    Vehicle::paper(),
                    SimConfig {
                        model,
                        scheme: Scheme::Ode4,
                        dt: 0.01,
                        record: Record::All,
                        ..SimConfig::default()
                    },
                )
                .unwrap()
                .with_kernel(kernel)
                .unwrap();
                let q0 = random_states(batch);
                let input = Shared(Sinusoid::paper());
                group.throughput(Throughput::Elements((batch * steps) as u64));
                let id = format!("{}/{}", kernel.resolve().name(), model.name());
                group.bench_with_input(BenchmarkId::new(id, batch), &batch, |b, _| {
                    b.iter(|| sim.rollout_batch(&q0, &input, steps, None).unwrap())
                });
            }
        }
    }
    group.finish();
}

/// The rollouts of [`rollout`] on the best kernel with every effect on: the paper vehicle with a
/// first-order motor (30 ms), rotor, parasitic and linear drag, in a sinusoidal wind; the motor
/// speeds kept too. Their steps per second against `rollout_ode4`'s are the cost of the effects.
fn rollout_effects(c: &mut Criterion) {
    let steps = 200;
    let mut group = c.benchmark_group("rollout_ode4_effects");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(300));
    let vehicle = Vehicle {
        motor: Motor {
            time_constant: 0.03,
            speed_min: 0.0,
            speed_max: 900.0,
        },
        drag: Drag {
            linear: [0.25, 0.25, 0.25],
            parasitic: [0.01, 0.01, 0.02],
            rotor: [2e-4, 1e-4],
        },
        ..Vehicle::paper()
    };
    let wind = [Wind::Sinusoid {
        offset: [2.0, -1.0, 0.0],
        amplitude: [1.0, 0.5, 0.2],
        omega: [0.7, 1.3, 2.1],
        phase: [0.0, 0.5, 1.0],
    }];
    let extras = BatchExtras {
        rotor_speeds0: None,
        winds: &wind,
    };
    for model in ModelKind::ALL {
        for batch in [1usize, 64, 1024, 8192] {
            let sim = Simulator::new(
                vehicle.clone(),
                SimConfig {
                    model,
                    scheme: Scheme::Ode4,
                    dt: 0.01,
                    record: Record::All,
                    ..SimConfig::default()
                },
            )
            .unwrap();
            let q0 = random_states(batch);
            let input = Shared(Sinusoid::paper());
            let samples = sim.samples(steps).unwrap();
            group.throughput(Throughput::Elements((batch * steps) as u64));
            let id = format!("{}/{}", sim.kernel().name(), model.name());
            group.bench_with_input(BenchmarkId::new(id, batch), &batch, |b, _| {
                b.iter(|| {
                    let mut q = vec![0.0; batch * samples * 12];
                    let mut u = vec![0.0; batch * samples * 4];
                    sim.rollout_batch_with_into(
                        None,
                        &q0,
                        &input,
                        steps,
                        &extras,
                        None,
                        &mut q,
                        Some(&mut u),
                    )
                    .unwrap();
                    (q, u)
                })
            });
        }
    }
    group.finish();
}

/// The cost of a step, compute-bound (`Record::Final`, B = 1024, `ode4`, the best kernel): the
/// paper's models as today (`ideal`) and with every effect of [`rollout_effects`] on
/// (`effects`), side by side. The goal: effects at most 1.3x the ideal step.
fn step_cost(c: &mut Criterion) {
    let (steps, batch) = (200, 1024);
    let mut group = c.benchmark_group("step_cost_final_b1024");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(300));
    group.throughput(Throughput::Elements((batch * steps) as u64));
    let with_effects = Vehicle {
        motor: Motor {
            time_constant: 0.03,
            speed_min: 0.0,
            speed_max: 900.0,
        },
        drag: Drag {
            linear: [0.25, 0.25, 0.25],
            parasitic: [0.01, 0.01, 0.02],
            rotor: [2e-4, 1e-4],
        },
        ..Vehicle::paper()
    };
    let wind = [Wind::Sinusoid {
        offset: [2.0, -1.0, 0.0],
        amplitude: [1.0, 0.5, 0.2],
        omega: [0.7, 1.3, 2.1],
        phase: [0.0, 0.5, 1.0],
    }];
    let q0 = random_states(batch);
    let input = Shared(Sinusoid::paper());
    for model in ModelKind::EVERY {
        for (name, vehicle, winds) in [
            ("ideal", Vehicle::paper(), &[][..]),
            ("effects", with_effects.clone(), &wind[..]),
        ] {
            let sim = Simulator::new(
                vehicle,
                SimConfig {
                    model,
                    scheme: Scheme::Ode4,
                    dt: 0.01,
                    record: Record::Final,
                    ..SimConfig::default()
                },
            )
            .unwrap();
            let extras = BatchExtras {
                rotor_speeds0: None,
                winds,
            };
            let mut q = vec![0.0; batch * 12];
            let id = format!("{}/{}", sim.kernel().name(), model.name());
            group.bench_function(BenchmarkId::new(id, name), |b| {
                b.iter(|| {
                    sim.rollout_batch_with_into(
                        None, &q0, &input, steps, &extras, None, &mut q, None,
                    )
                    .unwrap()
                })
            });
        }
    }
    group.finish();
}

criterion_group!(
    benches,
    derivative,
    step,
    rollout,
    rollout_effects,
    step_cost
);
criterion_main!(benches);
