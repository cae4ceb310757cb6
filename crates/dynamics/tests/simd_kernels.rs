//! The fast (SIMD) kernels against the scalar reference of `models/*.rs`, and their own
//! determinism guarantees.
//!
//! Tolerance (fast vs reference): the kernels run the reference formulas with fused
//! multiply-adds and a vectorized `sin_cos` (< 2 ulp), so they differ from the reference by
//! rounding only. Stated bound, checked below:
//!
//! - derivative, per component: `|fast - ref| <= 1e-13 * (1 + |ref|_inf)` (about 450 ulp of the
//!   largest component; observed a few ulp), for every model, every sequence, random SPD
//!   inertias and rotor layouts, gyroscopic and rotor-acceleration torques on (checked by the
//!   unit tests of `src/rollout/lane_models.rs`, which use the crate's private lane types);
//! - rollouts of 40 steps, per sample: `|fast - ref| <= 1e-11 * (1 + |ref|_inf)`, every model,
//!   scheme and sequence (rounding differences grow with the steps; observed around 1e-14).
//!
//! Between fast kernels (AVX-512, AVX2, any lane, batch, thread count) results are bit-identical.

use crate::common;

use std::f64::consts::FRAC_PI_2;

use common::{assert_close, near_centre_state, random_vehicle_with};

