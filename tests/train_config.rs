//! A run config's checks: one test per bad value, each its own `TrainConfigError` variant with
//! a message naming the key, and the keys a resumed run may change.

use dme_suite::fixtures::{tmp, TinyRun};
use std::sync::LazyLock;
use swarm_bench::rl::gae::TimeLimit;
use swarm_bench::train::{
    RunDir, RunOptions, TrainConfig, TrainConfigError, TrainError, TrainParams, Trainer,
};

/// The small swarm run of the fixtures.
static SMALL_SWARM: LazyLock<String> = LazyLock::new(|| TinyRun::small_swarm().toml());

/// One test per bad value of a run config: its own `TrainConfigError` variant, with a message
/// that names the key.
macro_rules! refused {
    ($($test:ident: $text:expr, $overrides:expr => $variant:pat, $message:literal;)*) => {$(
        #[test]
        fn $test() {
            let overrides: Vec<String> = $overrides.iter().map(|o: &&str| o.to_string()).collect();
            let params = TrainParams::from_toml($text, &overrides).unwrap();
            match params.check() {
                Err(TrainError::Params(e)) => {
                    assert!(matches!(e, $variant), "{e:?}");
                    assert_eq!(e.to_string(), $message);
                }
                other => panic!("{other:?}"),
            }
        }
    )*};
}

refused! {
    iterations_zero: &SMALL_SWARM, ["iterations=0"] => TrainConfigError::Iterations, "iterations = \
        0: must be >= 1";
    envs_zero: &SMALL_SWARM, ["envs=0"] => TrainConfigError::Envs, "envs = 0: must be >= 1";
    steps_per_env_zero: &SMALL_SWARM, ["steps_per_env=0"] => TrainConfigError::StepsPerEnv,
        "steps_per_env = 0: must be >= 1";
    record_agents_zero: &SMALL_SWARM, ["record_agents=0"] => TrainConfigError::RecordAgents,
        "record_agents = 0: must be >= 1";
    checkpoint_every_zero: &SMALL_SWARM, ["checkpoint_every=0"] =>
        TrainConfigError::CheckpointEvery, "checkpoint_every = 0: must be >= 1";
    max_failures_zero: &SMALL_SWARM, ["max_failures=0"] => TrainConfigError::MaxFailures,
        "max_failures = 0: must be >= 1";
    init_log_std_infinite: &SMALL_SWARM, ["network.init_log_std=inf"] =>
        TrainConfigError::InitLogStd(_), "network.init_log_std = inf: must be within ±80 (a std of \
            e^80 already overflows f32 actions once sampled)";
    init_log_std_beyond_f32: &SMALL_SWARM, ["network.init_log_std=1e39"] =>
        TrainConfigError::InitLogStd(_), "network.init_log_std = 1e39: must be within ±80 (a std \
            of e^80 already overflows f32 actions once sampled)";
    mlp_activation_beyond_f32: &SMALL_SWARM, ["network.architecture=mlp",
        "network.mlp_activation=elu(1e308)"] => TrainConfigError::BeyondF32 { .. },
            "network.mlp_activation = \"elu(1e308)\": 1e308 is beyond the range of f32, the \
                networks' float type";
    beta_init_beyond_f32: &SMALL_SWARM, ["network.beta_init=constant(1e39)"] =>
        TrainConfigError::BeyondF32 { .. }, "network.beta_init = \"constant(1e39)\": 1e39 is \
            beyond the range of f32, the networks' float type";
    swarm_without_scenario: "[env]\nkind = \"swarm\"\n", [""; 0] =>
        TrainConfigError::SwarmWithoutScenario,
            "env.kind = \"swarm\" needs an [env.scenario] table";
    pendulum_with_scenario: &SMALL_SWARM, ["env.kind=pendulum"] =>
        TrainConfigError::PendulumWithScenario, "env.kind = \"pendulum\" takes no [env.scenario]";
    beta_snapshot_zero: &SMALL_SWARM, ["beta_snapshots=[0]"] => TrainConfigError::BetaSnapshot {
        iteration: 0, .. }, "beta_snapshots: iteration 0 is outside 1..=4 (the run's iterations)";
    beta_snapshot_beyond_the_run: &SMALL_SWARM, ["beta_snapshots=[2, 5]"] =>
        TrainConfigError::BetaSnapshot { iteration: 5, iterations: 4 }, "beta_snapshots: iteration \
            5 is outside 1..=4 (the run's iterations)";
    pendulum_with_sets: "[env]\nkind = \"pendulum\"\n", [""; 0] =>
        TrainConfigError::PendulumWithSets, "env.kind = \"pendulum\" has no sets: use \
            network.architecture = \"mlp\"";
}

#[test]
fn config_errors_name_the_key() {
    let e =
        TrainConfig::from_toml(&SMALL_SWARM, &["trpo.max_kll=0.1".into()]).unwrap_err().to_string();
    assert!(e.contains("unknown field `max_kll`"), "{e}");
    let e =
        TrainConfig::from_toml(&SMALL_SWARM, &["trpo.gamma=1.5".into()]).unwrap_err().to_string();
    assert!(e.contains("trpo.gamma = 1.5") && e.contains("(0, 1]"), "{e}");
    let e = TrainConfig::from_toml(&SMALL_SWARM, &["envs=0".into()]).unwrap_err().to_string();
    assert!(e.contains("envs = 0"), "{e}");
    let e = TrainConfig::from_toml(&SMALL_SWARM, &["network.agents_pooling=median".into()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("agents_pooling"), "{e}");
    let e = TrainConfig::from_toml("[env]\nkind = \"pendulum\"\n", &[]).unwrap_err().to_string();
    assert!(e.contains("architecture = \"mlp\""), "{e}");
    let e = TrainConfig::from_toml(&SMALL_SWARM, &["seed".into()]).unwrap_err().to_string();
    assert!(e.contains("expected key=value"), "{e}");
    // overrides reach nested tables and typed values
    let c = TrainConfig::from_toml(
        &SMALL_SWARM,
        &[
            "trpo.time_limit=terminal".into(),
            "network.log_std=free".into(),
            "env.scenario.agents.count=5".into(),
        ],
    )
    .unwrap();
    assert_eq!(c.trpo().time_limit, TimeLimit::Terminal);
    assert_eq!(c.env().scenario.as_ref().unwrap().max_counts().0, 5);
    // a resumed run may not change what would make it a different run
    let dir = tmp("resume-keys");
    Trainer::new(
        TrainConfig::from_toml(&SMALL_SWARM, &["iterations=1".into(), "checkpoint_every=1".into()])
            .unwrap(),
    )
    .unwrap()
    .run_in(&RunDir::new(&dir), RunOptions::default())
    .unwrap();
    let e =
        Trainer::resume(&RunDir::new(&dir), &["trpo.max_kl=0.1".into()]).err().unwrap().to_string();
    assert!(e.contains("only iterations, checkpoint_every and max_failures"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}
