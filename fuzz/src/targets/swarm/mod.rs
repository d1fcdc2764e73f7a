//! Targets of `swarm-bench`: scenarios, training and experiment configs, run logs, evaluation
//! reports, checkpoints, and the CLI on damaged run folders.

mod run_folder;

pub use run_folder::{Checkpoint, Cli, EvalJson, ExperimentFolder, Log, PolicyFile};

use crate::{Target, Verdict};
use dme_suite::fixtures::TinyRun;
use std::sync::LazyLock;
use swarm_bench::experiment::ExperimentParams;
use swarm_bench::sim::env::Env;
use swarm_bench::sim::scenario::Scenario;
use swarm_bench::train::{TrainConfig, Trainer};

/// The seed of the run-config corpus: the smallest swarm run.
static TINY_RUN: LazyLock<String> = LazyLock::new(|| TinyRun::default().toml());

fn rejected(e: impl std::fmt::Display) -> Verdict {
    Verdict::Rejected(e.to_string())
}

/// Runs `f` on the input as text; input that is not UTF-8 is rejected before any parser.
fn as_text(input: &[u8], f: impl FnOnce(&str) -> Verdict) -> Verdict {
    std::str::from_utf8(input).map_or_else(|_| rejected("not UTF-8"), f)
}

/// The reference scenario (10 kilobots, 4 squares).
pub const SCENARIO: &str =
    "task = \"push\"\nepisode_length = 512\nsubsteps = 10\nseed = 1\n\n[agents]\ncount = 10\nkind \
        = \"velocity\"\n\n[[objects]]\nshape = \"square\"\nsize = 0.1\ncount = 4\n";

/// Scenario files: parsed, an env built and stepped.
pub struct ScenarioFile;

impl Target for ScenarioFile {
    fn name(&self) -> &'static str {
        "scenario"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        [
            SCENARIO.to_string(),
            SCENARIO
                .replace("task = \"push\"", "task = \"assemble\"")
                .replace("count = 10", "count = [5, 20]"),
            // repros
            SCENARIO.replace("count = 10", "count = 9223372036854775807"),
            SCENARIO.replace("count = 4", "count = 100000"),
            SCENARIO.replace("count = 10", "count = [1, 1000000000]"),
            SCENARIO.replace("count = 4", "count = 150"),
            SCENARIO.replace("substeps = 10", "substeps = 4294967296"),
            // repro of the second round: a triangle too thin to have a hull
            SCENARIO.replace(
                "shape = \"square\"\nsize = 0.1",
                "shape = \"triangle\"\nw = 0.1\nh = 1e-5",
            ),
        ]
        .into_iter()
        .map(String::into_bytes)
        .collect()
    }

    fn run(&self, input: &[u8]) -> Verdict {
        as_text(input, |text| {
            let s = match Scenario::from_toml(text) {
                Ok(s) => s,
                Err(e) => return rejected(e),
            };
            let mut env = match Env::new(&s, 7) {
                Ok(e) => e,
                Err(e) => return rejected(e),
            };
            let n = env.world().agents().len();
            for _ in 0..3 {
                if let Err(e) = env.step(&vec![[1.0, 1.0]; n]) {
                    return rejected(e);
                }
            }
            let half = swarm_bench::sim::world::ARENA_HALF;
            let outside = env
                .world()
                .agents()
                .iter()
                .filter(|a| a.pose.x.abs() > half || a.pose.y.abs() > half)
                .count();
            if outside > 0 {
                return Verdict::Wrong(format!(
                    "{outside} of {n} agents outside the arena after 3 steps"
                ));
            }
            Verdict::Accepted
        })
    }
}

/// Training configs: parsed, a trainer built and, when small, one iteration run.
pub struct TrainConfigFile;