use fastrotor_dynamics::rollout::Kernel;
use fastrotor_dynamics::{
    layout, BatchExtras, Drag, EulerSequence, Extras, HeldBatch, InputBatch, ModelKind,
    ModelOptions, Motor, Record, RotorInput, Scheme, Shared, SimConfig, Simulator, Sinusoid, State,
    Vehicle, Wind,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn fast_kernels() -> Vec<Kernel> {
    [Kernel::Avx2, Kernel::Avx512]
        .into_iter()
        .filter(|k| k.is_supported())
        .collect()
}

fn config(model: ModelKind, scheme: Scheme, seq: EulerSequence, record: Record) -> SimConfig {
    SimConfig {
        model,
        scheme,
        dt: 0.01,
        options: ModelOptions {
            sequence: seq,
            ..ModelOptions::default()
        },
        record,
        ..SimConfig::default()
    }
}

/// Rollouts: fast vs reference for every model, scheme and sequence, with a shared sinusoid and
/// with per-trajectory held inputs.
#[test]
fn rollouts_agree_with_the_reference() {
    let kernels = fast_kernels();
    if kernels.is_empty() {
        eprintln!("no fast kernel on this CPU: nothing to compare");
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let steps = 40;
    let batch = 6;
    let mut worst = 0.0f64;
    for seq in EulerSequence::ALL {
        let q0: Vec<State> = (0..batch)
            .map(|_| {
                let mut q = near_centre_state(&mut rng, seq);
                // Moderate rates so the short rollout stays away from the singularity.
                for i in 6..12 {
                    q[i] *= 0.25;
                }
                q
            })
            .collect();
        let veh = Vehicle::paper();
        let held: Vec<f64> = (0..batch * steps * 4)
            .map(|_| rng.random_range(440.0..520.0))
            .collect();
        let held = HeldBatch::new(&held, batch, steps, 4).unwrap();
        for model in ModelKind::ALL {
            for scheme in Scheme::ALL {
                let sim =
                    Simulator::new(veh.clone(), config(model, scheme, seq, Record::All)).unwrap();
                let reference = sim.clone().with_kernel(Kernel::Reference).unwrap();
                let (r1, o1) = reference
                    .rollout_batch(&q0, &Shared(Sinusoid::paper()), steps, Some(1))
                    .unwrap();
                let (r2, o2) = reference.rollout_batch(&q0, &held, steps, Some(1)).unwrap();
                assert!(
                    o1.iter().chain(&o2).all(|o| o.is_ok()),
                    "{model} {scheme} {seq}"
                );
                for &k in &kernels {
                    let fast = sim.clone().with_kernel(k).unwrap();
                    let (f1, p1) = fast
                        .rollout_batch(&q0, &Shared(Sinusoid::paper()), steps, Some(1))
                        .unwrap();
                    let (f2, p2) = fast.rollout_batch(&q0, &held, steps, Some(1)).unwrap();
                    assert!(p1.iter().chain(&p2).all(|o| o.is_ok()));
                    let per = (steps + 1) * 12;
                    for b in 0..batch {
                        let s = b * per..(b + 1) * per;
                        let what = format!("{model} {scheme} {seq} {k:?} trajectory {b}");
                        for (f, r) in [(&f1, &r1), (&f2, &r2)] {
                            for (fs, rs) in f[s.clone()].chunks(12).zip(r[s.clone()].chunks(12)) {
                                worst = worst.max(assert_close(fs, rs, 1e-11, &what));
                            }
                        }
                    }
                }
            }
        }
    }
    eprintln!("worst relative rollout difference {worst:e}");
}

/// The fast kernels agree with each other bit for bit, whatever the thread count, and a
/// trajectory alone equals the same trajectory inside a batch.
#[test]
fn fast_kernels_are_deterministic() {
    let kernels = fast_kernels();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let batch = 37;
    let steps = 60;
    let q0: Vec<State> = (0..batch)
        .map(|_| {
            let mut q = near_centre_state(&mut rng, EulerSequence::Zyx) * 0.3;
            q[4] *= 0.5;
            q
        })
        .collect();
    for model in ModelKind::ALL {
        let sim = Simulator::new(
            Vehicle::paper(),
            config(model, Scheme::Ode4, EulerSequence::Zyx, Record::All),
        )
        .unwrap();
        let mut previous: Option<Vec<f64>> = None;
        for &k in &kernels {
            let fast = sim.clone().with_kernel(k).unwrap();
            let input = Shared(Sinusoid::paper());
            let (one, _) = fast.rollout_batch(&q0, &input, steps, Some(1)).unwrap();
            let (two, _) = fast.rollout_batch(&q0, &input, steps, Some(2)).unwrap();
            assert!(one == two, "{model} {k:?}: 1 vs 2 threads");
            let per = (steps + 1) * 12;
            for b in [0, 5, 36] {
                let alone = fast.rollout(&q0[b], &Sinusoid::paper(), steps).unwrap();
                assert!(
                    alone[..] == one[b * per..(b + 1) * per],
                    "{model} {k:?}: alone vs batch"
                );
            }
            if let Some(p) = &previous {
                assert!(*p == one, "{model}: kernels differ");
            }
            previous = Some(one);
        }
    }
}

/// Per-trajectory held rows (read straight into lanes, the samples written row by row) give each
/// trajectory exactly what it gets alone (its rows asked one by one), stored, final and as a
/// cost, on every fast kernel and 1 and 2 threads: B = 37 (a partial last chunk), N = 41 (odd),
/// every row distinct, so a row read from the wrong trajectory, lane or step, or a sample
/// written to the wrong place, fails.
#[test]
fn per_trajectory_held_rows_equal_each_trajectory_alone() {
    use fastrotor_dynamics::rollout::{QuadraticCost, Weights};
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let (batch, steps) = (37, 41);
    let veh = Vehicle::paper();
    let q0: Vec<State> = (0..batch)
        .map(|_| near_centre_state(&mut rng, EulerSequence::Zyx) * 0.3)
        .collect();
    let data: Vec<f64> = (0..batch * steps * 4)
        .map(|_| veh.hover_speed() * rng.random_range(0.9..1.1))
        .collect();
    let held = HeldBatch::new(&data, batch, steps, 4).unwrap();
    let d: Vec<f64> = (0..12).map(|i| 1.0 + i as f64 / 7.0).collect();
    let cost = QuadraticCost::new(
        Weights::diagonal("Q", &d).unwrap(),
        Weights::diagonal("Q_final", &d).unwrap(),
        Weights::diagonal("R", &[1e-3, 2e-3, 3e-3, 4e-3]).unwrap(),
        vec![0.1; 12],
        vec![veh.hover_speed(); 4],
    )
    .unwrap();
    for model in ModelKind::ALL {
        for record in [Record::All, Record::Final] {
            let sim = Simulator::new(
                veh.clone(),
                config(model, Scheme::Ode4, EulerSequence::Zyx, record),
            )
            .unwrap();
            for &k in &fast_kernels() {
                let fast = sim.clone().with_kernel(k).unwrap();
                let per = if record == Record::All {
                    (steps + 1) * 12
                } else {
                    12
                };
                let alone: Vec<Vec<f64>> = (0..batch)
                    .map(|b| fast.rollout(&q0[b], &held.get(b), steps).unwrap())
                    .collect();
                let alone_cost: Vec<f64> = (0..batch)
                    .map(|b| {
                        let one =
                            HeldBatch::new(&data[b * steps * 4..(b + 1) * steps * 4], 1, steps, 4)
                                .unwrap();
                        fast.rollout_batch_cost(&q0[b..b + 1], &one, steps, &cost, Some(1), None)
                            .unwrap()
                            .0[0]
                    })
                    .collect();
                for threads in [1, 2] {
                    let what = format!("{model} {record:?} {k:?} {threads} threads");
                    let (q, o) = fast
                        .rollout_batch(&q0, &held, steps, Some(threads))
                        .unwrap();
                    assert!(o.iter().all(|o| o.is_ok()), "{what}");
                    for b in 0..batch {
                        assert!(
                            q[b * per..(b + 1) * per] == alone[b][..],
                            "{what}: trajectory {b}"
                        );
                    }
                    let (c, _, _) = fast
                        .rollout_batch_cost(&q0, &held, steps, &cost, Some(threads), None)
                        .unwrap();
                    for b in 0..batch {
                        assert_eq!(c[b].to_bits(), alone_cost[b].to_bits(), "{what}: cost {b}");
                    }
                }
            }
        }
    }
}

/// A stored output of 16 MiB or more is written by streaming stores through per-lane stages
/// (`rollout/stream.rs`): the same bits as the same trajectories in batches small enough for
/// ordinary stores, for every model (N-E on quaternions too), fast kernel and 1 and 2 threads,
/// with the output starting at different doubles of a cache line, and with trajectories that
/// stop part way (NaN from there on; not on quaternions).
#[test]
fn streamed_samples_equal_ordinary_ones() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    // 523 * 351 samples of 12 doubles: 17.6 MB, streamed; parts of 64: 2.2 MB, not.
    let (batch, steps, part) = (523, 350, 64);
    let veh = Vehicle::paper();
    let mut q0: Vec<State> = (0..batch)
        .map(|_| near_centre_state(&mut rng, EulerSequence::Zyx) * 0.3)
        .collect();
    for b in (5..batch).step_by(97) {
        // Pitching up fast: theta reaches pi/2 part way.
        q0[b][4] = 1.2;
        q0[b][10] = 2.0;
    }
    let data: Vec<f64> = (0..batch * steps * 4)
        .map(|_| veh.hover_speed() * rng.random_range(0.95..1.05))
        .collect();
    let held = HeldBatch::new(&data, batch, steps, 4).unwrap();
    let per = (steps + 1) * 12;
    let mut buf = vec![0.0; batch * per + 8];
    for model in ModelKind::EVERY {
        let sim = Simulator::new(
            veh.clone(),
            config(model, Scheme::Ode4, EulerSequence::Zyx, Record::All),
        )
        .unwrap();
        for &k in &fast_kernels() {
            let fast = sim.clone().with_kernel(k).unwrap();
            let mut want = Vec::with_capacity(batch * per);
            let mut want_ok = Vec::new();
            for first in (0..batch).step_by(part) {
                let end = (first + part).min(batch);
                let rows = &data[first * steps * 4..end * steps * 4];
                let sub = HeldBatch::new(rows, end - first, steps, 4).unwrap();
                let (q, o) = fast
                    .rollout_batch(&q0[first..end], &sub, steps, Some(1))
                    .unwrap();
                want.extend(q);
                want_ok.extend(o.iter().map(|o| o.is_ok()));
            }
            let stopped = want_ok.iter().filter(|ok| !**ok).count();
            // Quaternions have no Euler-angle singularity: nothing stops.
            let stopping = model != ModelKind::NewtonEulerQuat;
            assert!(
                stopped < batch / 2 && (stopped > 0) == stopping,
                "{model}: {stopped} stopped"
            );
            // (Every start within a line: `rollout::stream`'s unit test.)
            for (lead, threads) in [(0, 2), (5, 1)] {
                let what = format!("{model} {k:?}, output at double {lead}, {threads} threads");
                let out = &mut buf[lead..lead + batch * per];
                out.fill(-1.0);
                let o = fast
                    .rollout_batch_into(&q0, &held, steps, Some(threads), out)
                    .unwrap();
                let got_ok: Vec<bool> = o.iter().map(|o| o.is_ok()).collect();
                assert_eq!(got_ok, want_ok, "{what}: outcomes");
                for b in 0..batch {
                    let (a, w) = (&out[b * per..(b + 1) * per], &want[b * per..(b + 1) * per]);
                    let same = a.iter().zip(w).all(|(x, y)| x.to_bits() == y.to_bits());
                    assert!(same, "{what}: trajectory {b}");
                }
            }
        }
    }
}

/// Per-trajectory vehicles equal separate shared-vehicle rollouts, bit for bit, on every kernel.
#[test]
fn per_trajectory_vehicles_equal_separate_runs() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let batch = 11;
    let steps = 50;
    let vehicles: Vec<Vehicle> = (0..batch)
        .map(|_| random_vehicle_with(&mut rng, 4))
        .collect();
    let q0: Vec<State> = (0..batch)
        .map(|_| near_centre_state(&mut rng, EulerSequence::Zyx) * 0.2)
        .collect();
    // Around each vehicle's hover speed.
    let held: Vec<f64> = (0..batch * steps * 4)
        .map(|i| vehicles[i / (steps * 4)].hover_speed() * rng.random_range(0.97..1.03))
        .collect();
    let held = HeldBatch::new(&held, batch, steps, 4).unwrap();
    let mut kernels = fast_kernels();
    kernels.push(Kernel::Reference);
    for model in ModelKind::ALL {
        let cfg = config(model, Scheme::Ode3, EulerSequence::Zyx, Record::All);
        for &k in &kernels {
            let sim = Simulator::new(Vehicle::paper(), cfg)
                .unwrap()
                .with_kernel(k)
                .unwrap();
            let (q, outcomes) = sim
                .rollout_batch_vehicles(&vehicles, &q0, &held, steps, Some(2))
                .unwrap();
            assert!(outcomes.iter().filter(|o| o.is_ok()).count() >= batch / 2);
            let per = (steps + 1) * 12;
            for b in 0..batch {
                let alone = Simulator::new(vehicles[b].clone(), cfg)
                    .unwrap()
                    .with_kernel(k)
                    .unwrap();
                let (qb, ob) = alone
                    .rollout_batch(&q0[b..b + 1], &held_row(&held, b, steps), steps, Some(1))
                    .unwrap();
                let batch_b = &q[b * per..(b + 1) * per];
                if let Some(i) = (0..per).find(|&i| qb[i].to_bits() != batch_b[i].to_bits()) {
                    panic!("{model} {k:?} trajectory {b}: sample {} component {}: alone {} vs batch {} ({:?} vs {:?})", i / 12, i % 12, qb[i], batch_b[i], ob[0], outcomes[b]);
                }
                assert_eq!(ob[0].is_ok(), outcomes[b].is_ok());
            }
        }
    }
    // Rotor counts must match; bad vehicles are named by index.
    let sim = Simulator::new(Vehicle::paper(), SimConfig::default()).unwrap();
    let mut bad = vehicles.clone();
    bad[3].mass = -1.0;
    let err = sim
        .rollout_batch_vehicles(&bad, &q0, &held, steps, None)
        .unwrap_err();
    assert!(err.to_string().contains("vehicles[3].mass"), "{err}");
    bad[3] = Vehicle {
        rotors: bad[3].rotors[..3].to_vec(),
        ..vehicles[3].clone()
    };
    let err = sim
        .rollout_batch_vehicles(&bad, &q0, &held, steps, None)
        .unwrap_err();
    assert!(err.to_string().contains("vehicles[3].rotors"), "{err}");
}

