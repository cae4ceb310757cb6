//! [`HeldBatch::deferred`]: speeds checked by the rollout as it reads them (the fast kernels) or
//! before it starts (the reference path) fail with the error [`HeldBatch::new`] gives, naming
//! the first bad speed, on every kernel, model, record, cost and effect, wherever the bad speed
//! sits: in a row the kernels read, or past the step at which its whole chunk stopped (rows the
//! kernels never read); and a batch without a bad speed gives the same bits as a checked one.
//! The same for the speeds time-major ([`HeldBatch::time_major`]).

use crate::common;

use common::random_vehicle_with;

use fastrotor_dynamics::rollout::{Kernel, QuadraticCost, Weights};
use fastrotor_dynamics::{
    BatchExtras, HeldBatch, ModelKind, Motor, Record, Result, Scheme, SimConfig, Simulator, State,
    Vehicle,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Every kernel this CPU runs.
fn kernels() -> Vec<Kernel> {
    [Kernel::Reference, Kernel::Avx2, Kernel::Avx512]
        .into_iter()
        .filter(|k| k.is_supported())
        .collect()
}

/// The ways a rollout reads its inputs: stored, final only, with a cost, with first-order motors.
#[derive(Clone, Copy, Debug)]
enum Path {
    Stored,
    Final,
    Cost,
    Motors,
}

/// `inputs` rolled out on `kernel` along `path`: every sample and the cost (as bits, NaN ones
/// equal), and the outcomes; or the error.
fn run(
    vehicle: &Vehicle,
    model: ModelKind,
    kernel: Kernel,
    path: Path,
    q0: &[State],
    inputs: &HeldBatch<'_>,
    steps: usize,
) -> Result<(Vec<u64>, Vec<bool>)> {
    let record = if matches!(path, Path::Final) {
        Record::Final
    } else {
        Record::All
    };
    let vehicle = match path {
        Path::Motors => Vehicle {
            motor: Motor {
                time_constant: 0.03,
                ..Motor::default()
            },
            ..vehicle.clone()
        },
        _ => vehicle.clone(),
    };
    let n = vehicle.n_rotors();
    let hover = vehicle.hover_speed();
    let config = SimConfig {
        model,
        scheme: Scheme::Ode4,
        dt: 0.01,
        record,
        ..SimConfig::default()
    };
    let sim = Simulator::new(vehicle, config)?.with_kernel(kernel)?;
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let oks = |o: &[Result<()>]| o.iter().map(|r| r.is_ok()).collect::<Vec<_>>();
    if let Path::Cost = path {
        let w: Vec<f64> = (0..12).map(|i| 1.0 + i as f64).collect();
        let cost = QuadraticCost::new(
            Weights::diagonal("Q", &w)?,
            Weights::diagonal("Q_final", &w)?,
            Weights::diagonal("R", &vec![1e-3; n])?,
            vec![0.0; 12],
            vec![hover; n],
        )?;
        let (c, last, o) = sim.rollout_batch_cost(q0, inputs, steps, &cost, None, None)?;
        return Ok(([bits(&c), bits(&last)].concat(), oks(&o)));
    }
    let mut out = vec![0.0; q0.len() * sim.samples(steps)? * 12];
    let extras = BatchExtras::default();
    let o = sim.rollout_batch_with_into(None, q0, inputs, steps, &extras, None, &mut out, None)?;
    Ok((bits(&out), oks(&o)))
}

/// `data` `(batch, steps, n)` time-major: `(steps, batch, n)` in memory.
fn time_major(data: &[f64], batch: usize, steps: usize, n: usize) -> Vec<f64> {
    let mut out = vec![0.0; data.len()];
    for b in 0..batch {
        for t in 0..steps {
            let (from, to) = ((b * steps + t) * n, (t * batch + b) * n);
            out[to..to + n].copy_from_slice(&data[from..from + n]);
        }
    }
    out
}

/// A batch of `batch` trajectories, some of whose pitch rates reach the singularity within a
/// few steps (`stopping` of them, the first ones: with a batch of eight or more the whole first
/// chunk stops, and its later rows are never read).
fn states(rng: &mut ChaCha8Rng, batch: usize, stopping: usize) -> Vec<State> {
    (0..batch)
        .map(|b| {
            let mut q = State::from_fn(|i, _| rng.random_range(-0.05..0.05) * f64::from(i >= 3));
            if b < stopping {
                q[4] = 1.3;
                q[10] = 25.0;
            }
            q
        })
        .collect()
}

#[test]
fn deferred_speeds_fail_as_checked_ones() {
    let bad_values = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0, -5e-324];
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mut cases = 0;
    for model in ModelKind::ALL {
        for n in [4, 6] {
            let vehicle = if n == 4 {
                Vehicle::paper()
            } else {
                random_vehicle_with(&mut rng, n)
            };
            let hover = vehicle.hover_speed();
            for case in 0..6 {
                let batch = [1, 3, 8, 20, 37, 9][case];
                let steps = rng.random_range(8..30);
                let stopping = [0, 1, 8, 8, 12, 9][case].min(batch);
                let q0 = states(&mut rng, batch, stopping);
                let mut data: Vec<f64> = (0..batch * steps * n)
                    .map(|_| hover * rng.random_range(0.9..1.1))
                    .collect();
                // Bad speeds: one near the end of a stopping trajectory (never read by the fast
                // kernels once its chunk stopped), and one anywhere (read, unless it too is in a
                // stopped chunk); each case has the first, the second or both.
                let late = |b: usize| (b * steps + steps - 1) * n + n - 1;
                let mut places = Vec::new();
                if case % 3 != 1 && stopping > 0 {
                    places.push(late(rng.random_range(0..stopping)));
                }
                if case % 3 != 0 || stopping == 0 {
                    places.push(rng.random_range(0..data.len()));
                }
                for &at in &places {
                    data[at] = bad_values[rng.random_range(0..bad_values.len())];
                }
                let want = HeldBatch::new(&data, batch, steps, n)
                    .unwrap_err()
                    .to_string();
                let tm = time_major(&data, batch, steps, n);
                let deferred = HeldBatch::deferred(&data, batch, steps, n).unwrap();
                let by_step = HeldBatch::time_major(&tm, batch, steps, n).unwrap();
                for kernel in kernels() {
                    for path in [Path::Stored, Path::Final, Path::Cost, Path::Motors] {
                        for inputs in [&deferred, &by_step] {
                            let got = run(&vehicle, model, kernel, path, &q0, inputs, steps);
                            let got = got.map(|_| ()).unwrap_err().to_string();
                            assert_eq!(got, want, "{model} {kernel:?} {path:?} n {n} case {case}");
                            cases += 1;
                        }
                    }
                }
                // Made good again, the deferred batch runs as the checked one, bit for bit.
                for &at in &places {
                    data[at] = hover;
                }
                let tm = time_major(&data, batch, steps, n);
                let checked = HeldBatch::new(&data, batch, steps, n).unwrap();
                let deferred = HeldBatch::deferred(&data, batch, steps, n).unwrap();
                let by_step = HeldBatch::time_major(&tm, batch, steps, n).unwrap();
                for kernel in kernels() {
                    for path in [Path::Stored, Path::Cost, Path::Motors] {
                        let a = run(&vehicle, model, kernel, path, &q0, &checked, steps);
                        for inputs in [&deferred, &by_step] {
                            let b = run(&vehicle, model, kernel, path, &q0, inputs, steps);
                            match (&a, b) {
                                (Ok(a), Ok(b)) => assert!(*a == b, "{model} {kernel:?} {path:?}"),
                                (a, b) => panic!("{model} {kernel:?} {path:?}: {a:?} / {b:?}"),
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(cases > 300, "{cases} cases");
}

/// A negative zero is a speed `>= 0`: accepted, deferred or not.
#[test]
fn negative_zero_is_a_good_speed() {
    let steps = 5;
    let mut data = vec![400.0; 9 * steps * 4];
    data[37] = -0.0;
    assert!(HeldBatch::new(&data, 9, steps, 4).is_ok());
    let inputs = HeldBatch::deferred(&data, 9, steps, 4).unwrap();
    for kernel in kernels() {
        let q0 = vec![State::zeros(); 9];
        let (_, ok) = run(
            &Vehicle::paper(),
            ModelKind::NewtonEuler,
            kernel,
            Path::Final,
            &q0,
            &inputs,
            steps,
        )
        .unwrap();
        assert!(ok.iter().all(|&ok| ok), "{kernel:?}");
    }
}