impl Target for TrainConfigFile {
    fn name(&self) -> &'static str {
        "train-config"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        [
            TINY_RUN.to_string(),
            TINY_RUN.replace("critic", "x").replace("[trpo]", "[trpo]\nmax_kl = 0.02"),
            TINY_RUN.replace("[network]", "[network]\ncritic = \"central\"\nlog_std = \"free\""),
            // repros
            TINY_RUN.replace(
                "objects_pooling = \"softmax\"",
                "objects_pooling = \"softmax\"\nbeta_init = \"uniform(1e38, 3e38)\"",
            ),
            TINY_RUN
                .replace("substeps", "x")
                .replace("episode_length = 6", "episode_length = 6\nsubsteps = 4294967296"),
            TINY_RUN.replace("count = 2\n[[", "count = 9223372036854775807\n[["),
            // repros of the second round: a free log-std and an activation finite in the file,
            // not in f32
            TINY_RUN.replace("[network]", "[network]\nlog_std = \"free\"\ninit_log_std = 1e39"),
            TINY_RUN.replace(
                "[network]",
                "[network]\narchitecture = \"mlp\"\nmlp_activation = \"elu(1e308)\"",
            ),
        ]
        .into_iter()
        .map(String::into_bytes)
        .collect()
    }

    fn run(&self, input: &[u8]) -> Verdict {
        as_text(input, |text| {
            let config = match TrainConfig::from_toml(text, &[]) {
                Ok(c) => c,
                Err(e) => return rejected(e),
            };
            let small = config.envs().saturating_mul(config.steps_per_env()) <= 64;
            let mut trainer = match Trainer::new(config) {
                Ok(t) => t,
                Err(e) => return rejected(e),
            };
            if small {
                match trainer.iterate() {
                    Ok(log) if !log.rejected.is_empty() && !log.kl.is_finite() => {
                        return Verdict::Wrong(format!(
                            "an iteration ended Ok with kl {} ({})",
                            log.kl, log.rejected
                        ))
                    }
                    Ok(_) => {}
                    Err(e) => return rejected(e),
                }
            }
            Verdict::Accepted
        })
    }
}

/// A small experiment file.
pub const EXPERIMENT: &str =
    "name = \"fuzz\"\nbase = \"configs/assembly-quick.toml\"\nout = \"runs/fuzz\"\nseeds = [1, \
        2]\nset = [\"envs=2\"]\n\n[eval]\nepisodes = 3\nseed = 9\n\n[[policies]]\nname = \
        \"mean/max\"\n\n[[policies]]\nname = \"custom\"\nset = [\"iterations=3\"]\n";

/// Experiment files: parsed and checked into runs.
pub struct ExperimentFile;

impl Target for ExperimentFile {
    fn name(&self) -> &'static str {
        "experiment"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        vec![
            EXPERIMENT.as_bytes().to_vec(),
            EXPERIMENT.replace("seeds = [1, 2]", "seeds = [18446744073709551615]").into_bytes(),
        ]
    }

    fn run(&self, input: &[u8]) -> Verdict {
        as_text(input, |text| {
            // the base config is read relative to the working directory: run from the repository
            match ExperimentParams::from_toml(text).and_then(|p| p.check()) {
                Ok(e) if e.runs.is_empty() => {
                    Verdict::Wrong("an experiment without runs accepted".into())
                }
                Ok(_) => Verdict::Accepted,
                Err(e) => rejected(e),
            }
        })
    }
}

/// Env snapshots changed and then sealed with a matching checksum (a crafted or hand-edited
/// checkpoint's env state): restored into an env of the reference scenario and stepped three
/// times, or refused; never a panic, an abort or a hang inside the physics engine.
pub struct EnvSnapshot;

impl Target for EnvSnapshot {
    fn name(&self) -> &'static str {
        "env-snapshot"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let s = Scenario::from_toml(SCENARIO).expect("valid");
        let mut env = Env::new(&s, 7).expect("valid");
        let mut bodies = vec![env.snapshot().expect("snapshots")[4..].to_vec()];
        for k in 0..9 {
            env.step(&[[0.8, (k as f32).sin()]; 10]).expect("steps");
        }
        bodies.push(env.snapshot().expect("snapshots")[4..].to_vec());
        bodies
    }

    fn run(&self, input: &[u8]) -> Verdict {
        let s = Scenario::from_toml(SCENARIO).expect("valid");
        let mut env = Env::new(&s, 1).expect("valid");
        let sealed = [&crc32fast::hash(input).to_le_bytes()[..], input].concat();
        if let Err(e) = env.restore(&sealed) {
            return rejected(e);
        }
        if env.time() > s.episode_length {
            return Verdict::Wrong(format!(
                "restored {} steps into an episode of {}",
                env.time(),
                s.episode_length
            ));
        }
        let n = env.world().agents().len();
        for _ in 0..3 {
            if let Err(e) = env.step(&vec![[1.0, -1.0]; n]) {
                return Verdict::Wrong(format!("a restored env cannot step: {e}"));
            }
        }
        let half = swarm_bench::sim::world::ARENA_HALF;
        if env.world().agents().iter().any(|a| !(a.pose.x.abs() <= half && a.pose.y.abs() <= half))
        {
            return Verdict::Wrong("a restored env has agents outside the arena".into());
        }
        Verdict::Accepted
    }
}