fn held_row<'a>(
    held: &'a HeldBatch<'a>,
    b: usize,
    _steps: usize,
) -> Shared<fastrotor_dynamics::HeldSpeeds<'a>> {
    use fastrotor_dynamics::InputBatch;
    Shared(held.get(b))
}

/// `Record::Every(k)` and `Record::Final` equal slices of the full trajectory, bit for bit.
#[test]
fn record_every_and_final_are_slices_of_the_full_trajectory() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let batch = 9;
    let steps = 60;
    let q0: Vec<State> = (0..batch)
        .map(|_| near_centre_state(&mut rng, EulerSequence::Zyx) * 0.2)
        .collect();
    let mut kernels = fast_kernels();
    kernels.push(Kernel::Reference);
    for model in ModelKind::ALL {
        for &k in &kernels {
            let run = |record| {
                let sim = Simulator::new(
                    Vehicle::paper(),
                    config(model, Scheme::Ode4, EulerSequence::Zyx, record),
                )
                .unwrap()
                .with_kernel(k)
                .unwrap();
                sim.rollout_batch(&q0, &Shared(Sinusoid::paper()), steps, None)
                    .unwrap()
                    .0
            };
            let all = run(Record::All);
            let per = (steps + 1) * 12;
            for every in [1, 3, 20, 60] {
                let some = run(Record::Every(every));
                let n = steps / every + 1;
                for b in 0..batch {
                    for s in 0..n {
                        let full = &all[b * per + s * every * 12..][..12];
                        assert!(
                            some[(b * n + s) * 12..][..12] == *full,
                            "{model} {k:?} every {every}"
                        );
                    }
                }
            }
            let last = run(Record::Final);
            for b in 0..batch {
                assert!(last[b * 12..][..12] == all[b * per + steps * 12..][..12]);
            }
        }
    }
}

