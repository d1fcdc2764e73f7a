//! Targets on the files of a run folder and an experiment folder, damaged one at a time: the
//! checkpoint, the policy, the log, the evaluation report, the experiment's run files, and the
//! CLI on a damaged run.

use super::{rejected, TINY_RUN};
use crate::{Target, Verdict};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use swarm_bench::rl::policy::GaussianPolicy;
use swarm_bench::train::{Comparison, RunDir, RunLog, RunOptions, TrainConfig, Trainer};

/// A run folder and the bytes of its files (by path inside it).
type RunFiles = (PathBuf, Vec<(String, Vec<u8>)>);

/// A tiny finished run, made once per process: its folder and its files' bytes.
fn tiny_run() -> &'static RunFiles {
    static RUN: OnceLock<RunFiles> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("dme-fuzz-run-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let config = TrainConfig::from_toml(&TINY_RUN, &[]).expect("valid");
        Trainer::new(config)
            .expect("valid")
            .run_in(&RunDir::new(&dir), RunOptions::default())
            .expect("the tiny run trains");
        let files = RUN_FILES
            .iter()
            .map(|&f| (f[1].to_string(), std::fs::read(run_file(&dir, f)).expect("written")))
            .collect();
        (dir, files)
    })
}

/// The files of a run folder a mutant may replace.
const RUN_FILES: [[&str; 2]; 7] = [
    [RunDir::CHECKPOINT, RunDir::STATE],
    [RunDir::CHECKPOINT, RunDir::POLICY],
    [RunDir::CHECKPOINT, RunDir::VALUE],
    ["", RunDir::LOG],
    ["", RunDir::CONFIG],
    ["", RunDir::POLICY],
    ["", RunDir::VALUE],
];

/// A file of [`RUN_FILES`] in `dir`.
fn run_file(dir: &Path, [folder, name]: [&str; 2]) -> PathBuf {
    dir.join(folder).join(name)
}

/// Corpus entries of run-folder targets: one byte naming the file, then its new content. The
/// trainer's state comes four times, so that a quarter of the mutants damage it, and then the
/// repros of damaged env states.
fn run_corpus() -> Vec<Vec<u8>> {
    let files = &tiny_run().1;
    let entry = |i: usize| [&[i as u8][..], &files[i].1].concat();
    let state = |s: Vec<u8>| [&[0u8][..], &s].concat();
    let mut corpus: Vec<Vec<u8>> = (0..files.len())
        .map(entry)
        .chain((0..3).map(|_| entry(0)))
        .chain(state_repros(&files[0].1).into_iter().map(state))
        .collect();
    // repros: a policy whose spec claims a billion features (checkpoint and final), an emptied
    // log, a config with a wrapping agent count
    let huge = |i: usize| {
        let edited =
            dme_suite::fixtures::edit_header(&files[i].1, "\"phi\":[4]", "\"phi\":[1000000000]");
        [&[i as u8][..], &edited].concat()
    };
    corpus.extend([huge(1), huge(5), vec![3]]);
    // repro of the second round's campaign: a log row whose return is inf, carried over on resume
    let log = String::from_utf8_lossy(&files[3].1).into_owned();
    let mut lines: Vec<String> = log.lines().map(String::from).collect();
    let mut first: Vec<&str> = lines[1].split(',').collect();
    first[2] = "inf";
    lines[1] = first.join(",");
    corpus.push([&[3u8][..], (lines.join("\n") + "\n").as_bytes()].concat());
    // and the same under a renamed column
    lines[0] = lines[0].replacen("return_mean", "rEturn_mean", 1);
    corpus.push([&[3u8][..], (lines.join("\n") + "\n").as_bytes()].concat());
    let config = String::from_utf8_lossy(&files[4].1).replacen(
        "count = 2",
        "count = 9223372036854775807",
        1,
    );
    corpus.push([&[4u8][..], config.as_bytes()].concat());
    corpus
}

