//! Criterion benchmarks: batched rollouts of the paper vehicle.
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use fastrotor_dynamics::{
    ModelKind, Scheme, Shared, SimConfig, Simulator, Sinusoid, State, Vehicle,
};

fn rollout(c: &mut Criterion) {
    let steps = 1000;
    let mut group = c.benchmark_group("rollout_ode4");
    group.sample_size(10);
    for model in ModelKind::ALL {
        for batch in [1usize, 64, 1024] {
            let sim = Simulator::new(
                Vehicle::paper(),
                SimConfig {
                    model,
                    scheme: Scheme::Ode4,
                    dt: 0.01,
                    ..SimConfig::default()
                },
            )
            .unwrap();
            let q0 = vec![State::zeros(); batch];
            let input = Shared(Sinusoid::paper());
            group.throughput(Throughput::Elements((batch * steps) as u64));
            group.bench_with_input(BenchmarkId::new(model.name(), batch), &batch, |b, _| {
                b.iter(|| sim.rollout_batch(&q0, &input, steps, None).unwrap())
            });
        }
    }
    group.finish();
}

criterion_group!(benches, rollout);
criterion_main!(benches);