/// A trajectory that reaches the singularity stops with the reference's error (same trajectory
/// index, step and kind), its samples NaN from there on; the others run on.
#[test]
fn singular_trajectories_fail_as_in_the_reference() {
    let batch = 10;
    let steps = 200;
    let mut q0 = vec![State::zeros(); batch];
    // Pitching up fast: theta reaches pi/2 within the rollout.
    q0[3][10] = 3.0;
    q0[7][4] = 1.2;
    q0[7][10] = 2.0;
    for model in ModelKind::ALL {
        let sim = Simulator::new(
            Vehicle::paper(),
            config(model, Scheme::Ode4, EulerSequence::Zyx, Record::All),
        )
        .unwrap();
        let (rq, ro) = sim
            .clone()
            .with_kernel(Kernel::Reference)
            .unwrap()
            .rollout_batch(&q0, &Shared(Sinusoid::paper()), steps, None)
            .unwrap();
        for k in fast_kernels() {
            let (fq, fo) = sim
                .clone()
                .with_kernel(k)
                .unwrap()
                .rollout_batch(&q0, &Shared(Sinusoid::paper()), steps, None)
                .unwrap();
            for b in 0..batch {
                assert_eq!(ro[b].is_ok(), fo[b].is_ok(), "{model} {k:?} trajectory {b}");
                // The literature E-L trajectory 7 diverges (eta2 ~ 1e33 before it stops): how
                // it stops is decided by rounding. N-E and r-E-L reach the singularity smoothly.
                if model == ModelKind::EulerLagrange {
                    continue;
                }
                match (&ro[b], &fo[b]) {
                    (Ok(()), Ok(())) => {}
                    (Err(r), Err(f)) => {
                        use fastrotor_dynamics::Error::{NonFinite, Singularity};
                        match (r, f) {
                            (
                                Singularity {
                                    trajectory: t1,
                                    step: s1,
                                    ..
                                },
                                Singularity {
                                    trajectory: t2,
                                    step: s2,
                                    ..
                                },
                            )
                            | (
                                NonFinite {
                                    trajectory: t1,
                                    step: s1,
                                    ..
                                },
                                NonFinite {
                                    trajectory: t2,
                                    step: s2,
                                    ..
                                },
                            ) => assert_eq!((t1, s1), (t2, s2), "{model} {k:?}"),
                            _ => panic!("{model} {k:?}: {r} vs {f}"),
                        }
                    }
                    (r, f) => panic!("{model} {k:?} trajectory {b}: {r:?} vs {f:?}"),
                }
                let per = (steps + 1) * 12;
                let nan_r = rq[b * per..(b + 1) * per]
                    .iter()
                    .filter(|x| x.is_nan())
                    .count();
                let nan_f = fq[b * per..(b + 1) * per]
                    .iter()
                    .filter(|x| x.is_nan())
                    .count();
                assert_eq!(nan_r, nan_f, "{model} {k:?} trajectory {b}");
            }
            assert!(fo[3].is_err() && fo[7].is_err() && fo[0].is_ok());
        }
    }
}

/// One sinusoid per trajectory.
struct Sines(Vec<Sinusoid>);

impl fastrotor_dynamics::InputBatch for Sines {
    type Item<'a> = &'a Sinusoid;
    fn len(&self) -> Option<usize> {
        Some(self.0.len())
    }
    fn get(&self, b: usize) -> &Sinusoid {
        &self.0[b]
    }
}

/// A sinusoid that does not say it is one: the kernels ask it rotor by rotor (C library sine).
struct Opaque(Sinusoid);

impl RotorInput for Opaque {
    fn n_rotors(&self) -> usize {
        self.0.n_rotors()
    }
    fn speed(&self, i: usize, step: usize, t: f64) -> f64 {
        self.0.speed(i, step, t)
    }
    fn speed_rate(&self, i: usize, step: usize, t: f64) -> f64 {
        self.0.speed_rate(i, step, t)
    }
    fn steps(&self) -> Option<usize> {
        None
    }
}

fn random_sinusoid(rng: &mut ChaCha8Rng, n: usize, hover: f64) -> Sinusoid {
    let amplitude: Vec<f64> = (0..n).map(|_| rng.random_range(-10.0..10.0)).collect();
    Sinusoid::new(
        amplitude
            .iter()
            .map(|a| hover * rng.random_range(0.97..1.03) + a.abs())
            .collect(),
        amplitude,
        (0..n).map(|_| rng.random_range(-8.0..8.0)).collect(),
        (0..n).map(|_| rng.random_range(-4.0..4.0)).collect(),
    )
    .unwrap()
}

