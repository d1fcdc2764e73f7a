//! A SLURM job-array script for an experiment: one array task per shard, each running
//! `experiment run FILE --shard $SLURM_ARRAY_TASK_ID/N` with rayon on the task's CPUs. Finished
//! runs are skipped and interrupted ones resume, so the array can simply be submitted again
//! after a time limit.

use super::file::Experiment;
use std::path::Path;

/// Settings of the generated script.
#[derive(Clone, Debug, PartialEq)]
pub struct SlurmOptions {
    /// Array tasks (shards). Default: one per run.
    pub shards: usize,
    /// `--cpus-per-task`, used as rayon's thread count. Default 2.
    pub cpus_per_task: usize,
    /// `--time` of each task, like `04:00:00`.
    pub time: String,
    /// The swarm-bench binary the tasks run (absolute), or `None`: the release build of the
    /// repository the tasks run in, `target/release/swarm-bench`.
    pub binary: Option<String>,
    /// The folder the tasks run in (absolute; the experiment's paths are relative to it), or
    /// `None`: the folder `sbatch` was called in (`$SLURM_SUBMIT_DIR`), so that a script kept in
    /// a repository works in any clone of it.
    pub workdir: Option<String>,
}

impl SlurmOptions {
    /// Options whose tasks run this process's binary in the current folder, or with `portable`
    /// the release build of whichever clone `sbatch` is called in.
    pub fn here(
        shards: usize,
        cpus_per_task: usize,
        time: String,
        portable: bool,
    ) -> std::io::Result<SlurmOptions> {
        let abs = |p: &Path| std::path::absolute(p).map(|p| p.display().to_string());
        let (binary, workdir) = if portable {
            (None, None)
        } else {
            (
                Some(abs(&std::env::current_exe()?)?),
                Some(abs(Path::new("."))?.trim_end_matches("/.").to_string()),
            )
        };
        Ok(SlurmOptions { shards, cpus_per_task, time, binary, workdir })
    }
}

/// The release build a portable script runs, relative to the repository.
pub const RELEASE_BINARY: &str = "target/release/swarm-bench";

fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The script's text.
pub fn slurm_script(experiment: &Experiment, file: &Path, o: &SlurmOptions) -> String {
    let name = &experiment.params.name;
    let file_plain = file.display().to_string();
    let file = quote(&file_plain);
    let script_name = format!("{name}.slurm");
    format!(
        r#"#!/bin/bash
# SLURM job array for experiment {name}: {runs} runs in {n} shards.
#   sbatch {script_name}            submit (again after a time limit: finished runs are skipped)
#   swarm-bench experiment status {file_plain}
#   swarm-bench experiment report {file_plain}
#SBATCH --job-name={name}
#SBATCH --array=0-{last}
#SBATCH --cpus-per-task={cpus}
#SBATCH --time={time}
#SBATCH --output=slurm-{name}-%a.out
set -euo pipefail
: "${{SLURM_ARRAY_TASK_ID:?run this script with sbatch, or set SLURM_ARRAY_TASK_ID to 0..{last}}}"
cd {workdir}
{check}export RAYON_NUM_THREADS="${{SLURM_CPUS_PER_TASK:-{cpus}}}"
exec "${{SWARM_BENCH:-{binary}}}" experiment run {file} --shard "$SLURM_ARRAY_TASK_ID/{n}"
"#,
        runs = experiment.runs.len(),
        n = o.shards,
        last = o.shards - 1,
        cpus = o.cpus_per_task,
        time = o.time,
        workdir =
            o.workdir.as_deref().map_or_else(|| "\"${SLURM_SUBMIT_DIR:-.}\"".to_string(), quote),
        check = match &o.binary {
            Some(_) => String::new(),
            None => format!(
                "[ -x \"${{SWARM_BENCH:-{RELEASE_BINARY}}}\" ] || {{ echo \"build it first: cargo \
                    build --release --bin swarm-bench (in $PWD)\" >&2; exit 1; }}\n"
            ),
        },
        binary = o.binary.as_deref().unwrap_or(RELEASE_BINARY).replace('"', "\\\""),
    )
}
