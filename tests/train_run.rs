//! The trainer: the sampler's trajectory links, exact resume from a checkpoint (episodes in
//! progress included), fault handling, thread-count independence, observation normalisation
//! and the Pendulum port (config errors: train_config.rs; judging: train_criterion.rs).

use dme::{NetworkInput, SetNetwork};
use dme_suite::fixtures::{tmp, TinyRun};
use ndarray::Array2;
use rand::SeedableRng;
use std::sync::LazyLock;
use swarm_bench::rl::env::{Feedback, SampleError, TrainEnv};
use swarm_bench::rl::gae::Next;
use swarm_bench::rl::gae::TimeLimit;
use swarm_bench::rl::pendulum::{angle_normalize, Pendulum};
use swarm_bench::rl::policy::GaussianPolicy;
use swarm_bench::rl::rollout::{collect, Slot, SlotState};
use swarm_bench::train::{RunDir, RunOptions, TrainConfig, TrainError, Trainer};

/// The small swarm run of the fixtures.
static SMALL_SWARM: LazyLock<String> = LazyLock::new(|| TinyRun::small_swarm().toml());

fn quiet() -> RunOptions<'static> {
    RunOptions::default()
}

/// The log without its timing columns (which differ from run to run).
fn log_without_times(dir: &std::path::Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(dir.join("log.csv")).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| {
            !(header[i].starts_with("t_")
                || ["wall_time", "steps_per_s"].contains(&header[i].as_str()))
        })
        .collect();
    let mut rows = vec![keep.iter().map(|&i| header[i].clone()).collect()];
    for rec in r.records() {
        let rec = rec.unwrap();
        rows.push(keep.iter().map(|&i| rec[i].to_string()).collect());
    }
    rows
}

#[test]
fn four_iterations_equal_two_then_resume_then_two() {
    four_iterations_resumed_after_two(&SMALL_SWARM, &[], "local");
}

#[test]
fn four_iterations_equal_two_then_resume_then_two_with_a_centralised_critic() {
    four_iterations_resumed_after_two(&SMALL_SWARM, &["network.critic=central".into()], "central");
}

