//! Running an experiment's runs: each in its own folder with a lock and its metadata, finished
//! ones skipped, interrupted ones resumed from their checkpoint, several at once with `jobs`.
//!
//! A run folder ([`RunDir`]) holds, besides the training files of [`Trainer::run_in`],
//! `metadata.json`
//! (the experiment, the run, its config and every session that worked on it: crate version,
//! commit, instruction set, threads) and, once the run is finished, `eval.json` (the trained
//! policy against the random one on the same episodes). Results do not depend on `jobs`: each
//! run is deterministic whatever its thread count.

use super::file::{Experiment, RunSpec, Shard};
use super::ExperimentError;
use crate::store::write_atomic;
use crate::train::{compare, Comparison, Criterion, RunDir, RunOptions, Trainer};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// One process's work on a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Session {
    /// swarm-bench's version.
    pub crate_version: String,
    /// The git commit it was built from (`unknown` outside a checkout).
    pub commit: String,
    /// The instruction set dme's kernels use on this CPU.
    pub instruction_set: String,
    /// rayon threads of the run.
    pub threads: usize,
    /// Start, seconds since the Unix epoch.
    pub started: u64,
}

impl Session {
    fn now(threads: usize) -> Session {
        Session {
            crate_version: env!("CARGO_PKG_VERSION").into(),
            commit: env!("SWARM_BENCH_COMMIT").into(),
            instruction_set: dme::instruction_set().into(),
            threads,
            started: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        }
    }
}

/// A run folder's `metadata.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    /// The experiment's name.
    pub experiment: String,
    /// The policy's name.
    pub policy: String,
    /// The training seed.
    pub seed: u64,
    /// The run's config (TOML), as the experiment made it.
    pub config: String,
    /// Every process that worked on the run, in order.
    pub sessions: Vec<Session>,
}

/// Where a run stands.
#[derive(Clone, Debug, PartialEq)]
pub enum RunState {
    /// No folder yet.
    NotStarted,
    /// Trained for this many iterations (0: started, no checkpoint yet).
    Partial(usize),
    /// Trained to the end, not yet evaluated.
    Trained,
    /// Finished and evaluated.
    Done(Box<Comparison>),
    /// Evaluated, but not as the experiment now asks (other `[eval]` settings, or another
    /// iteration's policy): `experiment run` evaluates it again, `report` does not count it.
    Stale {
        /// What differs.
        reason: String,
        /// Where the training stands ([`RunState::Trained`] or [`RunState::Partial`]).
        training: Box<RunState>,
    },
}

fn read_metadata(dir: &RunDir) -> Result<Option<Metadata>, ExperimentError> {
    let p = dir.file(RunDir::METADATA);
    match std::fs::read(&p) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| ExperimentError::content(&p, format!("damaged: {e}"))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(ExperimentError::io(&p, e)),
    }
}

/// Checks that `spec.dir` is this experiment's run (or empty) and says where it stands.
pub fn inspect(experiment: &Experiment, spec: &RunSpec) -> Result<RunState, ExperimentError> {
    let dir = &spec.dir;
    let foreign = |reason: String| ExperimentError::ForeignRun {
        path: dir.path().display().to_string(),
        reason,
    };
    let Some(meta) = read_metadata(dir)? else {
        if let Some(f) = dir.run_file() {
            return Err(foreign(format!(
                "it holds {f} but no {}: not a run of an experiment",
                RunDir::METADATA
            )));
        }
        return Ok(RunState::NotStarted);
    };
    if meta.experiment != experiment.params.name
        || meta.policy != spec.policy
        || meta.seed != spec.seed
    {
        return Err(foreign(format!(
            "it is run {} seed {} of experiment {:?}, not {} seed {} of {:?}",
            meta.policy, meta.seed, meta.experiment, spec.policy, spec.seed, experiment.params.name
        )));
    }
    if meta.config != spec.config.to_toml() {
        return Err(foreign(
            "its config differs from what the experiment file now gives this run (delete the \
                folder to start it anew)"
                .into(),
        ));
    }
    let eval = dir.file(RunDir::EVAL);
    if eval.exists() {
        let bytes = std::fs::read(&eval).map_err(|e| ExperimentError::io(&eval, e))?;
        let c: Comparison = serde_json::from_slice(&bytes)
            .map_err(|e| ExperimentError::content(&eval, format!("damaged: {e}")))?;
        // a current evaluation is all a finished run needs: its checkpoint may be gone, or of
        // an older format
        return Ok(match staleness(experiment, spec, &c) {
            None => RunState::Done(Box::new(c)),
            Some(reason) => RunState::Stale { reason, training: Box::new(training_state(spec)?) },
        });
    }
    training_state(spec)
}

