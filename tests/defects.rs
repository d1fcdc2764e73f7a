//! The two defects of the original code as opt-in variants (`network.defect`,
//! swarm_bench::train::defect): the batch-divisor object mean scales the object set's mean by
//! `1 / B` with the `B` of each call (acting, policy step, Fisher products, value fit) and
//! nothing else; the raw object rows feed each object's row unembedded, in order; both train,
//! resume and load; and their configs and experiment names are checked by key.

use dme::{NetworkInput, SetNetwork};
use dme_suite::fixtures::{tmp, TinyRun};
use std::sync::LazyLock;
use swarm_bench::rl::env::SwarmObservation;
use swarm_bench::sim::observe::ObserveConfig;
use swarm_bench::train::defect::{BatchDivisor, Defect, ORIGINAL_WORKER_BATCH};
use swarm_bench::train::{RunDir, RunOptions, TrainConfig, Trainer};

/// Push with 2 envs of 4 agents and 3 squares, mean/mean, checkpoints every iteration.
static PUSH: LazyLock<String> = LazyLock::new(|| {
    TinyRun {
        envs: 2,
        steps_per_env: 24,
        record_agents: 3,
        checkpoint_every: 1,
        task: "push",
        episode_length: 30,
        agents: 4,
        objects: 3,
        objects_pooling: "mean",
        width: 8,
        value_minibatch: 16,
        value_epochs: 2,
        ..TinyRun::default()
    }
    .toml()
});

fn config(extra: &[&str]) -> TrainConfig {
    TrainConfig::from_toml(&PUSH, &extra.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap()
}

fn objects_scale(net: &SetNetwork<f32>) -> f64 {
    let i = net.spec().sets.iter().position(|s| s.name == "objects").expect("an objects input");
    net.mean_scale(i).unwrap()
}

/// The `B` of each call: one env's agents when acting, the original worker's 32,768 samples in
/// the policy step, every 5th of them in the Fisher products, the value minibatch in the fit.
#[test]
fn the_batch_divisor_follows_the_original_call_sizes() {
    let c = config(&["network.defect=batch-divisor-mean"]);
    assert_eq!(c.network().defect, Defect::BatchDivisorMean);
    assert_eq!(
        c.defect_scales().batch_divisor(),
        Some(BatchDivisor {
            acting: 4,
            policy_step: ORIGINAL_WORKER_BATCH,
            fisher: 6554,
            value_fit: 16
        })
    );
    let c = config(&["network.defect=batch-divisor-mean", "trpo.fvp_every=3"]);
    assert_eq!(c.defect_scales().batch_divisor().unwrap().fisher, 10923);
    assert_eq!(config(&[]).defect_scales().batch_divisor(), None);
    // the correct network writes no defect key, so the configs of earlier runs still match
    assert!(!config(&[]).to_toml().contains("defect"));
    assert!(config(&["network.defect=batch-divisor-mean"])
        .to_toml()
        .contains("defect = \"batch-divisor-mean\""));
}

/// A batch-divisor run acts (sampling, evaluation) with the object mean over one env's agents
/// before and after its iterations, in both networks; its steps differ from the correct run's;
/// a run folder loads with the acting scale; and the run resumes bit for bit.
#[test]
fn batch_divisor_runs_act_with_one_envs_agents_and_resume_exactly() {
    let c = config(&["network.defect=batch-divisor-mean"]);
    let mut t = Trainer::new(c.clone()).unwrap();
    assert_eq!(objects_scale(t.policy().net()), 0.25);
    assert_eq!(objects_scale(t.value()), 0.25);
    t.iterate().unwrap();
    t.finish_value_fit().unwrap();
    assert_eq!(
        objects_scale(t.policy().net()),
        0.25,
        "the policy step hands the policy back to acting"
    );
    assert_eq!(objects_scale(t.value()), 0.25, "the value fit hands the network back to acting");
    let mut correct = Trainer::new(config(&[])).unwrap();
    assert_eq!(objects_scale(correct.policy().net()), 1.0);
    correct.iterate().unwrap();
    assert_ne!(t.policy().params(), correct.policy().params(), "the scale changes the step");

    let straight = tmp("bd-straight");
    Trainer::new(c.clone()).unwrap().run_in(&RunDir::new(&straight), quiet()).unwrap();
    let split = tmp("bd-split");
    Trainer::new(config(&["network.defect=batch-divisor-mean", "iterations=1"]))
        .unwrap()
        .run_in(&RunDir::new(&split), quiet())
        .unwrap();
    Trainer::resume(&RunDir::new(&split), &["iterations=2".into()])
        .unwrap()
        .run_in(&RunDir::new(&split), quiet())
        .unwrap();
    let loaded = RunDir::new(&straight).load().unwrap();
    assert_eq!(objects_scale(loaded.policy.net()), 0.25);
    assert_eq!(loaded.policy.params(), RunDir::new(&split).load().unwrap().policy.params());
    for d in [straight, split] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

fn quiet() -> RunOptions<'static> {
    RunOptions::default()
}

/// Raw object rows: one input of one row per object, no feature layers, in the world's order,
/// so the network is not invariant to the objects' order (that is the defect); it trains.
#[test]
fn raw_object_rows_feed_each_object_unembedded_in_order() {
    let c = config(&["network.objects_pooling=softmax", "network.defect=raw-object-rows"]);
    let spec = c.policy_spec().clone();
    let names: Vec<&str> = spec.sets.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["agents", "object0", "object1", "object2"]);
    assert!(spec.sets[1..].iter().all(|s| s.phi.is_empty()));

    let mut observer = swarm_bench::sim::observe::Observer::new(ObserveConfig::default());
    let env = swarm_bench::sim::env::Env::new(c.env().scenario.as_ref().unwrap(), 5).unwrap();
    let (agents, objects) = (env.world().agents().to_vec(), env.world().objects().to_vec());
    let sets = observer.observe(&agents, &objects).unwrap();
    let raw = SwarmObservation::RawObjectRows
        .arrange(sets.clone(), ObserveConfig::default(), (4, 3))
        .unwrap();
    assert_eq!(raw.set_names(), ["agents", "object0", "object1", "object2"]);
    let obj = sets.set("objects").unwrap();
    for i in 0..4 {
        for k in 0..3 {
            let row = raw.sets()[1 + k].as_slice()[i * 5..(i + 1) * 5].to_vec();
            assert_eq!(
                row,
                obj.as_slice()[(i * 3 + k) * 5..(i * 3 + k + 1) * 5].to_vec(),
                "agent {i}, object {k}"
            );
        }
    }
    // swapping two objects changes the output of a raw-rows network, not of an embedding
    let t = Trainer::new(c.clone()).unwrap();
    let mut swapped = objects.clone();
    swapped.swap(0, 2);
    let mut out = |objs: &[swarm_bench::sim::world::ObjectState]| {
        let sets = observer.observe(&agents, objs).unwrap();
        let x: NetworkInput<f32> = SwarmObservation::RawObjectRows
            .arrange(sets, ObserveConfig::default(), (4, 3))
            .unwrap();
        t.policy().net().forward(&x).unwrap()
    };
    let (a, b) = (out(&objects), out(&swapped));
    assert_ne!(a, b);
    let mut t = t;
    assert!(t.iterate().unwrap().kl.is_finite());
}

