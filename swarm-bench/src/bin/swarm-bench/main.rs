//! The `swarm-bench` command line: TRPO training, evaluation, rendering and integer export of
//! trained policies, scripted roll-outs, env benchmarks, and point-cloud shape data. Each
//! subcommand is one `clap` struct with its own `run`, in the file of its name; the work is the
//! library's.

mod bench_env;
mod eval;
mod experiment;
mod export;
mod plot;
mod render;
mod rollout;
mod scripted;
mod shapes;
mod stop;
mod train;

use clap::{Parser, Subcommand};
use std::io::Write;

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

#[derive(Parser)]
#[command(name = "swarm-bench", version, about = "Kilobot swarm world, tasks and benchmarks")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    Train(train::TrainArgs),
    Plot(plot::PlotArgs),
    Eval(eval::EvalArgs),
    Rollout(rollout::RolloutArgs),
    Render(render::RenderArgs),
    #[command(subcommand)]
    Experiment(experiment::ExperimentCommand),
    Export(export::ExportArgs),
    #[command(subcommand)]
    Shapes(shapes::ShapesCommand),
    BenchEnv(bench_env::BenchEnvArgs),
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
        if err
            .downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
        {
            return true;
        }
        cur = err.source();
    }
    false
}

/// Exit codes: 0 success, 1 failure, 2 usage error, 130 interrupted (after the checkpoint).
fn main() -> std::process::ExitCode {
    keep_freed_pages();
    let done = |r: Result<(), Box<dyn std::error::Error>>| r.map(|()| Outcome::Done);
    let result = match Cli::parse().command {
        Command::Train(a) => a.run(),
        Command::Plot(a) => done(a.run()),
        Command::Eval(a) => done(a.run()),
        Command::Rollout(a) => done(a.run()),
        Command::Render(a) => done(a.run()),
        Command::Experiment(c) => c.run(),
        Command::Export(a) => done(a.run()),
        Command::Shapes(c) => done(c.run()),
        Command::BenchEnv(a) => done(a.run()),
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
