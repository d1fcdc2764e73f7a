//! Every fuzz target, and their CI budgets.

pub mod bytes;
pub mod dme;
pub mod pointcloud;
pub mod swarm;

use super::Target;

/// Every target with its CI budget (inputs per `cargo test`): 10,000 for parsers and the set-batch
/// and pooling APIs, 1,000 for checkpoints and 300 for the CLI (each input trains or starts a
/// process).
pub fn all() -> Vec<(&'static dyn Target, usize)> {
    vec![
        (&dme::Spec, 10_000),
        (&dme::Safetensors, 10_000),
        (&dme::SetBatches, 10_000),
        (&dme::Pool, 10_000),
        (&dme::Derivatives, 10_000),
        (&swarm::ScenarioFile, 10_000),
        (&swarm::TrainConfigFile, 10_000),
        (&swarm::ExperimentFile, 10_000),
        (&swarm::PolicyFile, 10_000),
        (&swarm::Log, 10_000),
        (&swarm::EvalJson, 10_000),
        (&swarm::EnvSnapshot, 10_000),
        (&pointcloud::OffFile, 10_000),
        (&pointcloud::PlyFile, 10_000),
        (&pointcloud::CloudCache, 10_000),
        (&swarm::Checkpoint, 1000),
        (&swarm::ExperimentFolder, 1000),
        (&swarm::Cli, 300),
    ]
}
