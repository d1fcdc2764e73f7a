//! The `swarm-bench` command line: TRPO training, evaluation and rendering of trained
//! policies, scripted roll-outs, env benchmarks, and point-cloud shape data.

use clap::{Parser, Subcommand, ValueEnum};
use rand::SeedableRng;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use swarm_bench::sim::bench::random_actions;
use swarm_bench::sim::env::Env;
use swarm_bench::sim::scenario::Scenario;
use swarm_bench::sim::trace::write_rollout;
use swarm_bench::train::{
    compare, evaluate, load_run, run, with_counts, EvalPolicy, LoadedRun, RunOptions, SwarmActor, TrainConfig, Trainer,
};

// Training allocates and frees batch-sized buffers every iteration; glibc hands large ones back
// to the OS and then pays for fresh zeroed pages (about 10 % of an iteration in a profile).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

extern "C" {
    fn mi_option_set(option: std::ffi::c_int, value: std::ffi::c_long);
}
/// `mi_option_purge_delay` in mimalloc.h (the same index in its v2 and v3).
const MI_OPTION_PURGE_DELAY: std::ffi::c_int = 15;

/// mimalloc too returns freed pages to the OS after 10 ms, and an iteration's next batch then
/// faults in fresh (huge) pages that the kernel zeroes: 7 % of an iteration in a profile, and
/// 5-10 % of its time. A training process's memory peaks every iteration anyway, so it keeps
/// what it has.
fn keep_freed_pages() {
    // SAFETY: called first in main, before any other thread exists (the function is not
    // thread safe); the option is an int of mimalloc's enum and -1 a documented value.
    unsafe { mi_option_set(MI_OPTION_PURGE_DELAY, -1) }
}

const REFERENCE: &str = include_str!("../../configs/reference.toml");

#[derive(Parser)]
#[command(name = "swarm-bench", version, about = "Kilobot swarm world, tasks and benchmarks")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum Policy {
    /// Uniform random actions in [-1, 1]^2.
    Random,
    /// The same action for every agent at every step (see --action).
    Constant,
}