/// Counts drawn per episode: 1-4 agents (an episode of one agent records fewer than
/// `record_agents`) and 0-3 objects (an empty object set), so every batch mixes set sizes.
#[test]
fn four_iterations_equal_two_then_resume_then_two_with_counts_drawn_per_episode() {
    let variable = SMALL_SWARM.replace("size = 0.1\ncount = 2", "size = 0.1\ncount = [0, 3]");
    assert_ne!(variable, *SMALL_SWARM);
    four_iterations_resumed_after_two(
        &variable,
        &["env.scenario.agents.count=[1, 4]".into()],
        "variable",
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    assert_eq!(swarm_bench::rl::rollout::choose_recorded(1, 2, &mut rng), [0]);
    assert_eq!(swarm_bench::rl::rollout::choose_recorded(4, 2, &mut rng).len(), 2);
}

/// The softmax temperatures kept before the first iteration and after the first two come out
/// the same whether the run was resumed or not.
#[test]
fn four_iterations_equal_two_then_resume_then_two_with_temperature_snapshots() {
    four_iterations_resumed_after_two(&SMALL_SWARM, &["beta_snapshots=[1, 2]".into()], "betas");
}

#[test]
fn temperature_snapshots_hold_every_beta_of_both_networks() {
    use swarm_bench::train::{beta_changes, read_betas, RunDir};
    let dir = tmp("betas");
    let config =
        TrainConfig::from_toml(&SMALL_SWARM, &["iterations=2".into(), "beta_snapshots=[2]".into()])
            .unwrap();
    let fresh = Trainer::new(config.clone()).unwrap();
    let initial: Vec<f32> =
        fresh.policy().net().param("objects.beta").unwrap().iter().copied().collect();
    fresh.run_in(&RunDir::new(&dir), quiet()).unwrap();
    let rows = read_betas(&dir.join(RunDir::BETAS)).unwrap();
    // 8 object features (the only softmax set) of the policy and the value network, twice
    assert_eq!(rows.len(), 2 * 2 * 8);
    let of = |it: usize, network: &str| -> Vec<f32> {
        rows.iter()
            .filter(|r| r.iteration == it && r.network == network && r.set == "objects")
            .map(|r| r.beta as f32)
            .collect()
    };
    assert_eq!(of(0, "policy"), initial);
    // the last snapshot is the final networks' temperatures
    let policy = GaussianPolicy::<f32>::from_safetensors(
        &std::fs::read(dir.join("policy.safetensors")).unwrap(),
    )
    .unwrap();
    let value = SetNetwork::<f32>::load(dir.join("value.safetensors")).unwrap();
    assert_eq!(
        of(2, "policy"),
        policy.net().param("objects.beta").unwrap().iter().copied().collect::<Vec<_>>()
    );
    assert_eq!(
        of(2, "value"),
        value.param("objects.beta").unwrap().iter().copied().collect::<Vec<_>>()
    );
    let changes = beta_changes(&rows, 2);
    assert_eq!(
        changes.iter().map(|(k, v)| (k.0.as_str(), k.1.as_str(), v.len())).collect::<Vec<_>>(),
        [("policy", "objects", 8), ("value", "objects", 8)]
    );
    // the value fit moves its temperatures
    assert!(changes[1].1.iter().any(|d| *d != 0.0));
    std::fs::remove_dir_all(dir).unwrap();
}

fn four_iterations_resumed_after_two(base: &str, overrides: &[String], name: &str) {
    let straight = tmp(&format!("straight-{name}"));
    let config = TrainConfig::from_toml(base, overrides).unwrap();
    Trainer::new(config.clone()).unwrap().run_in(&RunDir::new(&straight), quiet()).unwrap();

    let split = tmp(&format!("split-{name}"));
    let half =
        TrainConfig::from_toml(base, &[overrides, &["iterations=2".to_string()]].concat()).unwrap();
    Trainer::new(half).unwrap().run_in(&RunDir::new(&split), quiet()).unwrap();
    // episodes are 20 steps, iterations 24: the checkpoint holds worlds in mid-episode
    let resumed = Trainer::resume(&RunDir::new(&split), &["iterations=4".into()]).unwrap();
    assert_eq!(resumed.iteration(), 2);
    resumed.run_in(&RunDir::new(&split), quiet()).unwrap();

    // (the files' metadata order may differ: safetensors keeps it in a HashMap)
    let policy = |d: &std::path::Path| {
        GaussianPolicy::<f32>::from_safetensors(
            &std::fs::read(d.join("policy.safetensors")).unwrap(),
        )
        .unwrap()
        .params()
    };
    let value = |d: &std::path::Path| {
        SetNetwork::<f32>::load(d.join("value.safetensors")).unwrap().params().to_vec()
    };
    let bits = |v: Vec<f32>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert!(bits(policy(&straight)) == bits(policy(&split)), "policies differ after resume");
    assert!(bits(value(&straight)) == bits(value(&split)), "value networks differ after resume");
    let (la, lb) = (log_without_times(&straight), log_without_times(&split));
    assert_eq!(la.len(), 5, "header + 4 iterations");
    assert_eq!(la, lb);
    let betas = |d: &std::path::Path| std::fs::read(d.join(swarm_bench::train::RunDir::BETAS)).ok();
    assert_eq!(betas(&straight), betas(&split), "the temperature snapshots differ after resume");
    // the softmax embedding's temperatures are logged for both networks
    assert!(
        la[0].iter().any(|h| h == "policy.objects.beta_median")
            && la[0].iter().any(|h| h == "value.objects.beta_max")
    );
    // and both final checkpoints (envs in mid-episode, random streams, Adam) continue alike
    let next = |d: &std::path::Path| {
        let mut t = Trainer::resume(&RunDir::new(d), &["iterations=5".into()]).unwrap();
        let log = t.iterate().unwrap();
        (bits(t.policy().params()), bits(t.value().params().to_vec()), log.return_mean, log.kl)
    };
    assert!(next(&straight) == next(&split), "the checkpoints continue differently");
    for d in [straight, split] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let config = TrainConfig::from_toml(&SMALL_SWARM, &["iterations=2".into()]).unwrap();
    let params = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut t = Trainer::new(config.clone()).unwrap();
            t.iterate().unwrap();
            t.iterate().unwrap();
            (t.policy().params(), t.value().params().to_vec())
        })
    };
    let one = params(1);
    assert_eq!(one, params(2));
    assert_eq!(one, params(3));
}

/// One agent whose observation is the time; reward 1 per step, NaN from step `nan_from` on.
struct Counter {
    t: usize,
    total: usize,
    length: usize,
    nan_from: usize,
}

