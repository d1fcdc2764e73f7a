//! Crashes during a run's file writes: the process is aborted at every named crash point
//! (`SWARM_BENCH_CRASH_AT`, see `swarm_bench::crash::crash_point`) and killed with SIGKILL at
//! seeded random moments; after each, the run is resumed (or, when it left nothing to resume,
//! started again), and at the end its log lists every iteration once and its policy equals an
//! uninterrupted run's bit for bit. Also: a second process on a run folder is refused, and a
//! disk that fills up during a checkpoint leaves the previous checkpoint whole.

use dme_suite::fixtures::{swarm_bench_bin, tmp, TinyRun};
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use swarm_bench::rl::policy::GaussianPolicy;
use swarm_bench::train::{RunDir, RunLog};

/// The shared tiny run, longer: 6 iterations of 32 env steps, checkpoints every 2.
fn tiny() -> String {
    TinyRun {
        seed: 5,
        iterations: 6,
        steps_per_env: 32,
        episode_length: 20,
        value_minibatch: 8,
        ..TinyRun::default()
    }
    .toml()
}

/// The swarm-bench binary cargo built beside this test (`target/*/swarm-bench`).
/// `train` on `dir`: a resume when the folder holds a run, a new run otherwise (what a user, or
/// the experiment runner, does after a crash).
fn train(dir: &Path, config: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(swarm_bench_bin());
    c.args(["train", "--quiet", "--eval-episodes", "2"])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    match RunDir::new(dir).run_file() {
        Some(_) => c.arg("--resume").arg(dir),
        None => c.arg("--config").arg(config).arg("--out").arg(dir),
    };
    c
}

/// Resumes (or starts) the run to the config's iterations.
fn finish(dir: &Path, config: &Path) {
    let iterations = format!("iterations={}", iterations(config));
    let o = train(dir, config, &["--set", &iterations]).output().unwrap();
    assert!(o.status.success(), "resume failed: {}", String::from_utf8_lossy(&o.stderr));
}

fn iterations(config: &Path) -> usize {
    swarm_bench::train::TrainConfig::from_toml(&std::fs::read_to_string(config).unwrap(), &[])
        .unwrap()
        .iterations()
}

fn policy_bits(dir: &Path) -> Vec<u32> {
    let p = GaussianPolicy::<f32>::from_safetensors(
        &std::fs::read(dir.join("policy.safetensors")).unwrap(),
    )
    .unwrap();
    p.params().iter().map(|x| x.to_bits()).collect()
}

fn assert_complete(dir: &Path, config: &Path, reference: &[u32], what: &str) {
    let log = RunLog::read(&dir.join("log.csv")).unwrap_or_else(|e| panic!("{what}: {e}"));
    let its: Vec<usize> =
        log.parsed::<usize>("iteration").unwrap().into_iter().map(|(_, v)| v.unwrap()).collect();
    assert_eq!(its, (1..=iterations(config)).collect::<Vec<_>>(), "{what}: the log's iterations");
    assert!(
        policy_bits(dir) == reference,
        "{what}: the final policy differs from the uninterrupted run's"
    );
}

fn setup(name: &str, toml: &str) -> (PathBuf, PathBuf, Vec<u32>) {
    let (base, config, bits, _) = setup_timed(name, toml);
    (base, config, bits)
}

/// [`setup`], and how long the uninterrupted reference run took on this machine.
fn setup_timed(name: &str, toml: &str) -> (PathBuf, PathBuf, Vec<u32>, std::time::Duration) {
    let base = tmp(name);
    let config = base.join("tiny.toml");
    std::fs::write(&config, toml).unwrap();
    let reference = base.join("reference");
    let start = std::time::Instant::now();
    finish(&reference, &config);
    let took = start.elapsed();
    let bits = policy_bits(&reference);
    (base, config, bits, took)
}

#[test]
fn a_crash_at_any_named_point_resumes_to_the_same_run() {
    let (base, config, reference) = setup("points", &tiny());
    let points = [
        "before-rename:config.toml",
        "before-rename:log.csv",
        "mid-append:log.csv",
        "mid-append:log.csv#2",
        "checkpoint:written#2",
        "checkpoint:between-renames#2",
        "final:before-files",
        "before-rename:policy.safetensors",
        "before-rename:value.safetensors",
        "before-rename:eval.json",
    ];
    for (i, point) in points.iter().enumerate() {
        let dir = base.join(format!("run-{i}"));
        let o =
            train(&dir, &config, &[]).env(swarm_bench::crash::CRASH_AT, point).output().unwrap();
        assert!(!o.status.success(), "{point}: the crash point was not reached");
        assert!(String::from_utf8_lossy(&o.stderr)
            .contains(&format!("crash point {}", point.split('#').next().unwrap())));
        finish(&dir, &config);
        assert_complete(&dir, &config, &reference, point);
    }
    std::fs::remove_dir_all(base).unwrap();
}