/// Where a run's training stands, from its checkpoint and its final files (a stopped run writes
/// final files too, and a crash after the last checkpoint can leave older ones behind: each
/// says its iteration). Trained when the final files are of the checkpoint's iteration, the
/// last one; or, with no checkpoint (kept results), when they are of the last iteration.
fn training_state(spec: &RunSpec) -> Result<RunState, ExperimentError> {
    let last = spec.config.iterations();
    let files = spec.dir.policies()?;
    let checkpoint = files.checkpoint.map(|(it, _)| it);
    let final_file = files.final_file.map(|(_, it)| it);
    Ok(match (checkpoint, final_file) {
        (Some(done), Some(Some(it))) if done >= last && it == done => RunState::Trained,
        // final files of swarm-bench 0.2 do not say their iteration: the checkpoint's policy is
        // the one evaluated (RunDir::load)
        (Some(done), Some(None)) if done >= last => RunState::Trained,
        (None, Some(Some(it))) if it >= last => RunState::Trained,
        (done, _) => RunState::Partial(done.unwrap_or(0)),
    })
}

/// Why an `eval.json` is not the evaluation the experiment asks for, if it is not.
fn staleness(experiment: &Experiment, spec: &RunSpec, c: &Comparison) -> Option<String> {
    let want = &experiment.params.eval;
    if (c.episodes, c.seed) != (want.episodes, want.seed) {
        return Some(format!(
            "evaluated on {} episodes of seed {}, the experiment asks for {} of seed {}",
            c.episodes, c.seed, want.episodes, want.seed
        ));
    }
    for (who, r) in [("trained", &c.trained), ("random", &c.random)] {
        if r.returns.len() != c.episodes {
            return Some(format!(
                "its {who} returns are {} for {} episodes",
                r.returns.len(),
                c.episodes
            ));
        }
        if let Some(x) =
            r.returns.iter().chain([&r.mean_return, &r.std_return]).find(|x| !x.is_finite())
        {
            return Some(format!("its {who} returns hold {x}"));
        }
    }
    let task = spec.config.scenario().map(|s| s.task);
    let (judged, wanted) = (Criterion::of(c.task), Criterion::of(task));
    match c.iteration {
        Some(it) if it != spec.config.iterations() => Some(format!(
            "evaluated the policy of iteration {it}, the run trains for {}",
            spec.config.iterations()
        )),
        // an evaluation that does not say its task was judged by the pair distance
        _ if judged != wanted => Some(format!(
            "a {} run evaluated by the {} criterion",
            task.map_or("task-less".to_string(), |t| format!("{t:?}").to_lowercase()),
            judged.name()
        )),
        _ => None,
    }
}

/// Options of [`run_experiment`].
pub struct ExperimentOptions<'a> {
    /// The runs to do.
    pub shard: Shard,
    /// Runs at once (the threads are shared among them).
    pub jobs: usize,
    /// Set (for example by a SIGINT handler) to checkpoint the runs in progress and stop.
    pub stop: Option<&'a AtomicBool>,
    /// Print a line per checkpoint as well as per run.
    pub verbose: bool,
}

/// What [`run_experiment`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExperimentSummary {
    /// Runs of the shard.
    pub runs: usize,
    /// Already finished before.
    pub skipped: usize,
    /// Finished now.
    pub finished: usize,
    /// Stopped by the stop flag.
    pub interrupted: bool,
}

