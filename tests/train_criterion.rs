//! How each task's runs are judged ([`swarm_bench::train::Criterion`]): push by its return,
//! segregation by its return and its within-group spread, both against the random policy on the
//! same episodes.

use dme_suite::fixtures::TinyRun;
use std::sync::LazyLock;
use swarm_bench::train::{TrainConfig, Trainer};

/// The small swarm run of the fixtures.
static SMALL_SWARM: LazyLock<String> = LazyLock::new(|| TinyRun::small_swarm().toml());

/// A push run learns by its return: more than 3 standard errors of the difference above the
/// random policy on the same episodes; it is never said to assemble.
#[test]
fn push_runs_are_judged_by_their_return() {
    let config = TrainConfig::from_toml(&SMALL_SWARM, &["env.scenario.task=push".into()]).unwrap();
    let t = Trainer::new(config.clone()).unwrap();
    let c = swarm_bench::train::compare(&config, t.policy(), 6, 3).unwrap();
    assert_eq!(c.task, Some(swarm_bench::sim::task::Task::Push));
    assert_eq!(c.assembled, None);
    let se = c.return_standard_error();
    assert!(se > 0.0, "the episodes differ");
    assert_eq!(
        c.learned,
        Some(c.return_difference > swarm_bench::train::LEARNED_STANDARD_ERRORS * se)
    );
    assert!(c.summary().contains("standard errors"), "{}", c.summary());
    // by hand: the two sample variances over n, added
    let var = |r: &[f64]| {
        let m = r.iter().sum::<f64>() / r.len() as f64;
        r.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (r.len() - 1) as f64 / r.len() as f64
    };
    assert!((se - (var(&c.trained.returns) + var(&c.random.returns)).sqrt()).abs() < 1e-12);
}

/// A segregation run learns by its return, as a push run does, and by a final within-group
/// spread below the random policy's; the eval reports both types' spreads per episode.
#[test]
fn segregation_runs_are_judged_by_their_return_and_their_spread() {
    let two_types = SMALL_SWARM.replace(
        "[[env.scenario.objects]]\nshape = \"square\"\nsize = 0.1\ncount = 2",
        "[[env.scenario.objects]]\nshape = \"square\"\nsize = 0.08\ncount = \
            2\n[[env.scenario.objects]]\nshape = \"square\"\nsize = 0.08\nkind = 1\ncount = 2",
    );
    assert_ne!(two_types, *SMALL_SWARM);
    let config =
        TrainConfig::from_toml(&two_types, &["env.scenario.task=segregate".into()]).unwrap();
    let t = Trainer::new(config.clone()).unwrap();
    let c = swarm_bench::train::compare(&config, t.policy(), 6, 3).unwrap();
    assert_eq!((c.task, c.assembled), (Some(swarm_bench::sim::task::Task::Segregate), None));
    let (spread, random) = (
        c.trained.mean_final_within_group_spread.unwrap(),
        c.random.mean_final_within_group_spread.unwrap(),
    );
    let by_return = c.return_difference
        > swarm_bench::train::LEARNED_STANDARD_ERRORS * c.return_standard_error();
    assert_eq!(c.learned, Some(by_return && spread < random));
    assert_eq!(c.trained.final_type_spreads.len(), 6);
    // the within-group spread is the mean over the objects: here, of the two types' spreads
    let mean = c.trained.final_type_spreads.iter().map(|s| (s[0] + s[1]) / 2.0).sum::<f64>() / 6.0;
    assert!((mean - spread).abs() < 1e-6, "{mean} {spread}");
    assert!(
        c.summary().contains("within-group spread") && c.summary().contains("between the groups"),
        "{}",
        c.summary()
    );
    // an assembly eval has none of these
    let assembly = TrainConfig::from_toml(&SMALL_SWARM, &[]).unwrap();
    let e = swarm_bench::train::evaluate(&assembly, swarm_bench::train::EvalPolicy::Random, 2, 3)
        .unwrap();
    assert!(e.mean_final_within_group_spread.is_none() && e.final_type_spreads.is_empty());
    assert!(!serde_json::to_string(&e).unwrap().contains("spread"));
}