#[test]
fn seeded_kills_at_random_moments_resume_to_the_same_run() {
    // long enough (about two seconds) for kills to land in training as well as at its end
    let longer = tiny()
        .replace("iterations = 6", "iterations = 30")
        .replace("envs = 1", "envs = 4")
        .replace("steps_per_env = 32", "steps_per_env = 256");
    let (base, config, reference, took) = setup_timed("kills", &longer);
    let mut rng = rand::rngs::StdRng::seed_from_u64(20261215);
    let dir = base.join("run");
    let mut kills = 0;
    for _ in 0..40 {
        let mut child = train(&dir, &config, &[]).spawn().unwrap();
        // at most a quarter of an uninterrupted run each time, however fast the machine: the run
        // needs at least four attempts, so at least three kills land
        std::thread::sleep(took.mul_f64(rng.random_range(0.02..0.25)));
        if child.try_wait().unwrap().is_some_and(|s| s.success()) {
            break;
        }
        child.kill().unwrap();
        child.wait().unwrap();
        kills += 1;
    }
    finish(&dir, &config);
    eprintln!("{kills} kills before a run finished");
    assert!(kills >= 3, "only {kills} kills landed");
    assert_complete(&dir, &config, &reference, &format!("after {kills} kills"));
    std::fs::remove_dir_all(base).unwrap();
}

#[test]
fn a_second_process_on_a_run_folder_is_refused() {
    let (base, config, _) = setup("lock", &tiny());
    let dir = base.join("run");
    let mut first = train(&dir, &config, &["--set", "iterations=100000"]).spawn().unwrap();
    let t = std::time::Instant::now();
    while !dir.join("log.csv").exists() {
        assert!(t.elapsed().as_secs() < 30, "the first run did not start");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let o = train(&dir, &config, &[]).output().unwrap();
    first.kill().unwrap();
    first.wait().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("in use by another process"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::remove_dir_all(base).unwrap();
}

#[cfg(unix)]
#[test]
fn a_disk_full_during_a_checkpoint_keeps_the_previous_one() {
    use std::os::unix::process::CommandExt;
    let (base, config, reference) = setup("disk", &tiny());
    let dir = base.join("run");
    let o = train(&dir, &config, &["--set", "iterations=2"]).output().unwrap();
    assert!(o.status.success());
    // files may grow to 3 KiB: the log and the policies (2.1 KiB) fit, the trainer's state
    // (3.2 KiB) does not
    let mut c = train(&dir, &config, &["--set", "iterations=4"]);
    // SAFETY: between fork and exec only async-signal-safe calls: setrlimit and signal
    unsafe {
        c.pre_exec(|| {
            let limit = libc::rlimit { rlim_cur: 3072, rlim_max: 3072 };
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let o = c.output().unwrap();
    assert_eq!(o.status.code(), Some(1), "the full disk was not noticed");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("checkpoint.tmp"), "{err}");
    assert_eq!(
        RunDir::new(&dir).checkpoint_iteration().unwrap(),
        2,
        "the previous checkpoint is whole"
    );
    finish(&dir, &config);
    assert_complete(&dir, &config, &reference, "after a full disk");
    std::fs::remove_dir_all(base).unwrap();
}

/// A run stopped early has final files of that iteration; resumed, it crashes after its last
/// checkpoint and before the final files. What is evaluated then is the checkpoint's policy,
/// the uninterrupted run's, and the next resume writes the final files of the last iteration.
#[test]
fn a_crash_before_the_final_files_leaves_no_older_policy_to_evaluate() {
    let (base, config, reference) = setup("stale-final", &tiny());
    let dir = base.join("run");
    let o = train(&dir, &config, &["--set", "iterations=2"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = train(&dir, &config, &["--set", "iterations=6"])
        .env(swarm_bench::crash::CRASH_AT, "final:before-files")
        .output()
        .unwrap();
    assert!(
        !o.status.success()
            && String::from_utf8_lossy(&o.stderr).contains("crash point final:before-files")
    );
    assert!(policy_bits(&dir) != reference, "the final policy left behind is iteration 2's");
    let eval = |d: &Path| {
        let o = Command::new(swarm_bench_bin())
            .args(["eval", "--episodes", "2", "--run"])
            .arg(d)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (String::from_utf8(o.stdout).unwrap(), String::from_utf8(o.stderr).unwrap())
    };
    let (crashed, note) = eval(&dir);
    assert_eq!(crashed, eval(&base.join("reference")).0, "the checkpoint's policy is evaluated");
    assert!(note.contains("using the checkpoint's policy"), "{note}");
    finish(&dir, &config);
    assert_complete(&dir, &config, &reference, "resumed after the crash");
    std::fs::remove_dir_all(base).unwrap();
}