#[derive(Subcommand)]
enum Command {
    /// Trains a policy with TRPO: progress bar, `log.csv`, checkpoints and the final
    /// `policy.safetensors` in the output folder. Ctrl-C checkpoints and stops cleanly.
    Train {
        /// Training config (TOML; see configs/).
        #[arg(long, required_unless_present = "resume")]
        config: Option<PathBuf>,
        /// Override a config key, like `--set trpo.max_kl=0.02` or `--set iterations=10`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output folder (a new run).
        #[arg(long, required_unless_present = "resume", conflicts_with = "resume")]
        out: Option<PathBuf>,
        /// Continue the run in this folder from its checkpoint, bit for bit.
        #[arg(long, conflicts_with = "config")]
        resume: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Episodes of the final evaluation against the random policy (0: none).
        #[arg(long, default_value_t = 20)]
        eval_episodes: usize,
    },
    /// Draws one column of runs' logs against the iteration as an SVG (learning curves).
    Plot {
        /// Run folders (one line each, labelled by the folder's name).
        #[arg(long = "run", required = true)]
        runs: Vec<PathBuf>,
        /// The log column.
        #[arg(long, default_value = "return_mean")]
        column: String,
        /// A horizontal reference line at this value (for example a random policy's).
        #[arg(long, allow_negative_numbers = true)]
        baseline: Option<f64>,
        /// Its legend.
        #[arg(long, default_value = "random policy")]
        baseline_label: String,
        /// Title.
        #[arg(long, default_value = "")]
        title: String,
        /// Output SVG.
        #[arg(long)]
        out: PathBuf,
    },
    /// Evaluates a run's policy deterministically (its mean action); prints JSON with
    /// `mean_return`.
    Eval {
        /// The run folder.
        #[arg(long)]
        run: PathBuf,
        /// Agents per episode (swarm; DME policies take any count).
        #[arg(long)]
        agents: Option<usize>,
        /// Objects per episode (swarm, one object group).
        #[arg(long)]
        objects: Option<usize>,
        /// Episodes.
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// Seed of the evaluation episodes.
        #[arg(long, default_value_t = 1000)]
        seed: u64,
        /// Uniform random actions instead of the policy (the baseline to beat).
        #[arg(long)]
        random: bool,
    },
    /// Runs a scripted policy and writes a CSV trace: one row per body and env step with the
    /// pose the step starts from and the reward it earns.
    Rollout {
        /// Scenario file (TOML); the reference scenario when omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// The scripted policy.
        #[arg(long, value_enum, default_value = "random")]
        policy: Policy,
        /// The constant policy's action, `a0,a1` in [-1, 1].
        #[arg(long, default_value = "1,0", value_parser = parse_action)]
        action: [f32; 2],
        /// Env steps.
        #[arg(long, default_value_t = 512)]
        steps: usize,
        /// Seed of the env and of the random policy (default: the scenario's seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
    },
    /// Renders an episode of a scripted policy as an animated GIF (and PNG frames), in the
    /// style of the paper's figures.
    Render {
        /// Scenario file (TOML); the reference scenario when omitted.
        #[arg(long, conflicts_with = "run")]
        scenario: Option<PathBuf>,
        /// Render a trained run's policy (its mean action) in its scenario instead.
        #[arg(long, conflicts_with_all = ["policy", "action"])]
        run: Option<PathBuf>,
        /// The scripted policy.
        #[arg(long, value_enum, default_value = "random")]
        policy: Policy,
        /// The constant policy's action, `a0,a1` in [-1, 1].
        #[arg(long, default_value = "1,0.3", value_parser = parse_action)]
        action: [f32; 2],
        /// Env steps (default: one episode).
        #[arg(long)]
        steps: Option<usize>,
        /// Draw a frame every this many env steps.
        #[arg(long, default_value_t = 4)]
        every: usize,
        /// Image side in pixels.
        #[arg(long, default_value_t = 400)]
        size: usize,
        /// Seed of the env and of the random policy (default: the scenario's seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Output GIF.
        #[arg(long)]
        out: PathBuf,
        /// Also write numbered PNG frames into this folder.
        #[arg(long)]
        frames: Option<PathBuf>,
    },
    /// Experiments: policies x seeds from one TOML file, sharded, resumable, reported.
    #[command(subcommand)]
    Experiment(ExperimentCommand),
    /// Point-cloud data: synthetic shape datasets and mesh files.
    #[command(subcommand)]
    Shapes(ShapesCommand),
    /// Measures env steps per second (random actions, observations and reward every step) for
    /// one env on one core and for the vectorised env on all cores; prints JSON.
    BenchEnv {
        /// Scenario file; the reference case when omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Env steps per env.
        #[arg(long, default_value_t = 4096)]
        steps: usize,
        /// Envs of the vectorised run.
        #[arg(long, default_value_t = 64)]
        envs: usize,
        /// Override the number of agents (fixed count).
        #[arg(long)]
        agents: Option<usize>,
    },
}

