//! The project's judgement of a policy evaluated from Python: `train::Criterion`, the one place
//! that decides *learned* and *assembled*, applied to two evaluations written as `eval.json`
//! writes them, so that a peer's learner is judged exactly as `swarm-bench eval` judges ours.

use crate::error::value_error;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use swarm_bench::sim::task::Task;
use swarm_bench::train::{Criterion, EvalReport};

fn report(arg: &str, json: &str) -> PyResult<EvalReport> {
    serde_json::from_str(json).map_err(|e| value_error(arg, format!("not an evaluation: {e}")))
}

/// Judges `trained` against `random` (each the JSON of an evaluation: `mean_return`,
/// `std_return`, `returns`, `mean_final_pair_distance`, `agents`, `objects`, `policy`, as an
/// `eval.json`'s `trained` and `random` hold them) for `task` (`push`, `assemble`, ...):
/// `{"learned": ..., "assembled": ..., "distance_ratio": ...}` (`None` where the task's
/// criterion does not judge by it).
#[pyfunction]
pub fn judge<'py>(
    py: Python<'py>,
    task: &str,
    trained: &str,
    random: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let task: Task = serde_json::from_value(serde_json::Value::String(task.into()))
        .map_err(|_| value_error("task", format!("{task:?} is not a task")))?;
    let verdict =
        Criterion::of(Some(task)).judge(&report("trained", trained)?, &report("random", random)?);
    let d = PyDict::new(py);
    d.set_item("learned", verdict.learned)?;
    d.set_item("assembled", verdict.assembled)?;
    d.set_item("distance_ratio", verdict.distance_ratio)?;
    Ok(d)
}