impl TrainEnv for Counter {
    fn n_agents(&self) -> usize {
        1
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn observe(&mut self) -> Result<NetworkInput<f32>, SampleError> {
        Ok(NetworkInput::new(vec![], Some(Array2::from_elem((1, 3), self.t as f32))).unwrap())
    }
    fn advance(&mut self, _: &[f32]) -> Result<Feedback, SampleError> {
        self.t += 1;
        self.total += 1;
        let reward = if self.total >= self.nan_from { f64::NAN } else { 1.0 };
        Ok(Feedback { reward, truncated: self.t == self.length, metrics: None })
    }
    fn reset(&mut self) -> Result<(), SampleError> {
        self.t = 0;
        Ok(())
    }
    fn snapshot(&self) -> Result<Vec<u8>, SampleError> {
        Ok(vec![])
    }
    fn restore(&mut self, _: &[u8]) -> Result<(), SampleError> {
        Ok(())
    }
}

const PENDULUM: &str = include_str!("../configs/pendulum.toml");

#[test]
fn the_sampler_links_each_agents_steps_and_bootstraps_cut_trajectories() {
    let config = TrainConfig::from_toml(PENDULUM, &[]).unwrap();
    let trainer = Trainer::new(config).unwrap();
    let mut slots: Vec<Slot> = (0..2)
        .map(|_| Slot {
            env: Box::new(Counter { t: 0, total: 0, length: 3, nan_from: usize::MAX }),
            state: SlotState { recorded: vec![0], ..Default::default() },
        })
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let b = collect(
        &mut slots,
        &mut trainer.policy().clone(),
        5,
        1,
        TimeLimit::Bootstrap,
        false,
        &mut rng,
    )
    .unwrap();
    // samples in time order, env 0 then env 1: t0 [0, 1], t1 [2, 3], ... t4 [8, 9]
    assert_eq!(b.rewards, vec![1.0; 10]);
    assert_eq!(b.links[0], Next::Sample(2));
    assert_eq!(b.links[2], Next::Sample(4));
    // the episode ends after its third step: cut and bootstrapped from the final state (t = 3)
    assert_eq!(b.links[4], Next::Bootstrap(0));
    assert_eq!(b.links[5], Next::Bootstrap(1));
    assert_eq!(b.links[6], Next::Sample(8));
    // the batch ends mid-episode: bootstrapped from the state after the last step (t = 2)
    assert_eq!((b.links[8], b.links[9]), (Next::Bootstrap(2), Next::Bootstrap(3)));
    let boot = b.bootstrap_obs.as_ref().unwrap();
    let flat = boot.flat().unwrap();
    assert_eq!(flat.column(0).to_vec(), vec![3.0, 3.0, 2.0, 2.0]);
    assert_eq!(
        b.obs.flat().unwrap().column(0).to_vec(),
        vec![0.0, 0.0, 1.0, 1.0, 2.0, 2.0, 0.0, 0.0, 1.0, 1.0]
    );
    assert_eq!(b.episode_returns, vec![3.0, 3.0]);
    // the original's treatment: the time limit is terminal, nothing bootstraps there
    let b = collect(
        &mut slots,
        &mut trainer.policy().clone(),
        3,
        1,
        TimeLimit::Terminal,
        false,
        &mut rng,
    )
    .unwrap();
    // both envs were at t = 2: their first step ends the episode
    assert_eq!(
        (b.links[0], b.links[1], b.links[2]),
        (Next::Terminal, Next::Terminal, Next::Sample(4))
    );
    assert!(
        b.links.iter().filter(|l| matches!(l, Next::Bootstrap(_))).count() == 2,
        "{:?}",
        b.links
    );
}

/// A centralised critic values the global state of every env step once (all agents and objects
/// in the world frame); the recorded agents of a step share it, and it bootstraps every cut
/// trajectory of its env.
#[test]
fn a_centralised_critic_sees_one_global_state_per_env_step() {
    let config = TrainConfig::from_toml(&SMALL_SWARM, &["network.critic=central".into()]).unwrap();
    let spec = config.value_spec().clone();
    assert_eq!(
        spec.sets.iter().map(|s| s.input_dim).collect::<Vec<_>>(),
        vec![4, 4],
        "x, y, sin, cos in the world frame"
    );
    assert!(spec.flat.is_none());
    let mut trainer = Trainer::new(config.clone()).unwrap();
    let mut slots: Vec<Slot> = (0..2)
        .map(|i| Slot {
            env: config.make_env(i).unwrap(),
            state: SlotState { recorded: vec![0, 2], ..Default::default() },
        })
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    // 25 steps of 20-step episodes: one cut by the time limit, one at the batch's end
    let b = collect(
        &mut slots,
        &mut trainer.policy().clone(),
        25,
        2,
        TimeLimit::Bootstrap,
        true,
        &mut rng,
    )
    .unwrap();
    let (states, state_of) = b.states.as_ref().expect("global states");
    assert_eq!(states.batch_size(), 25 * 2, "one state per env step");
    assert_eq!(state_of.len(), b.rewards.len());
    // step t: env 0's two agents, then env 1's, all of one env sharing its state
    assert_eq!(&state_of[..8], &[0, 0, 1, 1, 2, 2, 3, 3]);
    assert_eq!(
        (states.sets()[0].set_len(0), states.sets()[1].set_len(0)),
        (3, 2),
        "every agent and object"
    );
    // both agents of env 0 bootstrap from one state at the time limit and one at the end
    let boot = b.bootstrap_obs.as_ref().unwrap();
    assert_eq!(boot.batch_size(), 4, "two envs x (time limit + batch end)");
    assert_eq!(b.links[19 * 4], b.links[19 * 4 + 1], "agents of a step share the bootstrap state");
    assert!(matches!(b.links[19 * 4], Next::Bootstrap(0)));
    let first = trainer.iterate().unwrap();
    assert!(
        first.value_loss.is_nan(),
        "the first batch's value fit finishes in the next iteration"
    );
    let log = trainer.iterate().unwrap();
    assert!(log.value_loss.is_finite() && log.explained_variance.is_finite(), "{log:?}");
}

#[test]
fn repeated_non_finite_updates_stop_the_run_and_keep_the_last_good_checkpoint() {
    let config = TrainConfig::from_toml(
        PENDULUM,
        &[
            "iterations=10".into(),
            "checkpoint_every=1".into(),
            "steps_per_env=16".into(),
            "max_failures=2".into(),
        ],
    )
    .unwrap();
    // rewards turn NaN in the third iteration (steps 32..)
    let envs: Vec<Box<dyn TrainEnv>> = (0..2)
        .map(|_| {
            Box::new(Counter { t: 0, total: 0, length: 200, nan_from: 40 }) as Box<dyn TrainEnv>
        })
        .collect();
    let trainer = Trainer::with_envs(config, envs).unwrap();
    let dir = tmp("faults");
    let err = trainer.run_in(&RunDir::new(&dir), quiet()).unwrap_err();
    assert!(matches!(err, TrainError::Diverged { count: 2, .. }), "{err}");
    assert!(err.to_string().contains("last good checkpoint is intact"), "{err}");
    let log = log_without_times(&dir);
    let rej = log[0].iter().position(|h| h == "rejected").unwrap();
    assert_eq!(log.len(), 1 + 3, "two good iterations and one logged fault before the stop");
    assert!(log[1][rej].is_empty() && log[2][rej].is_empty());
    assert!(log[3][rej].contains("non-finite"), "{:?}", log[3]);
    // the checkpoint after the faulty (rejected, restored) iteration is still a good one
    let envs: Vec<Box<dyn TrainEnv>> = (0..2)
        .map(|_| {
            Box::new(Counter { t: 0, total: 0, length: 200, nan_from: 40 }) as Box<dyn TrainEnv>
        })
        .collect();
    let resumed = Trainer::resume_with_envs(&RunDir::new(&dir), &[], envs).unwrap();
    assert_eq!(resumed.iteration(), 3);
    assert!(resumed.policy().params().iter().all(|p| p.is_finite()));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_stop_request_checkpoints_and_ends_cleanly() {
    let config = TrainConfig::from_toml(&SMALL_SWARM, &["iterations=50".into()]).unwrap();
    let stop = std::sync::atomic::AtomicBool::new(true);
    let dir = tmp("stop");
    let s = Trainer::new(config)
        .unwrap()
        .run_in(&RunDir::new(&dir), RunOptions { stop: Some(&stop), ..RunOptions::default() })
        .unwrap();
    assert!(s.interrupted);
    assert_eq!(Trainer::resume(&RunDir::new(&dir), &[]).unwrap().iteration(), 0);
    std::fs::remove_dir_all(dir).unwrap();
}

/// `state.bin` starts with its format version; a checkpoint of another version is refused with
/// a message that says which, before anything else of it is read.
#[test]
fn checkpoints_of_another_state_format_are_refused() {
    let config = TrainConfig::from_toml(&SMALL_SWARM, &["iterations=50".into()]).unwrap();
    let stop = std::sync::atomic::AtomicBool::new(true);
    let dir = tmp("format");
    Trainer::new(config)
        .unwrap()
        .run_in(&RunDir::new(&dir), RunOptions { stop: Some(&stop), ..RunOptions::default() })
        .unwrap();
    let state = dir.join("checkpoint/state.bin");
    let mut bytes = std::fs::read(&state).unwrap();
    assert_eq!(bytes[0], 7, "format 7 as one varint byte");
    for (version, word) in [(1u8, "an older"), (6, "an older"), (8, "a newer")] {
        bytes[0] = version;
        std::fs::write(&state, &bytes).unwrap();
        let e = Trainer::resume(&RunDir::new(&dir), &[]).err().expect("refused").to_string();
        assert!(
            e.contains(&format!("written by {word} swarm-bench (state format {version}")),
            "{e}"
        );
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn pendulum_steps_like_gymnasium() {
    let mut p = Pendulum::new(0);
    p.theta = 0.5;
    p.theta_dot = 0.1;
    let (r, over) = p.step(1.0);
    assert!((r + (0.25 + 0.1 * 0.01 + 0.001)).abs() < 1e-12);
    let dot = 0.1 + (15.0 * 0.5f64.sin() + 3.0) * 0.05;
    assert!(
        (p.theta_dot - dot).abs() < 1e-12 && (p.theta - (0.5 + dot * 0.05)).abs() < 1e-12 && !over
    );
    // torque clipped to 2, speed to 8, angle cost normalised
    p.theta = 3.0 * std::f64::consts::PI;
    p.theta_dot = 7.9;
    let (r, _) = p.step(5.0);
    assert!((r + (std::f64::consts::PI.powi(2) + 0.1 * 7.9 * 7.9 + 0.004)).abs() < 1e-9, "{r}");
    assert_eq!(p.theta_dot, 8.0);
    assert!((angle_normalize(-std::f64::consts::PI) + std::f64::consts::PI).abs() < 1e-15);
    let mut q = Pendulum::new(1);
    let ends: Vec<bool> = (0..200).map(|_| q.step(0.0).1).collect();
    assert!(ends[..199].iter().all(|e| !e) && ends[199]);
}

#[test]
fn the_mlp_baseline_trains_on_padded_observations_and_refuses_larger_swarms() {
    use swarm_bench::train::{evaluate, with_counts, EvalPolicy};
    let config = TrainConfig::from_toml(
        &SMALL_SWARM,
        &[
            "network.architecture=mlp".into(),
            "network.mlp_hidden=[16, 8]".into(),
            "network.log_std=free".into(),
        ],
    )
    .unwrap();
    // 3 agents, 2 objects, velocity agents: 2 x 5 + 2 x 6 + 4 + 1 = 27 padded values
    assert_eq!(
        config.policy_spec().flat.as_ref().unwrap().input_dim,
        swarm_bench::sim::observe::flat_padded_dim(Default::default(), 3, 2)
    );
    let mut t = Trainer::new(config.clone()).unwrap();
    let log = t.iterate().unwrap();
    assert!(log.kl.is_finite() && log.samples == 2 * 24 * 2);
    let r = evaluate(&config, EvalPolicy::Deterministic(t.policy()), 2, 5).unwrap();
    assert!(r.mean_return.is_finite());
    let e = with_counts(&config, Some(4), None).unwrap_err().to_string();
    assert!(e.contains("MLP policy takes at most 3 agents"), "{e}");
    // a DME policy takes any count
    let dme = TrainConfig::from_toml(&SMALL_SWARM, &[]).unwrap();
    let t = Trainer::new(dme.clone()).unwrap();
    let bigger = with_counts(&dme, Some(7), Some(1)).unwrap();
    assert!(evaluate(&bigger, EvalPolicy::Deterministic(t.policy()), 1, 5)
        .unwrap()
        .mean_return
        .is_finite());
}

/// The value fit runs on its own thread beside the policy step and the next sampling; when it
/// is waited for changes nothing: waiting right after every iteration (as a checkpoint does)
/// gives the parameters and logs of letting it finish during the next sampling.
#[test]
fn when_the_value_fit_is_waited_for_changes_no_result() {
    let config = TrainConfig::from_toml(&SMALL_SWARM, &[]).unwrap();
    let (mut eager, mut overlapped) =
        (Trainer::new(config.clone()).unwrap(), Trainer::new(config).unwrap());
    let mut logs = (Vec::new(), Vec::new());
    for _ in 0..3 {
        let l = eager.iterate().unwrap();
        eager.finish_value_fit().unwrap();
        logs.0.push((l.return_mean, l.kl, l.value_loss.to_bits(), l.explained_variance.to_bits()));
        let l = overlapped.iterate().unwrap();
        logs.1.push((l.return_mean, l.kl, l.value_loss.to_bits(), l.explained_variance.to_bits()));
    }
    overlapped.finish_value_fit().unwrap();
    assert_eq!(logs.0, logs.1);
    let bits = |t: &Trainer| t.value().params().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&eager), bits(&overlapped));
    assert_eq!(eager.policy().params(), overlapped.policy().params());
}

/// A free log-std is checked where it enters, as f32 sees it: a policy file whose `log_std`
/// holds 1e39 (finite as JSON's f64, +inf in f32) is refused by its field, not loaded to run
/// with infinite entropy.
#[test]
fn a_policy_file_with_a_log_std_beyond_f32_is_refused() {
    let config = TrainConfig::from_toml(&SMALL_SWARM, &["network.log_std=free".into()]).unwrap();
    let t = Trainer::new(config).unwrap();
    let bytes = t.policy().to_safetensors().unwrap();
    assert!(GaussianPolicy::<f32>::from_safetensors(&bytes).is_ok());
    let edited =
        dme_suite::fixtures::edit_header(&bytes, "\"log_std\":[0.0,0.0]", "\"log_std\":[0.0,1e39]");
    assert_ne!(edited, bytes);
    let e = GaussianPolicy::<f32>::from_safetensors(&edited).expect_err("refused").to_string();
    assert!(e.contains("log_std[1] = 1e39"), "{e}");
}

/// Observation normalisation (`network.obs_norm`): resumed runs continue bit for bit, the
/// statistics travel in the policy file (count: every agent's rows of every env step), evaluation
/// applies them, the export refuses them by name, and damaged statistics are refused on load.
#[test]
fn observation_statistics_resume_travel_with_the_policy_and_are_checked() {
    four_iterations_resumed_after_two(&SMALL_SWARM, &["network.obs_norm=true".into()], "obs-norm");
    let dir = tmp("obs-norm-run");
    let config = TrainConfig::from_toml(&SMALL_SWARM, &["network.obs_norm=true".into()]).unwrap();
    Trainer::new(config.clone()).unwrap().run_in(&RunDir::new(&dir), quiet()).unwrap();
    let loaded = RunDir::new(&dir).load().unwrap();
    let stats = loaded.policy.obs_norm().expect("the policy file holds the statistics");
    // 4 iterations x 2 envs x 24 steps, each step every agent's row of proprioception
    let steps = 4.0 * 2.0 * 24.0;
    assert_eq!(stats.flat.as_ref().unwrap().count, steps * 3.0);
    let eval = swarm_bench::train::evaluate(
        &loaded.config,
        swarm_bench::train::EvalPolicy::Deterministic(&loaded.policy),
        2,
        5,
    )
    .unwrap();
    assert!(eval.mean_return.is_finite());
    let e = swarm_bench::export::quantize_policy(&loaded.policy, &[]).unwrap_err().to_string();
    assert!(e.contains("network.obs_norm"), "{e}");
    // without the option, policy files hold no statistics
    let plain = TrainConfig::from_toml(&SMALL_SWARM, &[]).unwrap();
    assert!(Trainer::new(plain).unwrap().policy().obs_norm().is_none());
    // statistics of the wrong width are refused, naming the policy file
    let bytes = std::fs::read(dir.join(RunDir::POLICY)).unwrap();
    let edited = dme_suite::fixtures::edit_header(
        &bytes,
        "\"obs_norm\":{\"sets\":[{",
        "\"obs_norm\":{\"sets\":[{\"count\":1.0,\"mean\":[],\"m2\":[]},{",
    );
    let e = GaussianPolicy::<f32>::from_safetensors(&edited).unwrap_err().to_string();
    assert!(e.contains("policy file") && e.contains("statistics of 3 set inputs"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}
