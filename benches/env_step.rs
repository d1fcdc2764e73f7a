//! Criterion bench of one env step of the reference scenario (10 agents, 4 squares, 10
//! physics steps) with observations for all agents and the reward.
//!
//!     cargo bench --bench env_step

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use swarm_bench::sim::env::Env;
use swarm_bench::sim::scenario::Scenario;

fn env_step(c: &mut Criterion) {
    let s = Scenario::from_toml(include_str!("../configs/reference.toml")).unwrap();
    let mut env = Env::new(&s, 1).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(2);
    c.bench_function("env_step_10_agents_4_squares_observe_reward", |b| {
        b.iter(|| {
            let actions: Vec<[f32; 2]> = (0..10)
                .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
                .collect();
            env.step(&actions).unwrap();
            env.observe().unwrap()
        })
    });
}

criterion_group!(benches, env_step);
criterion_main!(benches);
