//! What a `scenario` argument names, resolved with the CLI's own parsers (so the keys and the
//! errors are the CLI's): a task name (`push`, `assemble`, `segregate`, `move_to_center`), a run
//! folder (its `config.toml`'s scenario), a scenario or training config file, or the TOML text
//! of either. A TOML text with a top-level `task` key is a scenario, any other a training config.

use crate::error::value_error;
use pyo3::prelude::*;
use swarm_bench::sim::scenario::Scenario;
use swarm_bench::sim::task::Task;
use swarm_bench::train::{RunDir, TrainConfig};

/// The task names a `scenario` argument may be.
pub const TASKS: [&str; 4] = ["push", "assemble", "segregate", "move_to_center"];

/// The largest config file read (a scenario or training config is a few kilobytes).
const MAX_FILE_BYTES: u64 = 1 << 20;

/// A resolved `scenario` argument: the scenario, and the training config it came from when it
/// came from one (a run folder's or a config file's).
pub struct Resolved {
    pub scenario: Scenario,
    pub config: Option<TrainConfig>,
}

/// The scenarios of the task names: the quick configs' (built into the package), and
/// `move_to_center` on the assembly scenario.
fn builtin(task: &str) -> Option<&'static str> {
    match task {
        "push" => Some(include_str!("../../configs/push-quick.toml")),
        "assemble" | "move_to_center" => Some(include_str!("../../configs/assembly-quick.toml")),
        "segregate" => Some(include_str!("../../configs/segregation-quick.toml")),
        _ => None,
    }
}

fn from_config(config: TrainConfig, arg: &str) -> PyResult<Resolved> {
    let scenario = config.scenario().cloned().ok_or_else(|| {
        value_error(arg, "this training config has no Kilobot scenario ([env.scenario])")
    })?;
    Ok(Resolved { scenario, config: Some(config) })
}

/// Parses TOML text: a scenario when it has a top-level `task`, else a training config.
fn from_text(text: &str, arg: &str) -> PyResult<Resolved> {
    let table: toml::Table = toml::from_str(text).map_err(|e| value_error(arg, e))?;
    if table.contains_key("task") {
        let scenario = Scenario::from_toml(text).map_err(|e| value_error(arg, e))?;
        return Ok(Resolved { scenario, config: None });
    }
    from_config(TrainConfig::from_toml(text, &[]).map_err(|e| value_error(arg, e))?, arg)
}

/// Reads a config file of at most [`MAX_FILE_BYTES`].
fn read_file(path: &std::path::Path, arg: &str) -> PyResult<String> {
    use std::io::Read;
    let file = std::fs::File::open(path)
        .map_err(|e| value_error(arg, format!("cannot open {}: {e}", path.display())))?;
    let mut text = String::new();
    file.take(MAX_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| value_error(arg, format!("cannot read {}: {e}", path.display())))?;
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(value_error(
            arg,
            format!("{} is larger than {MAX_FILE_BYTES} bytes: not a config", path.display()),
        ));
    }
    Ok(text)
}

/// Resolves a `scenario` argument.
pub fn resolve(spec: &str, arg: &str) -> PyResult<Resolved> {
    if let Some(text) = builtin(spec) {
        let mut r = from_text(text, arg)?;
        if spec == "move_to_center" {
            r.scenario.task = Task::MoveToCenter;
            r.config = None;
        }
        return Ok(r);
    }
    let path = std::path::Path::new(spec);
    if !spec.contains('\n') && path.is_dir() {
        let config = RunDir::new(path).read_config().map_err(|e| value_error(arg, e))?;
        return from_config(config, arg);
    }
    if !spec.contains('\n') && path.is_file() {
        return from_text(&read_file(path, arg)?, arg);
    }
    if spec.contains('=') {
        return from_text(spec, arg);
    }
    Err(value_error(
        arg,
        format!(
            "{spec:?} is not a task name ({}), a run folder, a config file or TOML text",
            TASKS.join(", ")
        ),
    ))
}

/// A scenario with `[sensing]` keys replaced by `sensing`'s (each checked by the scenario's own
/// parser, which names an unknown key).
pub fn with_sensing(
    scenario: &Scenario,
    sensing: &Bound<'_, pyo3::types::PyDict>,
) -> PyResult<Scenario> {
    let arg = "sensing";
    let mut table = toml::Table::try_from(scenario).map_err(|e| value_error(arg, e))?;
    let mut s = match table.remove("sensing") {
        Some(toml::Value::Table(t)) => t,
        _ => toml::Table::new(),
    };
    for (k, v) in sensing.iter() {
        let key: String =
            k.extract().map_err(|_| crate::error::type_error(arg, "keys must be str"))?;
        let value = if let Ok(b) = v.cast::<pyo3::types::PyBool>() {
            toml::Value::Boolean(b.is_true())
        } else if let Ok(x) = v.extract::<f64>() {
            // every numeric sensing key is a float: an int given for one is its value
            toml::Value::Float(x)
        } else if let Ok(t) = v.extract::<String>() {
            toml::Value::String(t)
        } else {
            return Err(crate::error::type_error(
                &format!("sensing[{key:?}]"),
                "must be a number, a bool or a str",
            ));
        };
        s.insert(key, value);
    }
    table.insert("sensing".into(), toml::Value::Table(s));
    let text = toml::to_string(&table).map_err(|e| value_error(arg, e))?;
    Scenario::from_toml(&text).map_err(|e| value_error(arg, e))
}
