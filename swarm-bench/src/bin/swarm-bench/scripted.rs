//! What `rollout`, `render` and `bench-env` share: a scenario file (or the reference one) and
//! the scripted policies.

use clap::ValueEnum;
use std::path::PathBuf;
use swarm_bench::sim::scenario::Scenario;
use swarm_bench::sim::scripted::ScriptedPolicy;

const REFERENCE: &str = include_str!("../../../../configs/reference.toml");

/// The scripted policies, as `--policy` names them.
#[derive(Clone, Copy, ValueEnum)]
pub enum PolicyName {
    /// Uniform random actions in [-1, 1]^2.
    Random,
    /// The same action for every agent at every step (see --action).
    Constant,
}

impl PolicyName {
    /// The policy, with `action` for the constant one.
    pub fn with(self, action: [f32; 2]) -> ScriptedPolicy {
        match self {
            PolicyName::Random => ScriptedPolicy::Random,
            PolicyName::Constant => ScriptedPolicy::Constant(action),
        }
    }
}

/// `--action a0,a1`, each in [-1, 1].
pub fn parse_action(s: &str) -> Result<[f32; 2], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>().map_err(|_| format!("{x:?} is not a number")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [a, b] if a.abs() <= 1.0 && b.abs() <= 1.0 => Ok([*a, *b]),
        _ => Err("expected two numbers in [-1, 1], like 1,0".into()),
    }
}

/// The scenario in `path`, or the reference scenario (`configs/reference.toml`).
pub fn load_scenario(path: &Option<PathBuf>) -> Result<Scenario, Box<dyn std::error::Error>> {
    let text = match path {
        Some(p) => {
            std::fs::read_to_string(p).map_err(|e| format!("cannot read {}: {e}", p.display()))?
        }
        None => REFERENCE.to_string(),
    };
    Ok(Scenario::from_toml(&text)?)
}