/// Runs (or resumes) every run of the shard that is not finished, `jobs` at a time.
pub fn run_experiment(
    experiment: &Experiment,
    options: ExperimentOptions<'_>,
) -> Result<ExperimentSummary, ExperimentError> {
    if options.jobs == 0 {
        return Err(ExperimentError::Invalid {
            key: "jobs".into(),
            reason: "must be at least 1".into(),
        });
    }
    let mine: Vec<&RunSpec> =
        experiment.runs.iter().filter(|r| options.shard.contains(r.index)).collect();
    // every folder is checked before any work starts: a foreign one stops the whole shard
    let mut todo = Vec::new();
    let mut summary = ExperimentSummary { runs: mine.len(), ..Default::default() };
    for spec in &mine {
        match inspect(experiment, spec)? {
            RunState::Done(_) => summary.skipped += 1,
            _ => todo.push(*spec),
        }
    }
    eprintln!(
        "experiment {}: shard {}/{} has {} run{}, {} finished, {} to do ({} at a time)",
        experiment.params.name,
        options.shard.index,
        options.shard.count,
        summary.runs,
        if summary.runs == 1 { "" } else { "s" },
        summary.skipped,
        todo.len(),
        options.jobs
    );
    let threads = (rayon::current_num_threads() / options.jobs).max(1);
    let queue = Mutex::new(todo.into_iter());
    let outcome = Mutex::new((0usize, false, None::<ExperimentError>));
    // a run's label numbers it among all the experiment's runs, whichever shard runs it
    let total = experiment.runs.len();
    std::thread::scope(|scope| {
        for _ in 0..options.jobs.min(summary.runs - summary.skipped) {
            scope.spawn(|| {
                let pool = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
                    Ok(p) => p,
                    Err(e) => {
                        outcome
                            .lock()
                            .expect("no panics hold it")
                            .2
                            .get_or_insert(ExperimentError::Threads(e.to_string()));
                        return;
                    }
                };
                loop {
                    let failed = outcome.lock().expect("no panics hold it").2.is_some();
                    let stopped = options.stop.is_some_and(|s| s.load(Ordering::SeqCst));
                    let next = if failed || stopped {
                        None
                    } else {
                        queue.lock().expect("no panics hold it").next()
                    };
                    let Some(spec) = next else { break };
                    let result =
                        pool.install(|| run_one(experiment, spec, threads, &options, total));
                    let mut o = outcome.lock().expect("no panics hold it");
                    match result {
                        Ok(true) => o.0 += 1,
                        Ok(false) => o.1 = true,
                        Err(e) => {
                            o.2.get_or_insert(e);
                        }
                    }
                }
            });
        }
    });
    let (finished, interrupted, error) = outcome.into_inner().expect("no panics hold it");
    if let Some(e) = error {
        return Err(e);
    }
    summary.finished = finished;
    summary.interrupted = interrupted || options.stop.is_some_and(|s| s.load(Ordering::SeqCst));
    Ok(summary)
}

