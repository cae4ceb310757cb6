//! Probe of issue 13's rows without Python (for callgrind, which has no AVX-512: it runs the AVX2
//! kernel): `cargo run --release --example pertraj_probe -- MODES B N THREADS REPS [avx2]`,
//! MODES one or more (comma-separated) of `shared-final` (the compute-bound row), `shared-stored`,
//! `pert-final`, `pert-stored`, `pert-cost` (per-trajectory held inputs `(B, N, 4)`, ode4 N-E,
//! diagonal cost), and the `pert-` modes with `-tm` appended on the same inputs time-major
//! (`HeldBatch::time_major`). The modes run in turn, `REPS` rounds, on the same inputs; per mode
//! it prints the best wall rate, the best CPU-ns per trajectory step, the median over the rounds
//! of its rate over the first mode's in the same round (this machine's speed drifts: compare
//! within a round) and a checksum of the output (equal bits: equal results). E.g.
//! `valgrind --tool=callgrind target/release/examples/pertraj_probe pert-final 256 200 1 1` for
//! instruction counts. A sixth argument `avx2` runs the AVX2 kernel on a CPU with AVX-512 too
//! (the kernel callgrind counts, timed).
use std::time::Instant;

use fastrotor_dynamics::rollout::{QuadraticCost, Weights};
use fastrotor_dynamics::{
    HeldBatch, HeldSpeeds, Kernel, Record, Scheme, Shared, SimConfig, Simulator, State, Vehicle,
};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let modes: Vec<&str> = a[1].split(',').collect();
    let batch: usize = a[2].parse().unwrap();
    let steps: usize = a[3].parse().unwrap();
    let threads: usize = a[4].parse().unwrap();
    let reps: usize = a[5].parse().unwrap();
    let kernel = match a.get(6).map(String::as_str) {
        None => Kernel::Auto,
        Some("avx2") => Kernel::Avx2,
        Some(other) => panic!("kernel: expected avx2 or nothing, got {other:?}"),
    };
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
    let stored = |mode: &str| mode.trim_end_matches("-tm").ends_with("stored");
    let sim = |record| {
        Simulator::new(
            veh.clone(),
            SimConfig {
                scheme: Scheme::Ode4,
                dt: 0.01,
                record,
                ..SimConfig::default()
            },
        )
        .and_then(|s| s.with_kernel(kernel))
        .unwrap()
    };
    let (sim_all, sim_final) = (sim(Record::All), sim(Record::Final));
    let per = if modes.iter().any(|m| stored(m)) {
        steps + 1
    } else {
        1
    };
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
    let time_major: Vec<f64> = if modes.iter().any(|m| m.ends_with("-tm")) {
        (0..steps * batch * 4)
            .map(|j| {
                let (t, b, i) = (j / (batch * 4), (j / 4) % batch, j % 4);
                each[(b * steps + t) * 4 + i]
            })
            .collect()
    } else {
        Vec::new()
    };
    let by_step = (!time_major.is_empty())
        .then(|| HeldBatch::time_major(&time_major, batch, steps, 4).unwrap());
    let pert = HeldBatch::deferred(&each, batch, steps, 4).unwrap();
    let sh = Shared(HeldSpeeds::new(&shared, 4).unwrap());
    let cpu = || {
        let mut t = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
        t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
    };
    let m = modes.len();
    let (mut best, mut best_cpu) = (vec![f64::INFINITY; m], vec![f64::INFINITY; m]);
    let mut rounds: Vec<Vec<f64>> = vec![Vec::new(); m];
    let mut check = vec![0.0; m];
    for _ in 0..reps {
        for (j, mode) in modes.iter().enumerate() {
            let inputs = if mode.ends_with("-tm") {
                by_step.as_ref().unwrap()
            } else {
                &pert
            };
            let sim = if stored(mode) { &sim_all } else { &sim_final };
            let out = &mut out[..batch * if stored(mode) { per } else { 1 } * 12];
            let t = Instant::now();
            let c0 = cpu();
            let mut costs = Vec::new();
            match mode.trim_end_matches("-tm") {
                "pert-cost" => {
                    (costs, _, _) = sim
                        .rollout_batch_cost(&q0, inputs, steps, &cost, Some(threads), None)
                        .unwrap();
                }
                "shared-final" | "shared-stored" => {
                    sim.rollout_batch_into(&q0, &sh, steps, Some(threads), out)
                        .unwrap();
                }
                "pert-final" | "pert-stored" => {
                    sim.rollout_batch_into(&q0, inputs, steps, Some(threads), out)
                        .unwrap();
                }
                other => panic!("unknown mode {other}"),
            }
            let wall = t.elapsed().as_secs_f64();
            best[j] = best[j].min(wall);
            best_cpu[j] = best_cpu[j].min(cpu() - c0);
            rounds[j].push(wall);
            // (Outside the timing: summing a stored output costs a pass over it.)
            check[j] = if costs.is_empty() { &out[..] } else { &costs }
                .iter()
                .sum();
        }
    }
    for (j, mode) in modes.iter().enumerate() {
        let mut ratios: Vec<f64> = (0..reps).map(|r| rounds[0][r] / rounds[j][r]).collect();
        ratios.sort_by(f64::total_cmp);
        println!(
            "{mode} B={batch} N={steps} threads={threads}: {:.3e} steps/s, {:.1} CPU-ns/step (best of {reps}), rate / {}'s {:.3} (median of rounds) check {:.17e}",
            (batch * steps) as f64 / best[j],
            best_cpu[j] * 1e9 / (batch * steps) as f64,
            modes[0],
            ratios[reps / 2],
            check[j]
        );
    }
}
