//! Every fuzz target, and their CI budgets.

pub mod bytes;
pub mod dme;
pub mod swarm;

use super::Target;

/// Every target with its CI budget (inputs per `cargo test`): 2,000 for parsers and the set-batch
/// and pooling APIs, 100 for checkpoints and the CLI (each input trains or starts a process).
pub fn all() -> Vec<(&'static dyn Target, usize)> {
    vec![
        (&dme::Spec, 2000),
        (&dme::Safetensors, 2000),
        (&dme::SetBatches, 2000),
        (&dme::Pool, 2000),
        (&swarm::ScenarioFile, 2000),
        (&swarm::TrainConfigFile, 2000),
        (&swarm::ExperimentFile, 2000),
        (&swarm::PolicyFile, 2000),
        (&swarm::Log, 2000),
        (&swarm::EvalJson, 2000),
        (&swarm::Checkpoint, 300),
        (&swarm::Cli, 100),
    ]
}

/// The target named `name`.
pub fn by_name(name: &str) -> Option<&'static dyn Target> {
    all().into_iter().map(|(t, _)| t).find(|t| t.name() == name)
}