/// Where the last env's episode record starts in `state.bin`: its recorded agents `[0, 1]`
/// (postcard: the length 2, then 0 and 1), the return so far (a small finite f64) and the steps
/// so far (under the episode length of 6).
fn episode_record(state: &[u8]) -> Option<usize> {
    (0..state.len().saturating_sub(12)).rev().find(|&i| {
        let ret = f64::from_le_bytes(state[i + 3..i + 11].try_into().expect("8 bytes"));
        state[i..i + 3] == [2, 0, 1] && ret.is_finite() && ret.abs() < 100.0 && state[i + 11] < 6
    })
}

/// Damaged env states: a recorded agent out of range, a recorded list of 100,000 entries, a NaN
/// return so far.
fn state_repros(state: &[u8]) -> Vec<Vec<u8>> {
    let Some(i) = episode_record(state) else { return vec![] };
    let edit = |range: std::ops::Range<usize>, with: &[u8]| {
        let mut s = state.to_vec();
        s.splice(range, with.iter().copied());
        s
    };
    let long: Vec<u8> =
        [0xa0, 0x8d, 0x06].into_iter().chain(std::iter::repeat_n(0, 100_000)).collect();
    vec![
        edit(i + 2..i + 3, &[0x7f]),
        edit(i..i + 3, &long),
        edit(i + 3..i + 11, &f64::NAN.to_le_bytes()),
    ]
}

/// A copy of the tiny run with one file replaced by the input; `None` for an empty input.
fn damaged_run(input: &[u8], name: &str) -> Option<PathBuf> {
    let (&which, content) = input.split_first()?;
    let (src, _) = tiny_run();
    let dir =
        src.with_file_name(format!("{}-{name}", src.file_name().expect("named").to_string_lossy()));
    let _ = std::fs::remove_dir_all(&dir);
    copy_dir(src, &dir).expect("copies");
    std::fs::write(run_file(&dir, RUN_FILES[which as usize % RUN_FILES.len()]), content)
        .expect("writes");
    Some(dir)
}

fn copy_dir(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(to)?;
    for e in std::fs::read_dir(from)? {
        let e = e?;
        if e.file_type()?.is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()))?;
        } else {
            std::fs::copy(e.path(), to.join(e.file_name()))?;
        }
    }
    Ok(())
}

/// Checkpoints: a run folder with one file damaged, resumed for two more iterations.
pub struct Checkpoint;

impl Target for Checkpoint {
    fn name(&self) -> &'static str {
        "checkpoint"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        run_corpus()
    }

    fn run(&self, input: &[u8]) -> Verdict {
        let Some(dir) = damaged_run(input, "checkpoint") else { return rejected("empty") };
        let run_dir = RunDir::new(&dir);
        let trainer = match Trainer::resume(&run_dir, &["iterations=4".into()]) {
            Ok(t) => t,
            Err(e) => return rejected(e),
        };
        let summary = match trainer.run_in(&run_dir, RunOptions::default()) {
            Ok(s) => s,
            Err(e) => return rejected(e),
        };
        let log = match RunLog::read(&run_dir.file(RunDir::LOG)) {
            Ok(l) => l,
            Err(e) => return Verdict::Wrong(format!("a resumed run left a damaged log: {e}")),
        };
        if log.rows().len() != 4 || summary.iterations != 4 {
            return Verdict::Wrong(format!(
                "resumed to 4 iterations, the log has {}",
                log.rows().len()
            ));
        }
        match log.column("return_mean") {
            Ok(r) if r.iter().all(|(_, v)| v.is_none_or(f64::is_finite)) => Verdict::Accepted,
            Ok(_) => Verdict::Wrong("a non-finite return logged".into()),
            Err(e) => Verdict::Wrong(e.to_string()),
        }
    }
}

/// Policy files: `GaussianPolicy::<f32>::from_safetensors`, then the action distribution of a
/// small input.
pub struct PolicyFile;