/// Sinusoids are evaluated in lanes: packed by rotor when shared, one trajectory per lane when
/// not. Both give the same bits (alone, in a batch, shared or per trajectory), and agree with
/// the reference (C library sine) within the rollout tolerance, rotor-acceleration torque
/// included; an input that is not known to be a sinusoid takes the rotor-by-rotor path.
#[test]
fn sinusoids_in_lanes() {
    let kernels = fast_kernels();
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let batch = 13;
    let steps = 40;
    let mut worst = 0.0f64;
    for seq in [EulerSequence::Zyx, EulerSequence::Xzx, EulerSequence::Yxz] {
        // 5 rotors: a partial lane group on both instruction sets; 8: two (AVX2) or one.
        for n in [5, 8] {
            let veh = random_vehicle_with(&mut rng, n);
            let hover = veh.hover_speed();
            let sines: Vec<Sinusoid> = (0..batch)
                .map(|_| random_sinusoid(&mut rng, n, hover))
                .collect();
            let q0: Vec<State> = (0..batch)
                .map(|_| {
                    // Well inside the regular region: near the singularity the rounding
                    // differences grow like 1 / det W.
                    let mut q = near_centre_state(&mut rng, seq);
                    q[4] = 0.4 * q[4] + 0.6 * if seq.is_proper() { FRAC_PI_2 } else { 0.0 };
                    for i in 6..12 {
                        q[i] *= 0.1;
                    }
                    q
                })
                .collect();
            for model in ModelKind::ALL {
                let mut cfg = config(model, Scheme::Ode4, seq, Record::All);
                cfg.options.rotor_acceleration = true;
                let sim = Simulator::new(veh.clone(), cfg).unwrap();
                let reference = sim.clone().with_kernel(Kernel::Reference).unwrap();
                let per = (steps + 1) * 12;
                for &k in &kernels {
                    let fast = sim.clone().with_kernel(k).unwrap();
                    let (each, outcomes) = fast
                        .rollout_batch(&q0, &Sines(sines.clone()), steps, Some(2))
                        .unwrap();
                    let ok: Vec<usize> = (0..batch).filter(|&b| outcomes[b].is_ok()).collect();
                    assert!(ok.len() > batch / 2, "{model} {seq} {k:?} {outcomes:?}");
                    for &b in ok.iter().step_by(3) {
                        let what = format!("{model} {seq} n={n} {k:?} trajectory {b}");
                        let row = &each[b * per..(b + 1) * per];
                        let alone = fast.rollout(&q0[b], &sines[b], steps).unwrap();
                        assert!(
                            alone[..] == row[..],
                            "{what}: alone vs per-trajectory batch"
                        );
                        let (shared, _) = fast
                            .rollout_batch(&q0, &Shared(&sines[b]), steps, Some(1))
                            .unwrap();
                        assert!(
                            shared[b * per..(b + 1) * per] == row[..],
                            "{what}: shared vs per-trajectory batch"
                        );
                        let r = reference.rollout(&q0[b], &sines[b], steps).unwrap();
                        let opaque = fast.rollout(&q0[b], &Opaque(sines[b].clone()), steps);
                        for (f, r) in row.chunks(12).zip(r.chunks(12)) {
                            worst = worst.max(assert_close(f, r, 1e-11, &what));
                        }
                        for (f, r) in opaque.unwrap().chunks(12).zip(r.chunks(12)) {
                            worst =
                                worst.max(assert_close(f, r, 1e-11, &format!("{what} (opaque)")));
                        }
                    }
                }
            }
        }
    }
    eprintln!("worst relative difference to the reference {worst:e}");
}

/// Held inputs are asked once per step and mixed once for every stage; with the
/// rotor-acceleration torque on (a held input's rate is zero) the fast kernels still agree with
/// the reference, alone (the lone-trajectory kernel) and in a batch, shared and per trajectory.
#[test]
fn held_inputs_with_rotor_acceleration_agree_with_the_reference() {
    let kernels = fast_kernels();
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let (batch, steps) = (10, 30);
    let veh = Vehicle::paper();
    let q0: Vec<State> = (0..batch)
        .map(|_| near_centre_state(&mut rng, EulerSequence::Zyx) * 0.2)
        .collect();
    let data: Vec<f64> = (0..batch * steps * 4)
        .map(|_| rng.random_range(440.0..520.0))
        .collect();
    let each = HeldBatch::new(&data, batch, steps, 4).unwrap();
    let per = (steps + 1) * 12;
    for model in ModelKind::ALL {
        for scheme in [Scheme::Ode2, Scheme::Ode4, Scheme::Ode5] {
            let mut cfg = config(model, scheme, EulerSequence::Zyx, Record::All);
            cfg.options.rotor_acceleration = true;
            let sim = Simulator::new(veh.clone(), cfg).unwrap();
            let reference = sim.clone().with_kernel(Kernel::Reference).unwrap();
            let (r, _) = reference.rollout_batch(&q0, &each, steps, None).unwrap();
            for &k in &kernels {
                let fast = sim.clone().with_kernel(k).unwrap();
                let (f, outcomes) = fast.rollout_batch(&q0, &each, steps, None).unwrap();
                assert!(outcomes.iter().all(|o| o.is_ok()));
                for (b, x0) in q0.iter().enumerate() {
                    let what = format!("{model} {scheme} {k:?} trajectory {b}");
                    let s = b * per..(b + 1) * per;
                    for (x, y) in f[s.clone()].chunks(12).zip(r[s.clone()].chunks(12)) {
                        assert_close(x, y, 1e-11, &what);
                    }
                    let alone = fast
                        .rollout(x0, &held_row(&each, b, steps).0, steps)
                        .unwrap();
                    assert!(alone[..] == f[s], "{what}: alone vs batch");
                }
            }
        }
    }
}

/// A vehicle with every effect of DESIGN.md section 7 on: a first-order motor (20-60 ms, speeds
/// bounded around its hover speed) and rotor, parasitic and linear drag, coefficients drawn.
fn effect_vehicle(rng: &mut ChaCha8Rng, n: usize) -> Vehicle {
    // A balanced vehicle (the paper's, or its rotors on a hexa or octo X), parameters varied:
    // random layouts tumble at once under hover commands.
    let arm = rng.random_range(0.15..0.3);
    let rotors = match n {
        4 => layout::quad_plus(arm, &[1.0, -1.0, 1.0, -1.0]).unwrap(),
        6 => layout::hexa_x(arm, &[1.0, -1.0, 1.0, -1.0, 1.0, -1.0]).unwrap(),
        _ => layout::by_name("octo_x", arm, None).unwrap(),
    };
    let paper = Vehicle::paper();
    let v = Vehicle {
        mass: paper.mass * rng.random_range(0.8..1.2),
        inertia: paper.inertia * rng.random_range(0.8..1.2),
        rotors,
        k_thrust: paper.k_thrust * rng.random_range(0.8..1.2),
        rotor_inertia: paper.rotor_inertia * rng.random_range(0.5..1.5),
        ..paper
    };
    let hover = v.hover_speed();
    let m = v.mass;
    Vehicle {
        motor: Motor {
            time_constant: rng.random_range(0.02..0.06),
            speed_min: hover * 0.5,
            speed_max: hover * 1.4,
        },
        drag: Drag {
            linear: std::array::from_fn(|_| m * rng.random_range(0.05..0.3)),
            parasitic: std::array::from_fn(|_| m * rng.random_range(0.005..0.03)),
            rotor: std::array::from_fn(|_| m / hover * rng.random_range(0.01..0.1)),
        },
        ..v
    }
}