/// Trains (or resumes) and evaluates one run under its lock; false when stopped early.
fn run_one(
    experiment: &Experiment,
    spec: &RunSpec,
    threads: usize,
    options: &ExperimentOptions<'_>,
    total: usize,
) -> Result<bool, ExperimentError> {
    let dir = &spec.dir;
    std::fs::create_dir_all(dir.path()).map_err(|e| ExperimentError::io(dir.path(), e))?;
    let _lock = match dir.lock() {
        Ok(l) => l,
        Err(crate::train::TrainError::Locked { .. }) => {
            return Err(ExperimentError::Locked { path: dir.path().display().to_string() })
        }
        Err(e) => return Err(e.into()),
    };
    // inspected again under the lock: another process may have moved it on
    let state = match inspect(experiment, spec)? {
        RunState::Stale { reason, training } => {
            eprintln!(
                "[{}/{}] {} seed {}: {reason}: evaluating it again",
                spec.index + 1,
                total,
                spec.policy,
                spec.seed
            );
            *training
        }
        s => s,
    };
    let label = format!("[{}/{}] {} seed {}", spec.index + 1, total, spec.policy, spec.seed);
    if let RunState::Done(_) = state {
        return Ok(true);
    }
    let mut meta = read_metadata(dir)?.unwrap_or_else(|| Metadata {
        experiment: experiment.params.name.clone(),
        policy: spec.policy.clone(),
        seed: spec.seed,
        config: spec.config.to_toml(),
        sessions: Vec::new(),
    });
    meta.sessions.push(Session::now(threads));
    let meta_path = dir.file(RunDir::METADATA);
    write_atomic(
        &meta_path,
        serde_json::to_string_pretty(&meta).expect("metadata serialises").as_bytes(),
    )
    .map_err(|e| ExperimentError::io(&meta_path, e))?;
    let t = Instant::now();
    if !matches!(state, RunState::Trained) {
        let trainer = match state {
            RunState::Partial(done) if dir.checkpoint().is_ok() => {
                eprintln!("{label}: resuming at iteration {done} of {}", spec.config.iterations());
                Trainer::resume(dir, &[])?
            }
            _ => {
                eprintln!("{label}: starting ({} iterations)", spec.config.iterations());
                Trainer::new(spec.config.clone())?
            }
        };
        let s = trainer.run_in(
            dir,
            RunOptions {
                progress_bar: false,
                stop: options.stop,
                label: Some(&label),
                checkpoint_lines: options.verbose,
            },
        )?;
        if s.interrupted {
            eprintln!("{label}: stopped at iteration {}, checkpoint written", s.iterations);
            return Ok(false);
        }
    }
    let loaded = dir.load()?;
    if let Some(note) = &loaded.stale_final {
        eprintln!("{label}: {note}");
    }
    let mut c = compare(
        &loaded.config,
        &loaded.policy,
        experiment.params.eval.episodes,
        experiment.params.eval.seed,
    )?;
    c.iteration = loaded.iteration;
    c.write(dir.path())?;
    eprintln!("{label}: done in {:.0} s: {}", t.elapsed().as_secs_f64(), c.summary());
    Ok(true)
}

/// One line per run for `experiment status`: where it stands, and the counts.
pub fn status(experiment: &Experiment) -> Result<String, ExperimentError> {
    let mut lines = Vec::new();
    let (mut done, mut running) = (0, 0);
    let w = experiment.runs.iter().map(|r| r.policy.len()).max().unwrap_or(0).max(20);
    for spec in &experiment.runs {
        // one unreadable run folder is reported on its line, not instead of the table
        let state = match inspect(experiment, spec) {
            Ok(s) => s,
            Err(e) => {
                lines.push(format!(
                    "{:>4}  {:<w$} seed {:<5} {e}",
                    spec.index, spec.policy, spec.seed
                ));
                continue;
            }
        };
        let what = match &state {
            RunState::NotStarted => "not started".to_string(),
            RunState::Partial(k) => format!("iteration {k} of {}", spec.config.iterations()),
            RunState::Trained => "trained, not evaluated".into(),
            RunState::Stale { reason, .. } => {
                format!("stale evaluation ({reason}): `experiment run` evaluates it again")
            }
            RunState::Done(c) => {
                done += 1;
                format!("done: {}", c.summary())
            }
        };
        let live = !matches!(state, RunState::Done(_)) && spec.dir.is_locked();
        running += usize::from(live);
        lines.push(format!(
            "{:>4}  {:<w$} seed {:<5} {}{}",
            spec.index,
            spec.policy,
            spec.seed,
            what,
            if live { " (running)" } else { "" }
        ));
    }
    lines.push(format!(
        "{done} of {} runs done, {running} running; runs go into {}",
        experiment.runs.len(),
        experiment.out.display()
    ));
    Ok(lines.join("\n"))
}
