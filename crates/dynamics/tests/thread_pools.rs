//! `threads = Some(n)`: pools are kept for the next rollouts (no new threads per call), at most a
//! few of them, and the result does not depend on the pool.

use fastrotor_dynamics::{Shared, SimConfig, Simulator, Sinusoid, State, Vehicle};

#[cfg(target_os = "linux")]
fn live_threads() -> usize {
    std::fs::read_dir("/proc/self/task").unwrap().count()
}

#[test]
fn pools_are_reused_and_bounded() {
    let sim = Simulator::new(Vehicle::paper(), SimConfig::default()).unwrap();
    let q0: Vec<State> = (0..40).map(|b| State::repeat(0.001 * b as f64)).collect();
    let input = Shared(Sinusoid::paper());
    let (reference, _) = sim.rollout_batch(&q0, &input, 20, Some(1)).unwrap();
    #[cfg(target_os = "linux")]
    let before = live_threads();
    for round in 0..3 {
        for n in 1..=9 {
            let (q, outcomes) = sim.rollout_batch(&q0, &input, 20, Some(n)).unwrap();
            assert!(outcomes.iter().all(|o| o.is_ok()));
            assert!(q == reference, "threads = {n}, round {round}");
        }
    }
    #[cfg(target_os = "linux")]
    {
        // Four pools kept, of at most 9 threads each (plus the global pool and this thread);
        // the threads of dropped pools exit on their own time.
        let bound = before + 4 * 9 + 2;
        let mut after = live_threads();
        for _ in 0..200 {
            if after <= bound {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
            after = live_threads();
        }
        assert!(after <= bound, "{before} threads before, {after} after");
        // The same count again starts no thread (once the threads of dropped pools are gone:
        // the count is stable for 50 ms).
        sim.rollout_batch(&q0, &input, 20, Some(9)).unwrap();
        let mut again = live_threads();
        for _ in 0..200 {
            std::thread::sleep(std::time::Duration::from_millis(50));
            let now = live_threads();
            if now == again {
                break;
            }
            again = now;
        }
        sim.rollout_batch(&q0, &input, 20, Some(9)).unwrap();
        assert_eq!(live_threads(), again);
    }
}
