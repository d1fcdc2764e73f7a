//! `swarm_bench._native`: swarm-bench's Kilobot world and run policies for Python. The vector env
//! (`vec_env::VecEnv`) steps every world in Rust, in parallel, with the GIL released, and hands
//! over numpy arrays in one of three observation layouts (`layout`); a `policy::Policy` acts
//! with a trained run's mean action on the sets layout. The framework adapters (Gymnasium,
//! PettingZoo) are plain Python over these two classes (`swarm_bench/`).

mod error;
mod judge;
mod layout;
mod policy;
mod source;
mod vec_env;

use pyo3::prelude::*;

/// The seed of world `index` when the env is seeded by `base` (SplitMix64), as the trainer
/// and `swarm-bench eval` seed theirs.
#[pyfunction]
fn derive_seed(base: u64, index: u64) -> u64 {
    swarm_bench::sim::env::derive_seed(base, index)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<vec_env::VecEnv>()?;
    m.add_class::<policy::Policy>()?;
    m.add("SwarmBenchError", m.py().get_type::<error::SwarmBenchError>())?;
    m.add("MAX_OBSERVATION_FLOATS", layout::MAX_OBSERVATION_FLOATS)?;
    m.add("MAX_ENVS", vec_env::MAX_ENVS)?;
    m.add("TASKS", source::TASKS.to_vec())?;
    m.add("EVAL_SEED", swarm_bench::train::EVAL_SEED)?;
    m.add_function(wrap_pyfunction!(derive_seed, m)?)?;
    m.add_function(wrap_pyfunction!(judge::judge, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