#[derive(Subcommand)]
enum ShapesCommand {
    /// Writes the eight synthetic shape classes as a ModelNet-style folder:
    /// OUT/CLASS/train/*.off and OUT/CLASS/test/*.off, every fourth file a PLY.
    Write {
        /// The folder.
        #[arg(long)]
        out: PathBuf,
        /// Training shapes per class.
        #[arg(long, default_value_t = 100)]
        train: usize,
        /// Test shapes per class.
        #[arg(long, default_value_t = 20)]
        test: usize,
        /// Seed of the shapes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Segments around the axis of the round shapes.
        #[arg(long, default_value_t = 48)]
        resolution: usize,
    },
    /// Reads mesh files (.off, .ply) and prints their vertices, faces, triangles after fan
    /// triangulation, skipped degenerate faces and surface area, one JSON object per file.
    Info {
        /// The files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

fn shapes(cmd: ShapesCommand) -> Result<(), Box<dyn std::error::Error>> {
    use swarm_bench::pointcloud::{folder, read_mesh, CloudParams, Surface};
    match cmd {
        ShapesCommand::Write { out, train, test, seed, resolution } => {
            let sampler = CloudParams { resolution, ..CloudParams::default() }.check()?;
            let n = folder::write_synthetic(&out, &sampler, train, test, seed)?;
            eprintln!("wrote {n} mesh files to {}", out.display());
        }
        ShapesCommand::Info { files } => {
            for f in files {
                let mesh = read_mesh(&f)?;
                let s = Surface::new(&mesh, &f.display().to_string())?;
                let line = serde_json::json!({
                    "file": f.display().to_string(),
                    "vertices": mesh.vertices().len(),
                    "faces": mesh.faces().len(),
                    "triangles": s.triangles(),
                    "degenerate": s.degenerate(),
                    "area": s.area(),
                });
                print_out(&line.to_string())?;
            }
        }
    }
    Ok(())
}

#[derive(Subcommand)]
enum ExperimentCommand {
    /// Runs the experiment's runs (or one shard of them): finished runs are skipped, interrupted
    /// ones resume from their checkpoint. Ctrl-C checkpoints the runs in progress and stops.
    Run {
        /// The experiment file (TOML; see experiments/).
        file: PathBuf,
        /// Only shard I of N (0-based): the runs whose index is I modulo N.
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Runs at once; the threads are shared among them. Results do not depend on it.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// A line per checkpoint of every run, not only per run.
        #[arg(long)]
        verbose: bool,
    },
    /// Shows where every run stands.
    Status {
        /// The experiment file.
        file: PathBuf,
    },
    /// Gathers the run folders into results.csv, summary.md and learning curves (SVG).
    Report {
        /// The experiment file.
        file: PathBuf,
    },
    /// Evaluates the finished runs of the file's `[transfer]` policies over its grid of agent
    /// and object counts: transfer.csv, transfer.md and heat maps (SVG).
    Transfer {
        /// The experiment file.
        file: PathBuf,
    },
    /// Writes a SLURM job-array script: one array task per shard.
    Slurm {
        /// The experiment file.
        file: PathBuf,
        /// Array tasks (shards); default one per run.
        #[arg(long)]
        shards: Option<usize>,
        /// CPUs per task (rayon's threads).
        #[arg(long, default_value_t = 2)]
        cpus_per_task: usize,
        /// Time limit of each task.
        #[arg(long, default_value = "04:00:00")]
        time: String,
        /// The script to write (default: <experiment name>.slurm).
        #[arg(long)]
        out: Option<PathBuf>,
        /// A script for any clone of the repository: it runs in the folder sbatch is called in,
        /// with that clone's release build, instead of this folder and this binary.
        #[arg(long)]
        portable: bool,
    },
}

fn experiment(cmd: ExperimentCommand) -> Result<Outcome, Box<dyn std::error::Error>> {
    use swarm_bench::experiment::{self as exp, Experiment, ExperimentOptions, Shard};
    match cmd {
        ExperimentCommand::Run { file, shard, jobs, verbose } => {
            let e = Experiment::load(&file)?;
            let shard = shard.as_deref().map(Shard::parse).transpose()?.unwrap_or(Shard::ALL);
            set_stop_handler()?;
            let s = exp::run_experiment(&e, ExperimentOptions { shard, jobs, stop: Some(&STOP), verbose })?;
            eprintln!(
                "shard {}/{}: {} runs, {} finished now, {} before{}",
                shard.index,
                shard.count,
                s.runs,
                s.finished,
                s.skipped,
                if s.interrupted { "; stopped, checkpoints written" } else { "" }
            );
            Ok(if s.interrupted { Outcome::Interrupted } else { Outcome::Done })
        }
        ExperimentCommand::Status { file } => {
            print_out(&exp::status(&Experiment::load(&file)?)?)?;
            Ok(Outcome::Done)
        }
        ExperimentCommand::Report { file } => {
            let (files, summary) = exp::report(&Experiment::load(&file)?)?;
            print_out(&summary)?;
            for f in files {
                eprintln!("wrote {}", f.display());
            }
            Ok(Outcome::Done)
        }
        ExperimentCommand::Transfer { file } => {
            let (files, summary) = exp::transfer(&Experiment::load(&file)?, &mut |line| eprintln!("{line}"))?;
            print_out(&summary)?;
            for f in files {
                eprintln!("wrote {}", f.display());
            }
            Ok(Outcome::Done)
        }
        ExperimentCommand::Slurm { file, shards, cpus_per_task, time, out, portable } => {
            let e = Experiment::load(&file)?;
            let shards = shards.unwrap_or(e.runs.len());
            if shards == 0 || cpus_per_task == 0 {
                return Err(Usage("--shards and --cpus-per-task must be at least 1".into()).into());
            }
            let abs = |p: &std::path::Path| std::path::absolute(p).map(|p| p.display().to_string());
            let o = exp::SlurmOptions {
                shards,
                cpus_per_task,
                time,
                binary: if portable { None } else { Some(abs(&std::env::current_exe()?)?) },
                workdir: if portable { None } else { Some(abs(std::path::Path::new("."))?.trim_end_matches("/.").to_string()) },
            };
            let out = out.unwrap_or_else(|| PathBuf::from(format!("{}.slurm", e.params.name)));
            swarm_bench::store::write_atomic(&out, exp::slurm_script(&e, &file, &o).as_bytes())
                .map_err(|err| format!("cannot write {}: {err}", out.display()))?;
            let from = if portable { " from the repository (after cargo build --release --bin swarm-bench)" } else { "" };
            eprintln!(
                "wrote {} ({} runs in {shards} array tasks); submit it{from} with: sbatch {}",
                out.display(),
                e.runs.len(),
                out.display()
            );
            Ok(Outcome::Done)
        }
    }
}

fn parse_action(s: &str) -> Result<[f32; 2], String> {
    let v: Vec<f32> =
        s.split(',').map(|x| x.trim().parse::<f32>().map_err(|_| format!("{x:?} is not a number"))).collect::<Result<_, _>>()?;
    match v.as_slice() {
        [a, b] if a.abs() <= 1.0 && b.abs() <= 1.0 => Ok([*a, *b]),
        _ => Err("expected two numbers in [-1, 1], like 1,0".into()),
    }
}

fn load(path: &Option<PathBuf>) -> Result<Scenario, Box<dyn std::error::Error>> {
    let text = match path {
        Some(p) => std::fs::read_to_string(p).map_err(|e| format!("cannot read {}: {e}", p.display()))?,
        None => REFERENCE.to_string(),
    };
    Ok(Scenario::from_toml(&text)?)
}

/// The scripted policies' actions for `n` agents (into a buffer that may hold old ones).
fn scripted_actions(policy: Policy, action: [f32; 2], n: usize, rng: &mut rand::rngs::StdRng, out: &mut Vec<[f32; 2]>) {
    match policy {
        Policy::Random => random_actions(n, rng, out),
        Policy::Constant => {
            out.clear();
            out.resize(n, action);
        }
    }
}

fn rollout(
    scenario: Scenario,
    policy: Policy,
    action: [f32; 2],
    steps: usize,
    seed: Option<u64>,
    out: PathBuf,
) -> Result<(), Box<dyn std::error::Error>> {
    let seed = seed.unwrap_or(scenario.seed);
    let mut env = Env::new(&scenario, seed)?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x5eed);
    let mut f = swarm_bench::store::AtomicFile::create(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let total = write_rollout(
        &mut env,
        steps,
        |env, actions| scripted_actions(policy, action, env.world().agents().len(), &mut rng, actions),
        &mut f,
    )?;
    f.commit().map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    eprintln!("wrote {steps} env steps to {} (return {total:.4})", out.display());
    Ok(())
}

#[allow(clippy::too_many_arguments, reason = "one argument per option of the render subcommand")]
fn render(
    scenario: Scenario,
    mut trained: Option<SwarmActor>,
    policy: Policy,
    action: [f32; 2],
    steps: Option<usize>,
    every: usize,
    size: usize,
    seed: Option<u64>,
    out: PathBuf,
    frames: Option<PathBuf>,
) -> Result<(), Box<dyn std::error::Error>> {
    let seed = seed.unwrap_or(scenario.seed);
    let steps = steps.unwrap_or(scenario.episode_length);
    let mut env = Env::new(&scenario, seed)?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x5eed);
    let mut failure = None;
    let mut hook = |e: &Env| -> Vec<[f32; 2]> {
        let n = e.world().agents().len();
        let mut a = Vec::new();
        match (&mut trained, policy) {
            (Some(actor), _) => match actor.act(e.world()) {
                Ok(x) => a = x,
                Err(err) => {
                    failure.get_or_insert(err.to_string());
                    a.resize(n, [0.0, 0.0]);
                }
            },
            (None, scripted) => scripted_actions(scripted, action, n, &mut rng, &mut a),
        }
        a
    };
    let s = swarm_bench::viz::render::render_episode(&mut env, &mut hook, steps, every, size, 8, &out, frames.as_deref())?;
    if let Some(f) = failure {
        return Err(format!("the policy failed: {f}").into());
    }
    eprintln!("wrote {} frames of {steps} env steps to {} (return {:.4})", s.frames, out.display(), s.total_reward);
    Ok(())
}

fn bench(scenario: Scenario, steps: usize, n_envs: usize) -> Result<(), Box<dyn std::error::Error>> {
    let r = swarm_bench::sim::bench::bench_env(&scenario, steps, n_envs)?;
    let json = serde_json::json!({
        "scenario": { "agents": r.agents, "objects": r.objects, "substeps": r.substeps },
        "single_env_one_core": { "env_steps_per_s": r.single_env_steps_per_s, "agent_steps_per_s": r.single_env_steps_per_s * r.agents as f64 },
        "vectorised": { "envs": r.envs, "threads": r.threads, "env_steps_per_s": r.vectorised_env_steps_per_s, "agent_steps_per_s": r.vectorised_env_steps_per_s * r.agents as f64 },
    });
    print_out(&serde_json::to_string_pretty(&json)?)
}

static STOP: AtomicBool = AtomicBool::new(false);

/// How long a stop request waits for the iteration in progress to finish and checkpoint; then
/// the process ends anyway, keeping the last checkpoint written. `SWARM_BENCH_STOP_GRACE`
/// (seconds) changes it.
fn stop_grace() -> std::time::Duration {
    let secs = std::env::var("SWARM_BENCH_STOP_GRACE").ok().and_then(|s| s.parse().ok()).unwrap_or(120);
    std::time::Duration::from_secs(secs)
}

/// Ctrl-C and SIGTERM set [`STOP`]: runs finish their iteration and checkpoint; a second one
/// aborts, and so does the end of [`stop_grace`], so a stop request ends the process in bounded
/// time whatever an iteration costs.
fn set_stop_handler() -> Result<(), ctrlc::Error> {
    ctrlc::set_handler(|| {
        // (ctrlc calls this on its own thread, not in the signal handler: printing is safe)
        if STOP.swap(true, Ordering::SeqCst) {
            eprintln!("\nsecond interrupt: aborting without a checkpoint (the last one written is kept)");
            std::process::exit(130);
        }
        let grace = stop_grace();
        eprintln!(
            "\ninterrupted: finishing this iteration, then writing a checkpoint (interrupt again to abort; aborting by itself after {} s)",
            grace.as_secs()
        );
        std::thread::spawn(move || {
            std::thread::sleep(grace);
            eprintln!("the iteration did not finish within {} s: aborting (the last checkpoint written is kept)", grace.as_secs());
            std::process::exit(130);
        });
    })
}

fn train(
    config: Option<PathBuf>,
    set: Vec<String>,
    out: Option<PathBuf>,
    resume: Option<PathBuf>,
    quiet: bool,
    eval_episodes: usize,
) -> Result<Outcome, Box<dyn std::error::Error>> {
    // held until the process ends: a second process on the same folder is refused
    let _lock;
    let (trainer, dir) = match (resume, config, out) {
        (Some(dir), _, _) => {
            _lock = swarm_bench::train::RunLock::acquire(&dir)?;
            (Trainer::resume(&dir, &set)?, dir)
        }
        (None, Some(c), Some(out)) => {
            let text = std::fs::read_to_string(&c).map_err(|e| format!("cannot read {}: {e}", c.display()))?;
            _lock = swarm_bench::train::RunLock::acquire(&out)?;
            if let Some(f) = swarm_bench::train::run_file_in(&out) {
                return Err(format!("{} already holds a run ({f}): use --resume {} or another --out", out.display(), out.display()).into());
            }
            (Trainer::new(TrainConfig::from_toml(&text, &set)?)?, out)
        }
        _ => return Err(Usage("give --config FILE --out DIR, or --resume DIR".into()).into()),
    };
    set_stop_handler()?;
    let threads = rayon::current_num_threads();
    eprintln!(
        "training in {} ({} iterations, {} envs x {} steps, {threads} threads)",
        dir.display(),
        trainer.config().iterations,
        trainer.config().envs,
        trainer.config().steps_per_env
    );
    let t = Instant::now();
    let summary = run(trainer, &dir, RunOptions { progress: !quiet, stop: Some(&STOP), label: None, quiet: false })?;
    let last = summary.last.as_ref();
    eprintln!(
        "{} after {} iterations in {:.1} s: last mean return {}, checkpoint in {}",
        if summary.interrupted { "stopped" } else { "done" },
        summary.iterations,
        t.elapsed().as_secs_f64(),
        last.and_then(|l| l.return_mean).map_or("-".into(), |r| format!("{r:.4}")),
        dir.join("checkpoint").display()
    );
    if summary.interrupted {
        return Ok(Outcome::Interrupted);
    }
    if eval_episodes > 0 {
        show_what_it_learned(&dir, eval_episodes)?;
    }
    Ok(Outcome::Done)
}

/// The end of a finished run: the trained policy and the random one on the same episodes
/// (printed and written as `eval.json`), the learning curve (`curve.svg`) and, for swarms, an
/// episode of the trained policy (`episode.gif`).
fn show_what_it_learned(dir: &std::path::Path, episodes: usize) -> Result<(), Box<dyn std::error::Error>> {
    const EVAL_SEED: u64 = 1000;
    let LoadedRun { config, policy, iteration, stale_final } = load_run(dir)?;
    if let Some(note) = stale_final {
        eprintln!("note: {note}");
    }
    let t = Instant::now();
    let mut c = compare(&config, &policy, episodes, EVAL_SEED)?;
    c.iteration = iteration;
    let eval_path = c.write(dir)?;
    eprintln!("evaluated on {episodes} episodes (seed {EVAL_SEED}) in {:.1} s: {}", t.elapsed().as_secs_f64(), c.summary());
    let (column, baseline) = match c.random.mean_final_pair_distance {
        Some(d) => ("final_pair_distance", d),
        None => ("return_mean", c.random.mean_return),
    };
    let curve = dir.join("curve.svg");
    let title = format!("{column} of the training episodes");
    swarm_bench::viz::plot::plot_runs(&[dir.to_path_buf()], column, Some((baseline, "random policy (eval)")), &title, &curve)?;
    let mut wrote = vec![eval_path, curve];
    if let Some(s) = config.env.scenario.clone() {
        let gif = dir.join("episode.gif");
        let actor = SwarmActor::new(&config, policy)?;
        render(s, Some(actor), Policy::Random, [0.0, 0.0], None, 4, 300, Some(EVAL_SEED), gif.clone(), None)?;
        wrote.push(gif);
    }
    eprintln!("wrote {}", wrote.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "));
    Ok(())
}

fn eval(
    run: PathBuf,
    agents: Option<usize>,
    objects: Option<usize>,
    episodes: usize,
    seed: u64,
    random: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let LoadedRun { config, policy, stale_final, .. } = load_run(&run)?;
    if let Some(note) = stale_final {
        eprintln!("note: {note}");
    }
    let config = with_counts(&config, agents, objects)?;
    let how = if random { EvalPolicy::Random } else { EvalPolicy::Deterministic(&policy) };
    let report = evaluate(&config, how, episodes, seed)?;
    print_out(&serde_json::to_string_pretty(&report)?)
}

/// How a command that did not fail ended.
enum Outcome {
    Done,
    /// Stopped by Ctrl-C or SIGTERM after writing its checkpoint.
    Interrupted,
}

/// An error in how the command was called (exit code 2, as clap's own).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct Usage(String);

/// Writes a command's result to stdout; a reader that went away (`| head`) is not an error.
fn print_out(text: &str) -> Result<(), Box<dyn std::error::Error>> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{text}").and_then(|()| out.flush()).map_err(Into::into)
}

fn is_broken_pipe(e: &(dyn std::error::Error + 'static)) -> bool {
    let mut cur = Some(e);
    while let Some(err) = cur {
        if err.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) {
            return true;
        }
        cur = err.source();
    }
    false
}

/// Exit codes: 0 success, 1 failure, 2 usage error, 130 interrupted (after the checkpoint).
fn main() -> std::process::ExitCode {
    keep_freed_pages();
    let cli = Cli::parse();
    let done = |r: Result<(), Box<dyn std::error::Error>>| r.map(|()| Outcome::Done);
    let result = match cli.command {
        Command::Rollout { scenario, policy, action, steps, seed, out } => {
            done(load(&scenario).and_then(|s| rollout(s, policy, action, steps, seed, out)))
        }
        Command::Render { scenario, run, policy, action, steps, every, size, seed, out, frames } => done(match run {
            Some(dir) => load_run(&dir).map_err(Into::into).and_then(|LoadedRun { config, policy: p, stale_final, .. }| {
                if let Some(note) = stale_final {
                    eprintln!("note: {note}");
                }
                let s = config.env.scenario.clone().ok_or("render needs a swarm run")?;
                let actor = SwarmActor::new(&config, p)?;
                render(s, Some(actor), policy, action, steps, every, size, seed, out, frames)
            }),
            None => load(&scenario).and_then(|s| render(s, None, policy, action, steps, every, size, seed, out, frames)),
        }),
        Command::Plot { runs, column, baseline, baseline_label, title, out } => done(
            swarm_bench::viz::plot::plot_runs(&runs, &column, baseline.map(|b| (b, baseline_label.as_str())), &title, &out)
                .map_err(Into::into)
                .map(|()| eprintln!("wrote {}", out.display())),
        ),
        Command::Train { config, set, out, resume, quiet, eval_episodes } => train(config, set, out, resume, quiet, eval_episodes),
        Command::Eval { run, agents, objects, episodes, seed, random } => done(eval(run, agents, objects, episodes, seed, random)),
        Command::Experiment(cmd) => experiment(cmd),
        Command::Shapes(cmd) => done(shapes(cmd)),
        Command::BenchEnv { scenario, steps, envs, agents } => done(load(&scenario).and_then(|mut s| {
            if let Some(n) = agents {
                s.agents.count = swarm_bench::sim::scenario::Count::Fixed(n);
                s.validate()?;
            }
            bench(s, steps, envs)
        })),
    };
    match result {
        Ok(Outcome::Done) => std::process::ExitCode::SUCCESS,
        Ok(Outcome::Interrupted) => std::process::ExitCode::from(130),
        Err(e) if is_broken_pipe(e.as_ref()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(if e.is::<Usage>() { 2 } else { 1 })
        }
    }
}