impl Target for PolicyFile {
    fn name(&self) -> &'static str {
        "policy"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let policy =
            tiny_run().1.iter().find(|(f, _)| f == RunDir::POLICY).expect("a policy").1.clone();
        // repro: an action dimension whose double wraps to 4
        let wrapped = dme_suite::fixtures::edit_header(
            &policy,
            "\"act_dim\":2",
            "\"act_dim\":9223372036854775810",
        );
        // repro of the second round: a free log-std of 1e39, +inf in f32
        let free =
            TrainConfig::from_toml(&TINY_RUN, &["network.log_std=free".into()]).expect("valid");
        let free =
            Trainer::new(free).expect("valid").policy().to_safetensors().expect("serialises");
        let beyond = dme_suite::fixtures::edit_header(
            &free,
            "\"log_std\":[0.0,0.0]",
            "\"log_std\":[0.0,1e39]",
        );
        vec![policy, wrapped, free, beyond]
    }

    fn run(&self, input: &[u8]) -> Verdict {
        let p = match GaussianPolicy::<f32>::from_safetensors(input) {
            Ok(p) => p,
            Err(e) => return rejected(e),
        };
        let x = match crate::targets::dme::probe_input(p.net().spec()) {
            Ok(x) => x,
            Err(v) => return v,
        };
        let out = match p.net().forward(&x) {
            Ok(o) => o,
            Err(e) => return rejected(e),
        };
        let d = p.dist_from_output(out.view());
        if d.mean.ncols() != p.act_dim()
            || d.mean.iter().chain(d.log_std.iter()).any(|v| !v.is_finite())
        {
            return Verdict::Wrong(format!(
                "a policy of {} actions gives {} means or non-finite values",
                p.act_dim(),
                d.mean.ncols()
            ));
        }
        // what was read is written again, and reads back
        match p.to_safetensors().map(|b| GaussianPolicy::<f32>::from_safetensors(&b)) {
            Ok(Ok(_)) => Verdict::Accepted,
            Ok(Err(e)) => {
                Verdict::Wrong(format!("the policy saved a file that does not load: {e}"))
            }
            Err(e) => Verdict::Wrong(format!("a loaded policy cannot be saved: {e}")),
        }
    }
}

/// Logs as `experiment report` and the plots read them.
pub struct Log;

impl Target for Log {
    fn name(&self) -> &'static str {
        "log"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let log = &tiny_run().1.iter().find(|(f, _)| f == RunDir::LOG).expect("a log").1;
        let text = String::from_utf8_lossy(log).into_owned();
        let lines: Vec<&str> = text.lines().collect();
        vec![
            log.clone(),
            format!("{}\n{}\n{}\n{}\n", lines[0], lines[1], lines[1], lines[2]).into_bytes(),
        ]
    }

    fn run(&self, input: &[u8]) -> Verdict {
        let dir = tiny_run().0.with_extension("log");
        std::fs::create_dir_all(&dir).expect("creates");
        let path = dir.join(RunDir::LOG);
        std::fs::write(&path, input).expect("writes");
        let log = match RunLog::read(&path) {
            Ok(l) => l,
            Err(e) => return rejected(e),
        };
        let iterations: Vec<usize> = match log.parsed::<usize>("iteration") {
            Ok(c) => c.into_iter().map(|(_, v)| v.unwrap_or(0)).collect(),
            Err(e) => return rejected(e),
        };
        if iterations.iter().enumerate().any(|(i, &it)| it != i + 1) {
            return Verdict::Wrong(format!("a log with iterations {iterations:?} read as valid"));
        }
        Verdict::Accepted
    }
}

/// Evaluation reports (`eval.json`) as `experiment status` and `report` read them.
pub struct EvalJson;

impl Target for EvalJson {
    fn name(&self) -> &'static str {
        "eval-json"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let (dir, _) = tiny_run();
        let swarm_bench::train::LoadedRun { config, policy, .. } =
            RunDir::new(dir).load().expect("loads");
        let c = swarm_bench::train::compare(&config, &policy, 2, 5).expect("evaluates");
        vec![serde_json::to_vec_pretty(&c).expect("serialises")]
    }

    fn run(&self, input: &[u8]) -> Verdict {
        match serde_json::from_slice::<Comparison>(input) {
            Ok(c) if !(c.trained.mean_return.is_finite() && c.random.mean_return.is_finite()) => {
                Verdict::Wrong("a report with non-finite returns read as valid".into())
            }
            Ok(c) => {
                let _ = c.summary();
                Verdict::Accepted
            }
            Err(e) => rejected(e),
        }
    }
}

