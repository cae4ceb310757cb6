//! Probe of issue 13's rows without Python (for callgrind, which has no AVX-512: it runs the AVX2
//! kernel): `cargo run --release --example pertraj_probe -- MODE B N THREADS REPS`, MODE one of
//! `shared-final` (the compute-bound row), `shared-stored`, `pert-final`, `pert-stored`,
//! `pert-cost` (per-trajectory held inputs `(B, N, 4)`, ode4 N-E, diagonal cost), and the `pert-` modes
//! with `-tm` appended on the same inputs time-major (`HeldBatch::time_major`); prints the best
//! wall rate, the best CPU-ns per trajectory step and a checksum of the output (equal bits:
//! equal results). E.g. `valgrind --tool=callgrind target/release/examples/pertraj_probe
//! pert-final 256 200 1 1` for instruction counts.
use std::time::Instant;

use fastrotor_dynamics::rollout::{QuadraticCost, Weights};
use fastrotor_dynamics::{
    HeldBatch, HeldSpeeds, Record, Scheme, Shared, SimConfig, Simulator, State, Vehicle,
};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let mode = a[1].as_str();
    let batch: usize = a[2].parse().unwrap();
    let steps: usize = a[3].parse().unwrap();
    let threads: usize = a[4].parse().unwrap();
    let reps: usize = a[5].parse().unwrap();
    let veh = Vehicle::paper();
    let hover = veh.hover_speed();
    let mut seed = 7u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let q0: Vec<State> = (0..batch)
        .map(|_| State::from_fn(|i, _| (rnd() - 0.5) * if i < 3 { 2.0 } else { 0.02 }))
        .collect();
    let each: Vec<f64> = (0..batch * steps * 4)
        .map(|_| hover + rnd() * 4.0 - 2.0)
        .collect();
    let shared: Vec<f64> = each[..steps * 4].to_vec();
    let record = if mode.trim_end_matches("-tm").ends_with("stored") {
        Record::All
    } else {
        Record::Final
    };
    let sim = Simulator::new(
        veh,
        SimConfig {
            scheme: Scheme::Ode4,
            dt: 0.01,
            record,
            ..SimConfig::default()
        },
    )
    .unwrap();
    let per = if record == Record::All { steps + 1 } else { 1 };
    let mut out = vec![0.0; batch * per * 12];
    let qd: Vec<f64> = (0..12).map(|i| 1.0 + i as f64 / 11.0).collect();
    let cost = QuadraticCost::new(
        Weights::diagonal("Q", &qd).unwrap(),
        Weights::diagonal("Q", &qd).unwrap(),
        Weights::diagonal("R", &[1e-3; 4]).unwrap(),
        vec![0.0; 12],
        vec![hover; 4],
    )
    .unwrap();
    // `-tm` modes: the same speeds time-major, `(steps, batch, 4)` in memory (made only for
    // them: a second copy of the inputs, and instructions callgrind would count).
    let time_major: Vec<f64> = if mode.ends_with("-tm") {
        (0..steps * batch * 4)
            .map(|j| {
                let (t, b, i) = (j / (batch * 4), (j / 4) % batch, j % 4);
                each[(b * steps + t) * 4 + i]
            })
            .collect()
    } else {
        Vec::new()
    };
    let pert = if mode.ends_with("-tm") {
        HeldBatch::time_major(&time_major, batch, steps, 4).unwrap()
    } else {
        HeldBatch::deferred(&each, batch, steps, 4).unwrap()
    };
    let mode = mode.trim_end_matches("-tm");
    let sh = Shared(HeldSpeeds::new(&shared, 4).unwrap());
    let cpu = || {
        let mut t = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
        t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
    };
    let mut best = f64::INFINITY;
    let mut best_cpu = f64::INFINITY;
    let mut costs = Vec::new();
    for _ in 0..reps {
        let t = Instant::now();
        let c0 = cpu();
        match mode {
            "pert-cost" => {
                (costs, _, _) = sim
                    .rollout_batch_cost(&q0, &pert, steps, &cost, Some(threads), None)
                    .unwrap();
            }
            "shared-final" | "shared-stored" => {
                sim.rollout_batch_into(&q0, &sh, steps, Some(threads), &mut out)
                    .unwrap();
            }
            _ => {
                sim.rollout_batch_into(&q0, &pert, steps, Some(threads), &mut out)
                    .unwrap();
            }
        }
        best = best.min(t.elapsed().as_secs_f64());
        best_cpu = best_cpu.min(cpu() - c0);
    }
    // (Outside the timing: summing a stored output costs a pass over it.)
    let check: f64 = if mode == "pert-cost" { &costs } else { &out }.iter().sum();
    println!(
        "{mode} B={batch} N={steps} threads={threads}: {:.3e} steps/s, {:.1} CPU-ns/step (best of {reps}) check {check:.17e}",
        (batch * steps) as f64 / best,
        best_cpu * 1e9 / (batch * steps) as f64
    );
}