/// The per-trajectory winds of every kind: constant, held `(N, 3)`, sinusoid, calm.
fn winds<'a>(rng: &mut ChaCha8Rng, batch: usize, rows: &'a [Vec<f64>]) -> Vec<Wind<'a>> {
    (0..batch)
        .map(|b| match b % 4 {
            0 => Wind::Constant(std::array::from_fn(|_| rng.random_range(-3.0..3.0))),
            1 => Wind::Held(&rows[b]),
            2 => Wind::Sinusoid {
                offset: std::array::from_fn(|_| rng.random_range(-2.0..2.0)),
                amplitude: std::array::from_fn(|_| rng.random_range(0.0..1.5)),
                omega: std::array::from_fn(|_| rng.random_range(0.5..6.0)),
                phase: std::array::from_fn(|_| rng.random_range(-3.0..3.0)),
            },
            _ => Wind::Calm,
        })
        .collect()
}

/// Rollouts with every effect on (motors as states, rotor, parasitic and linear drag, wind
/// of each kind per trajectory, per-trajectory vehicles, the rotor-acceleration torque of the
/// motor state; and one shared vehicle with isotropic linear drag in calm air): the fast
/// kernels against the reference path, every model, every scheme, four
/// sequences (the paper's, whose axes are compile-time constants, and three read at run time),
/// quadrotors (the small motor state) and hexarotors; the motor speeds too.
#[test]
fn effects_rollouts_agree_with_the_reference() {
    let kernels = fast_kernels();
    if kernels.is_empty() {
        eprintln!("no fast kernel on this CPU: nothing to compare");
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let steps = 40;
    let batch = 7;
    let mut worst = 0.0f64;
    for (seq, n) in [
        (EulerSequence::Zyx, 4),
        (EulerSequence::Zyx, 6),
        (EulerSequence::Xyz, 4),
        (EulerSequence::Zxz, 4),
        (EulerSequence::Yzx, 8),
    ] {
        let mut vehicles: Vec<Vehicle> = (0..batch).map(|_| effect_vehicle(&mut rng, n)).collect();
        // The shared vehicle of the calm case below: isotropic linear drag, which N-E's kernels
        // take in the body frame.
        vehicles[0].drag.linear = [vehicles[0].drag.linear[0]; 3];
        let q0: Vec<State> = (0..batch)
            .map(|_| {
                let mut q = near_centre_state(&mut rng, seq) * 0.5;
                for i in 6..12 {
                    q[i] *= 0.25;
                }
                q
            })
            .collect();
        let held: Vec<f64> = (0..batch * steps * n)
            .map(|i| vehicles[i / (steps * n)].hover_speed() * rng.random_range(0.97..1.03))
            .collect();
        let held = HeldBatch::new(&held, batch, steps, n).unwrap();
        let rows: Vec<Vec<f64>> = (0..batch)
            .map(|_| {
                (0..steps * 3)
                    .map(|_| rng.random_range(-2.0..2.0))
                    .collect()
            })
            .collect();
        let winds = winds(&mut rng, batch, &rows);
        let u0: Vec<f64> = (0..batch * n)
            .map(|i| vehicles[i / n].hover_speed() * rng.random_range(0.97..1.03))
            .collect();
        for (extras, what) in [
            (
                BatchExtras {
                    rotor_speeds0: Some(&u0),
                    winds: &winds,
                },
                "given u0, winds of every kind",
            ),
            (
                BatchExtras {
                    rotor_speeds0: None,
                    winds: &winds[..1],
                },
                "default u0, one wind",
            ),
            (
                BatchExtras {
                    rotor_speeds0: None,
                    winds: &[],
                },
                "calm, one vehicle",
            ),
        ] {
            // The calm case flies vehicles[0] in every trajectory (the kernels' shared effect
            // lanes and calm air).
            let fleet = (!extras.winds.is_empty()).then_some(&vehicles[..]);
            for model in ModelKind::ALL {
                for scheme in Scheme::ALL {
                    let mut cfg = config(model, scheme, seq, Record::All);
                    cfg.options.rotor_acceleration = true;
                    let run = |k: Kernel| {
                        let sim = Simulator::new(vehicles[0].clone(), cfg)
                            .unwrap()
                            .with_kernel(k)
                            .unwrap();
                        let mut q = vec![0.0; batch * (steps + 1) * 12];
                        let mut u = vec![0.0; batch * (steps + 1) * n];
                        let o = sim
                            .rollout_batch_with_into(
                                fleet,
                                &q0,
                                &held,
                                steps,
                                &extras,
                                Some(1),
                                &mut q,
                                Some(&mut u),
                            )
                            .unwrap();
                        assert!(
                            o.iter().all(|o| o.is_ok()),
                            "{model} {scheme} {seq} {k:?}: {o:?}"
                        );
                        (q, u)
                    };
                    let (rq, ru) = run(Kernel::Reference);
                    for &k in &kernels {
                        let (fq, fu) = run(k);
                        let what = format!("{model} {scheme} {seq} n = {n} {k:?} {what}");
                        for (f, r) in fq.chunks(12).zip(rq.chunks(12)) {
                            worst = worst.max(assert_close(f, r, 1e-11, &what));
                        }
                        for (f, r) in fu.chunks(n).zip(ru.chunks(n)) {
                            worst = worst.max(assert_close(f, r, 1e-11, &what));
                        }
                    }
                }
            }
        }
    }
    eprintln!("worst relative effects rollout difference {worst:e}");
}

/// With effects too, the fast kernels agree with each other bit for bit whatever the thread
/// count and batch size, a trajectory alone (its own vehicle, wind and motor speeds) equals
/// the same trajectory in a batch, and `rollout_with` (one trajectory) is the same kernel.
#[test]
fn effects_kernels_are_deterministic() {
    let kernels = fast_kernels();
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let (batch, steps, n) = (37, 50, 4);
    let vehicles: Vec<Vehicle> = (0..batch).map(|_| effect_vehicle(&mut rng, n)).collect();
    let q0: Vec<State> = (0..batch)
        .map(|_| {
            let mut q = near_centre_state(&mut rng, EulerSequence::Zyx) * 0.3;
            q[4] *= 0.5;
            q
        })
        .collect();
    let rows: Vec<Vec<f64>> = (0..batch)
        .map(|_| {
            (0..steps * 3)
                .map(|_| rng.random_range(-2.0..2.0))
                .collect()
        })
        .collect();
    let winds = winds(&mut rng, batch, &rows);
    let held: Vec<f64> = (0..batch * steps * n)
        .map(|i| vehicles[i / (steps * n)].hover_speed() * rng.random_range(0.97..1.03))
        .collect();
    let held = HeldBatch::new(&held, batch, steps, n).unwrap();
    let extras = BatchExtras {
        rotor_speeds0: None,
        winds: &winds,
    };
    let per = (steps + 1) * 12;
    for model in ModelKind::ALL {
        let cfg = config(model, Scheme::Ode4, EulerSequence::Zyx, Record::All);
        let mut previous: Option<(Vec<f64>, Vec<f64>)> = None;
        for &k in &kernels {
            let sim = Simulator::new(vehicles[0].clone(), cfg)
                .unwrap()
                .with_kernel(k)
                .unwrap();
            let run = |threads: usize, range: std::ops::Range<usize>| {
                let b = range.len();
                let mut q = vec![0.0; b * per];
                let mut u = vec![0.0; b * (steps + 1) * n];
                let w = &winds[range.clone()];
                let rows: Vec<f64> = (range.start * steps * n..range.end * steps * n)
                    .map(|i| held.get(i / (steps * n)).speed(i % n, (i / n) % steps, 0.0))
                    .collect();
                let input = HeldBatch::new(&rows, b, steps, n).unwrap();
                let o = sim
                    .rollout_batch_with_into(
                        Some(&vehicles[range.clone()]),
                        &q0[range],
                        &input,
                        steps,
                        &BatchExtras {
                            rotor_speeds0: None,
                            winds: w,
                        },
                        Some(threads),
                        &mut q,
                        Some(&mut u),
                    )
                    .unwrap();
                assert!(o.iter().all(|o| o.is_ok()));
                (q, u)
            };
            let one = run(1, 0..batch);
            let two = run(2, 0..batch);
            assert!(one == two, "{model} {k:?}: 1 vs 2 threads");
            let part = run(2, 3..20);
            assert!(
                part.0[..] == one.0[3 * per..20 * per],
                "{model} {k:?}: a part of the batch"
            );
            for b in [0, 1, 2, 3, 36] {
                let alone = Simulator::new(vehicles[b].clone(), cfg)
                    .unwrap()
                    .with_kernel(k)
                    .unwrap();
                let (q, u) = alone
                    .rollout_with(
                        &q0[b],
                        &held.get(b),
                        steps,
                        &Extras {
                            rotor_speeds0: None,
                            wind: winds[b],
                        },
                    )
                    .unwrap();
                assert!(
                    q[..] == one.0[b * per..(b + 1) * per],
                    "{model} {k:?}: alone vs batch"
                );
                let un = (steps + 1) * n;
                assert!(u.unwrap()[..] == one.1[b * un..(b + 1) * un]);
            }
            if let Some(p) = &previous {
                assert!(*p == one, "{model}: kernels differ");
            }
            previous = Some(one);
        }
    }
    let _ = extras;
}

/// Effects rollouts fail as the reference does (a trajectory driven to the singularity), and a
/// batch mixing ideal and first-order motors is refused naming the vehicle.
#[test]
fn effects_rollouts_fail_and_refuse_as_the_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(37);
    let (batch, steps, n) = (9, 200, 4);
    let vehicles: Vec<Vehicle> = (0..batch).map(|_| effect_vehicle(&mut rng, n)).collect();
    // Fast pitch rates: some trajectories reach pitch = 90 deg within the rollout.
    let q0: Vec<State> = (0..batch)
        .map(|b| {
            let mut q = State::zeros();
            q[10] = 2.0 + b as f64;
            q
        })
        .collect();
    let input = Shared(Sinusoid::paper());
    for model in ModelKind::ALL {
        let cfg = config(model, Scheme::Ode3, EulerSequence::Zyx, Record::Every(5));
        let samples = steps / 5 + 1;
        let run = |k: Kernel| {
            let sim = Simulator::new(vehicles[0].clone(), cfg)
                .unwrap()
                .with_kernel(k)
                .unwrap();
            let mut q = vec![0.0; batch * samples * 12];
            let mut u = vec![0.0; batch * samples * n];
            let o = sim
                .rollout_batch_with_into(
                    Some(&vehicles),
                    &q0,
                    &input,
                    steps,
                    &BatchExtras::default(),
                    None,
                    &mut q,
                    Some(&mut u),
                )
                .unwrap();
            (q, u, o)
        };
        let (rq, ru, ro) = run(Kernel::Reference);
        assert!(
            ro.iter().any(|o| o.is_err()),
            "{model}: some trajectory must fail"
        );
        for k in fast_kernels() {
            let (fq, fu, fo) = run(k);
            for b in 0..batch {
                assert_eq!(
                    format!("{:?}", fo[b]).split('(').next(),
                    format!("{:?}", ro[b]).split('(').next(),
                    "{model} {k:?} trajectory {b}"
                );
                for s in 0..samples {
                    let (f, r) = (
                        &fq[(b * samples + s) * 12..][..12],
                        &rq[(b * samples + s) * 12..][..12],
                    );
                    assert_eq!(f[0].is_nan(), r[0].is_nan(), "{model} {k:?} {b} sample {s}");
                    let (fu, ru) = (
                        &fu[(b * samples + s) * n..][..n],
                        &ru[(b * samples + s) * n..][..n],
                    );
                    assert_eq!(fu[0].is_nan(), ru[0].is_nan());
                }
            }
        }
    }
    let sim = Simulator::new(vehicles[0].clone(), SimConfig::default()).unwrap();
    let mut mixed = vehicles.clone();
    mixed[4].motor = Motor::default();
    let mut q = vec![0.0; batch * (steps + 1) * 12];
    let err = sim
        .rollout_batch_with_into(
            Some(&mixed),
            &q0,
            &input,
            steps,
            &BatchExtras::default(),
            None,
            &mut q,
            None,
        )
        .unwrap_err();
    assert!(
        err.to_string().contains("vehicles[4].motor.time_constant"),
        "{err}"
    );
    let mut slow = vehicles.clone();
    slow[2].motor.time_constant = 0.001;
    let err = sim
        .rollout_batch_with_into(
            Some(&slow),
            &q0,
            &input,
            steps,
            &BatchExtras::default(),
            None,
            &mut q,
            None,
        )
        .unwrap_err();
    assert!(
        err.to_string().contains("vehicles[2].motor.time_constant"),
        "{err}"
    );
}