/// A tiny finished experiment (one run), made once per process: its folder, experiment file and
/// the bytes of the run's `eval.json` and `metadata.json`.
fn tiny_experiment() -> &'static (PathBuf, Vec<Vec<u8>>) {
    static EXP: OnceLock<(PathBuf, Vec<Vec<u8>>)> = OnceLock::new();
    EXP.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("dme-fuzz-experiment-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let e = write_experiment(&dir, 3, 9);
        let options = swarm_bench::experiment::ExperimentOptions {
            shard: swarm_bench::experiment::Shard::ALL,
            jobs: 1,
            stop: None,
            verbose: false,
        };
        swarm_bench::experiment::run_experiment(&e, options).expect("the tiny experiment runs");
        let files = EXPERIMENT_FILES
            .iter()
            .map(|f| std::fs::read(e.runs[0].dir.file(f)).expect("written"))
            .collect();
        (dir, files)
    })
}

/// The run files of an experiment a mutant may replace.
const EXPERIMENT_FILES: [&str; 2] = [RunDir::EVAL, RunDir::METADATA];

/// The tiny experiment's files in `dir` (its base config, its file), evaluated on `episodes`
/// episodes of `seed`.
fn write_experiment(dir: &Path, episodes: usize, seed: u64) -> swarm_bench::experiment::Experiment {
    std::fs::create_dir_all(dir).expect("creates");
    std::fs::write(dir.join("base.toml"), &*TINY_RUN).expect("writes");
    let text = format!(
        "name = \"fuzz\"\nbase = \"{}\"\nout = \"{}\"\nseeds = [1]\n\n[eval]\nepisodes = \
            {episodes}\nseed = {seed}\n\n[[policies]]\nname = \"mean/max\"\n",
        dir.join("base.toml").display(),
        dir.join("runs").display()
    );
    let file = dir.join("experiment.toml");
    std::fs::write(&file, text).expect("writes");
    swarm_bench::experiment::Experiment::load(&file).expect("valid")
}

/// An experiment's run folder with `eval.json` or `metadata.json` replaced, read by `status` and
/// `report` under the experiment's `[eval]` settings or other ones (the second byte): a run is
/// counted done only with an evaluation of the settings and the iteration the experiment asks
/// for; a run the runner then finishes ends evaluated as asked.
pub struct ExperimentFolder;

impl Target for ExperimentFolder {
    fn name(&self) -> &'static str {
        "experiment-folder"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let files = &tiny_experiment().1;
        let mut corpus: Vec<Vec<u8>> =
            (0..files.len()).map(|i| [&[i as u8, 0][..], &files[i]].concat()).collect();
        // repros: an evaluation of other settings, and of another iteration, counted as done
        corpus.push([&[0u8, 1][..], &files[0]].concat());
        let other =
            String::from_utf8_lossy(&files[0]).replace("\"iteration\": 2", "\"iteration\": 1");
        corpus.push([&[0u8, 0][..], other.as_bytes()].concat());
        corpus
    }

    fn run(&self, input: &[u8]) -> Verdict {
        let [which, settings, content @ ..] = input else { return rejected("too short") };
        let (src, _) = tiny_experiment();
        let dir = src
            .with_file_name(format!("{}-copy", src.file_name().expect("named").to_string_lossy()));
        let _ = std::fs::remove_dir_all(&dir);
        copy_dir(src, &dir).expect("copies");
        let (episodes, seed) = [(3, 9), (4, 9), (3, 10)][*settings as usize % 3];
        let e = write_experiment(&dir, episodes, seed);
        let run = &e.runs[0];
        std::fs::write(
            run.dir.file(EXPERIMENT_FILES[*which as usize % EXPERIMENT_FILES.len()]),
            content,
        )
        .expect("writes");
        let current = |c: &Comparison| {
            c.episodes == episodes
                && c.seed == seed
                && c.iteration.is_none_or(|i| i == run.config.iterations())
        };
        let state = match swarm_bench::experiment::inspect(&e, run) {
            Ok(s) => s,
            Err(err) => return rejected(err),
        };
        if let swarm_bench::experiment::RunState::Done(c) = &state {
            if !current(c) {
                return Verdict::Wrong(format!(
                    "an evaluation of {} episodes, seed {}, iteration {:?} counted as done",
                    c.episodes, c.seed, c.iteration
                ));
            }
        }
        if let Err(err) = swarm_bench::experiment::status(&e)
            .and_then(|_| swarm_bench::experiment::write_report(&e))
        {
            return Verdict::Wrong(format!(
                "status or report failed on a folder inspect read: {err}"
            ));
        }
        if matches!(state, swarm_bench::experiment::RunState::Done(_)) {
            return Verdict::Accepted;
        }
        let options = swarm_bench::experiment::ExperimentOptions {
            shard: swarm_bench::experiment::Shard::ALL,
            jobs: 1,
            stop: None,
            verbose: false,
        };
        if let Err(err) = swarm_bench::experiment::run_experiment(&e, options) {
            return rejected(err);
        }
        match swarm_bench::experiment::inspect(&e, run) {
            Ok(swarm_bench::experiment::RunState::Done(c)) if current(&c) => Verdict::Accepted,
            Ok(s) => Verdict::Wrong(format!("after the runner the run is {s:?}")),
            Err(err) => Verdict::Wrong(format!("after the runner: {err}")),
        }
    }
}