/// Each defect names what it needs, by key.
#[test]
fn defect_configs_that_cannot_reproduce_the_original_are_refused_by_key() {
    let e = |extra: &[&str]| {
        TrainConfig::from_toml(&PUSH, &extra.iter().map(|s| s.to_string()).collect::<Vec<_>>())
            .unwrap_err()
            .to_string()
    };
    let m = e(&["network.defect=batch-divisor"]);
    assert!(m.contains("unknown variant `batch-divisor`") && m.contains("network.defect"), "{m}");
    let m = e(&["network.defect=batch-divisor-mean", "network.objects_pooling=max"]);
    assert!(m.contains("network.objects_pooling must include \"mean\""), "{m}");
    let m = e(&["network.defect=batch-divisor-mean", "env.scenario.agents.count=[3, 5]"]);
    assert!(m.contains("fixed agent count"), "{m}");
    let m = e(&["network.defect=batch-divisor-mean", "network.critic=central"]);
    assert!(m.contains("network.critic = \"local\""), "{m}");
    let m = e(&["network.defect=raw-object-rows"]);
    assert!(m.contains("network.objects_pooling = \"softmax\""), "{m}");
    let m = e(&[
        "network.defect=raw-object-rows",
        "network.objects_pooling=softmax",
        "network.agents_pooling=softmax",
    ]);
    assert!(m.contains("no softmax in network.agents_pooling"), "{m}");
    let ranged = PUSH.replace("count = 3", "count = [1, 3]");
    let m = TrainConfig::from_toml(
        &ranged,
        &["network.defect=raw-object-rows".into(), "network.objects_pooling=softmax".into()],
    )
    .unwrap_err()
    .to_string();
    assert!(m.contains("fixed object count"), "{m}");
    let m = e(&["network.defect=raw-object-rows", "network.architecture=mlp"]);
    assert!(m.contains("network.architecture = \"dme\""), "{m}");
}