/// `ne-quat` on the fast kernels: against the reference path to rounding, without and with
/// every effect (per-trajectory vehicles and winds, motor speeds), every scheme, three
/// sequences, through pitch = 90 deg (its angles continued as the reference's), with
/// `Record::Every`; bit-identical between kernels and thread counts, alone or in a batch.
#[test]
fn ne_quat_on_the_fast_kernels_agrees_with_the_reference() {
    let kernels = fast_kernels();
    if kernels.is_empty() {
        eprintln!("no fast kernel on this CPU: nothing to compare");
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let (batch, steps, n) = (9, 60, 4);
    let mut worst = 0.0f64;
    for seq in [EulerSequence::Zyx, EulerSequence::Xzy, EulerSequence::Zxz] {
        let vehicles: Vec<Vehicle> = (0..batch).map(|_| effect_vehicle(&mut rng, n)).collect();
        // Some trajectories pitch through the singularity of their sequence.
        let q0: Vec<State> = (0..batch)
            .map(|b| {
                let mut q = near_centre_state(&mut rng, seq) * 0.3;
                if b % 3 == 0 {
                    q[4] = if seq.is_proper() { 0.3 } else { 1.3 };
                    q[10] = if seq.is_proper() { -3.0 } else { 3.0 };
                }
                q
            })
            .collect();
        let held: Vec<f64> = (0..batch * steps * n)
            .map(|i| vehicles[i / (steps * n)].hover_speed() * rng.random_range(0.97..1.03))
            .collect();
        let held = HeldBatch::new(&held, batch, steps, n).unwrap();
        let rows: Vec<Vec<f64>> = (0..batch)
            .map(|_| {
                (0..steps * 3)
                    .map(|_| rng.random_range(-2.0..2.0))
                    .collect()
            })
            .collect();
        let winds = winds(&mut rng, batch, &rows);
        for effects in [false, true] {
            let fleet: Vec<Vehicle> = if effects {
                vehicles.clone()
            } else {
                vehicles
                    .iter()
                    .map(|v| Vehicle {
                        motor: Motor::default(),
                        drag: Drag::default(),
                        ..v.clone()
                    })
                    .collect()
            };
            let extras = BatchExtras {
                rotor_speeds0: None,
                winds: if effects { &winds } else { &[] },
            };
            for scheme in Scheme::ALL {
                for record in [Record::All, Record::Every(4)] {
                    let mut cfg = config(ModelKind::NewtonEulerQuat, scheme, seq, record);
                    cfg.options.rotor_acceleration = true;
                    let samples = cfg.record.samples(steps).unwrap();
                    let run = |k: Kernel, threads: usize| {
                        let sim = Simulator::new(fleet[0].clone(), cfg)
                            .unwrap()
                            .with_kernel(k)
                            .unwrap();
                        let mut q = vec![0.0; batch * samples * 12];
                        let mut u = vec![0.0; if effects { batch * samples * n } else { 0 }];
                        let o = sim
                            .rollout_batch_with_into(
                                Some(&fleet),
                                &q0,
                                &held,
                                steps,
                                &extras,
                                Some(threads),
                                &mut q,
                                effects.then_some(&mut u[..]),
                            )
                            .unwrap();
                        assert!(o.iter().all(|o| o.is_ok()), "{seq} {scheme} {k:?}: {o:?}");
                        (q, u)
                    };
                    let (rq, ru) = run(Kernel::Reference, 1);
                    let mut previous: Option<(Vec<f64>, Vec<f64>)> = None;
                    for &k in &kernels {
                        let fast = run(k, 1);
                        assert!(fast == run(k, 2), "{seq} {scheme} {k:?}: 1 vs 2 threads");
                        let what =
                            format!("ne-quat {seq} {scheme} {record:?} {k:?} effects {effects}");
                        for (f, r) in fast.0.chunks(12).zip(rq.chunks(12)) {
                            worst = worst.max(assert_close(f, r, 1e-9, &what));
                        }
                        for (f, r) in fast.1.chunks(n).zip(ru.chunks(n)) {
                            worst = worst.max(assert_close(f, r, 1e-11, &what));
                        }
                        if let Some(p) = &previous {
                            assert!(*p == fast, "{what}: kernels differ");
                        }
                        previous = Some(fast);
                    }
                    // Trajectory 3 alone equals itself in the batch.
                    let alone = Simulator::new(fleet[3].clone(), cfg)
                        .unwrap()
                        .with_kernel(kernels[0])
                        .unwrap();
                    let (q, _) = alone
                        .rollout_with(
                            &q0[3],
                            &held.get(3),
                            steps,
                            &Extras {
                                rotor_speeds0: None,
                                wind: if effects { winds[3] } else { Wind::Calm },
                            },
                        )
                        .unwrap();
                    let per = samples * 12;
                    assert!(
                        q[..] == previous.unwrap().0[3 * per..4 * per],
                        "ne-quat {seq} {scheme}: alone vs batch"
                    );
                }
            }
        }
    }
    eprintln!("worst relative ne-quat difference {worst:e}");
}