/// The `swarm-bench` binary: beside this program (the `fuzz` binary) or one folder up (a test).
fn swarm_bench_bin() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let name = format!("swarm-bench{}", std::env::consts::EXE_SUFFIX);
    exe.ancestors().skip(1).take(3).map(|d| d.join(&name)).find(|p| p.exists())
}

/// The CLI on a damaged run folder: `eval`, `train --resume` and `render`, each a process of its
/// own (under the child's limits, which it inherits), killed after the timeout.
pub struct Cli;

impl Target for Cli {
    fn name(&self) -> &'static str {
        "cli"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        run_corpus()
    }

    fn run(&self, input: &[u8]) -> Verdict {
        let Some(bin) = swarm_bench_bin() else {
            return Verdict::Wrong(
                "no swarm-bench binary beside this program: cargo build \
                --release --bin swarm-bench"
                    .into(),
            );
        };
        let Some(dir) = damaged_run(input, "cli") else { return rejected("empty") };
        let commands: [&[&str]; 3] = [
            &["eval", "--episodes", "2", "--run"],
            &["train", "--quiet", "--set", "iterations=3", "--resume"],
            &["render", "--steps", "4", "--out", "fuzz-episode.gif", "--run"],
        ];
        let which = input.len() % commands.len();
        // stderr into a file: a pipe that nobody reads while the process runs could fill and
        // stall it
        let err_path = dir.with_extension("stderr");
        let Ok(err_file) = std::fs::File::create(&err_path) else {
            return Verdict::Wrong("cannot create a stderr file".into());
        };
        let mut cmd = std::process::Command::new(bin);
        cmd.args(commands[which]).arg(&dir).current_dir(dir.parent().expect("in the temp folder"));
        cmd.stdout(std::process::Stdio::null()).stderr(err_file);
        let mut child = match cmd.spawn() {
            Ok(c) => c,
            Err(e) => return Verdict::Wrong(format!("cannot start swarm-bench: {e}")),
        };
        let t = std::time::Instant::now();
        let status = loop {
            match child.try_wait() {
                Ok(Some(s)) => break s,
                // below the driver's own timeout, so that this target reports the hang itself
                Ok(None) if t.elapsed() > crate::driver::TIMEOUT * 3 / 4 => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Verdict::Wrong(format!(
                        "swarm-bench {} ran for more than the timeout",
                        commands[which][0]
                    ));
                }
                Ok(None) => std::thread::sleep(std::time::Duration::from_millis(5)),
                Err(e) => return Verdict::Wrong(e.to_string()),
            }
        };
        let err =
            String::from_utf8_lossy(&std::fs::read(&err_path).unwrap_or_default()).into_owned();
        let last = err.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").to_string();
        match status.code() {
            Some(0) => Verdict::Accepted,
            Some(1) | Some(2) => Verdict::Rejected(last),
            Some(c) => {
                Verdict::Panic(format!("swarm-bench {} exit {c}: {last}", commands[which][0]))
            }
            None => Verdict::Panic(format!(
                "swarm-bench {} killed by a signal ({status}): {last}",
                commands[which][0]
            )),
        }
    }
}
