//! The command line: a roll-out trace, the benchmark's JSON, and clear errors.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarm-bench"))
}

#[test]
fn rollout_writes_one_row_per_body_and_step() {
    let dir = std::env::temp_dir().join(format!("swarm-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("trace.csv");
    let st = bin()
        .args(["rollout", "--policy", "constant", "--action", "1,0", "--steps", "20", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("step,episode,body,index,x,y,theta,reward"));
    assert_eq!(lines.count(), 20 * (10 + 4), "10 agents and 4 squares of the reference scenario");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bench_env_prints_the_rates_as_json() {
    let o = bin().args(["bench-env", "--steps", "50", "--envs", "4"]).output().unwrap();
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["single_env_one_core"]["env_steps_per_s"].as_f64().unwrap() > 0.0);
    assert!(v["vectorised"]["agent_steps_per_s"].as_f64().unwrap() > 0.0);
    assert_eq!(v["vectorised"]["envs"], 4);
}

#[test]
fn bad_input_is_a_clear_error() {
    // a failure exits 1, a usage error 2 (clap's code)
    let o = bin()
        .args(["rollout", "--scenario", "/nonexistent.toml", "--out", "/tmp/x.csv"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read /nonexistent.toml"));
    let o = bin().args(["rollout", "--action", "3,0", "--out", "/tmp/x.csv"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("expected two numbers in [-1, 1]"));
}

#[test]
fn render_writes_an_animated_gif_and_png_frames() {
    let dir = std::env::temp_dir().join(format!("swarm-render-{}", std::process::id()));
    let gif_path = dir.join("episode.gif");
    std::fs::create_dir_all(&dir).unwrap();
    let st = bin()
        .args(["render", "--steps", "12", "--every", "4", "--size", "64", "--out"])
        .arg(&gif_path)
        .arg("--frames")
        .arg(dir.join("frames"))
        .status()
        .unwrap();
    assert!(st.success());
    let mut dec =
        gif::DecodeOptions::new().read_info(std::fs::File::open(&gif_path).unwrap()).unwrap();
    let mut n = 0;
    while let Some(f) = dec.read_next_frame().unwrap() {
        assert_eq!((f.width, f.height), (64, 64));
        n += 1;
    }
    assert_eq!(n, 4, "the start and every 4th of 12 steps");
    let pngs = std::fs::read_dir(dir.join("frames")).unwrap().count();
    assert_eq!(pngs, 4);
    std::fs::remove_dir_all(dir).unwrap();
}

const TINY_SWARM: &str = r#"
iterations = 2
envs = 2
steps_per_env = 16
checkpoint_every = 1
[env]
kind = "swarm"
[env.scenario]
task = "assemble"
episode_length = 12
[env.scenario.agents]
count = 3
[[env.scenario.objects]]
shape = "square"
size = 0.1
count = 2
[network]
phi = [8]
proprio = [8]
head = [8]
"#;

#[test]
fn train_eval_render_and_resume_a_run() {
    let dir = std::env::temp_dir().join(format!("swarm-cli-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("tiny.toml");
    std::fs::write(&cfg, TINY_SWARM).unwrap();
    let run = dir.join("run");
    let o = bin()
        .args(["train", "--quiet", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "config.toml",
        "log.csv",
        "policy.safetensors",
        "value.safetensors",
        "checkpoint/state.bin",
        "checkpoint/policy.safetensors",
    ] {
        assert!(run.join(f).exists(), "{f} missing");
    }
    let log = std::fs::read_to_string(run.join("log.csv")).unwrap();
    assert_eq!(log.lines().count(), 3);
    assert!(log.starts_with(
        "iteration,env_steps,return_mean,return_std,return_min,return_max,episodes,episode_length"
    ));
    // a second train into the same folder is refused; --resume continues it
    let o = bin()
        .args(["train", "--quiet", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("already holds a run"));
    // also when a crash between the checkpoint swap's renames left only checkpoint.old
    let crashed = dir.join("crashed");
    std::fs::create_dir_all(crashed.join("checkpoint.old")).unwrap();
    let o = bin()
        .args(["train", "--quiet", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&crashed)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("already holds a run (checkpoint.old)"));
    assert!(crashed.join("checkpoint.old").exists() && !crashed.join("log.csv").exists());
    let o = bin()
        .args(["train", "--quiet", "--set", "iterations=3", "--resume"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(run.join("log.csv")).unwrap().lines().count(), 4);
    // evaluation: JSON with mean_return, with other counts for a DME policy
    let o = bin()
        .args(["eval", "--episodes", "2", "--agents", "5", "--objects", "3", "--run"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["mean_return"].as_f64().unwrap().is_finite());
    assert_eq!(v["agents"], 5);
    assert_eq!(v["returns"].as_array().unwrap().len(), 2);
    let o =
        bin().args(["eval", "--episodes", "2", "--random", "--run"]).arg(&run).output().unwrap();
    assert!(o.status.success());
    // the policy as it acts in training: sampled actions, other returns, the same every time
    let stochastic = || {
        let o = bin().args(["eval", "--episodes", "2", "--stochastic", "--run"]).arg(&run).output();
        let o = o.unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let (s, again) = (stochastic(), stochastic());
    assert_eq!(s, again);
    assert_eq!(s["policy"], "stochastic");
    let mean = bin().args(["eval", "--episodes", "2", "--run"]).arg(&run).output().unwrap();
    let mean: serde_json::Value = serde_json::from_slice(&mean.stdout).unwrap();
    assert_eq!(mean["policy"], "deterministic");
    assert_ne!(s["returns"], mean["returns"]);
    let o = bin()
        .args(["eval", "--episodes", "2", "--stochastic", "--random", "--run"])
        .arg(&run)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "--stochastic with --random is a usage error");
    // a reader that closes stdout early (`| head -3`) ends the command quietly, with success
    let mut child = bin()
        .args(["eval", "--episodes", "2", "--run"])
        .arg(&run)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert!(
        o.status.success() && o.stderr.is_empty(),
        "{:?} {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    // options that do not apply together are refused
    let o = bin()
        .args(["render", "--policy", "constant", "--run"])
        .arg(&run)
        .args(["--out", "/tmp/x.gif"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("cannot be used with"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // the trained policy as a GIF
    let gif = dir.join("run.gif");
    let o = bin()
        .args(["render", "--steps", "8", "--size", "64", "--run"])
        .arg(&run)
        .arg("--out")
        .arg(&gif)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::metadata(&gif).unwrap().len() > 100);
    // bad configs are clear errors
    let o = bin()
        .args(["train", "--quiet", "--set", "trpo.max_kl=-1", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("trpo.max_kl = -1"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // export as integer C: the run's policy with its three files, and the refusals by name
    let c = dir.join("c");
    let o = bin()
        .args(["export", "--calibration-episodes", "1", "--run"])
        .arg(&run)
        .arg("--out")
        .arg(&c)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("integer against f32 on"));
    for f in ["policy.h", "policy.c", "export.json"] {
        assert!(c.join(f).exists(), "{f} missing");
    }
    let o = bin()
        .args(["export", "--target", "pdp11", "--run"])
        .arg(&run)
        .arg("--out")
        .arg(&c)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr)
        .contains("unknown target \"pdp11\" (known: atmega328p, host)"));
    let o = bin()
        .args(["export", "--prefix", "9lives", "--run"])
        .arg(&run)
        .arg("--out")
        .arg(&c)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--prefix \"9lives\"") && e.contains("C identifier"), "{e}");
    let o = bin()
        .args(["export", "--calibration-episodes", "0", "--run"])
        .arg(&run)
        .arg("--out")
        .arg(&c)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    // raw-row embeddings (phi = []) train: their Fisher-vector products once panicked
    let o = bin()
        .args(["train", "--quiet", "--set", "network.phi=[]", "--set", "iterations=1", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(dir.join("raw-rows"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_stop_request_ends_a_long_iteration_within_the_grace_time() {
    let dir = std::env::temp_dir().join(format!("swarm-cli-grace-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("tiny.toml");
    // the first iteration checkpoints; the second never ends (a stall point)
    std::fs::write(&cfg, TINY_SWARM).unwrap();
    let run = dir.join("run");
    let o = bin()
        .args(["train", "--quiet", "--config"])
        .arg(&cfg)
        .arg("--set")
        .arg("iterations=1")
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut child = bin()
        .args(["train", "--quiet", "--set", "iterations=2", "--resume"])
        .arg(&run)
        .env("SWARM_BENCH_STOP_GRACE", "1")
        .env(swarm_bench::crash::STALL_AT, "iteration:start")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut err_pipe = child.stderr.take().unwrap();
    // wait for the stall, then ask the process to stop as SIGTERM from a scheduler would
    let mut seen = Vec::new();
    let mut buf = [0u8; 256];
    while !String::from_utf8_lossy(&seen).contains("stall point") {
        let n = std::io::Read::read(&mut err_pipe, &mut buf).unwrap();
        assert!(n > 0, "the run ended before its stall: {}", String::from_utf8_lossy(&seen));
        seen.extend(&buf[..n]);
    }
    let t = std::time::Instant::now();
    assert!(Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    std::io::Read::read_to_end(&mut err_pipe, &mut seen).unwrap();
    let status = child.wait().unwrap();
    let err = String::from_utf8_lossy(&seen);
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(err.contains("did not finish within 1 s"), "{err}");
    assert!(t.elapsed().as_secs() < 30, "the stop took {:?}", t.elapsed());
    assert_eq!(
        swarm_bench::train::RunDir::new(&run).checkpoint_iteration().unwrap(),
        1,
        "the last checkpoint is kept"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn sigint_checkpoints_and_exits_cleanly() {
    let dir = std::env::temp_dir().join(format!("swarm-cli-sigint-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("tiny.toml");
    std::fs::write(
        &cfg,
        TINY_SWARM
            .replace("iterations = 2", "iterations = 100000")
            .replace("checkpoint_every = 1", "checkpoint_every = 100000"),
    )
    .unwrap();
    let run = dir.join("run");
    let child = bin()
        .args(["train", "--quiet", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&run)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // wait until it is training, then interrupt it as Ctrl-C would
    let t = std::time::Instant::now();
    while !run.join("log.csv").exists() && t.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let st = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(st.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    // 130, as a shell reports a process ended by SIGINT, but only after the checkpoint
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("stopped after"), "{err}");
    assert!(run.join("checkpoint/state.bin").exists() && run.join("policy.safetensors").exists());
    std::fs::remove_dir_all(dir).unwrap();
}

/// `experiment slurm` writes a job-array script; its per-task command, run by hand with
/// `SLURM_ARRAY_TASK_ID` = 0..N-1, runs every run of the experiment exactly once.
#[test]
fn the_slurm_script_runs_every_run_once() {
    let dir = std::env::temp_dir().join(format!("swarm-cli-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("base.toml"),
        "iterations = 1\nenvs = 1\nsteps_per_env = 16\nrecord_agents = 2\n[env]\nkind = \
            \"swarm\"\n[env.scenario]\ntask = \"assemble\"\nepisode_length = \
            16\n[env.scenario.agents]\ncount = 2\n[[env.scenario.objects]]\nshape = \
            \"square\"\nsize = 0.1\ncount = 2\n[network]\nphi = [4]\nproprio = [4]\nhead = \
            [4]\n[trpo]\nvalue_minibatch = 8\nvalue_epochs = 1\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("tiny.toml"),
        "name = \"tiny\"\nbase = \"base.toml\"\nout = \"runs\"\nseeds = [1, 2, \
            3]\n[eval]\nepisodes = 1\n[[policies]]\nname = \"mean/max\"\n[[policies]]\nname = \
            \"max/max\"\n",
    )
    .unwrap();
    let o = bin()
        .current_dir(&dir)
        .args([
            "experiment",
            "slurm",
            "tiny.toml",
            "--shards",
            "4",
            "--cpus-per-task",
            "1",
            "--out",
            "tiny.slurm",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let script = std::fs::read_to_string(dir.join("tiny.slurm")).unwrap();
    assert!(
        script.contains("#SBATCH --array=0-3") && script.contains("#SBATCH --cpus-per-task=1"),
        "{script}"
    );
    // without a task id the script says how to run it
    let o = Command::new("bash")
        .arg(dir.join("tiny.slurm"))
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .unwrap();
    assert!(
        !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("SLURM_ARRAY_TASK_ID")
    );
    let mut started = Vec::new();
    for task in 0..4 {
        let o = Command::new("bash")
            .arg(dir.join("tiny.slurm"))
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "task {task}: {err}");
        started.extend(err.lines().filter(|l| l.contains(": starting")).map(String::from));
    }
    started.sort();
    assert_eq!(started.len(), 6, "six runs, each started once: {started:?}");
    started.dedup();
    assert_eq!(started.len(), 6, "{started:?}");
    let o = bin().current_dir(&dir).args(["experiment", "status", "tiny.toml"]).output().unwrap();
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("6 of 6 runs done"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // a portable script runs in the folder it is submitted from, with that folder's release build
    let o = bin()
        .current_dir(&dir)
        .args([
            "experiment",
            "slurm",
            "tiny.toml",
            "--shards",
            "2",
            "--portable",
            "--out",
            "portable.slurm",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let script = std::fs::read_to_string(dir.join("portable.slurm")).unwrap();
    assert!(
        script.contains("cd \"${SLURM_SUBMIT_DIR:-.}\"")
            && script.contains("target/release/swarm-bench"),
        "{script}"
    );
    assert!(!script.contains(&dir.display().to_string()), "no path of this machine: {script}");
    let o = Command::new("bash")
        .arg(dir.join("portable.slurm"))
        .env("SLURM_ARRAY_TASK_ID", "0")
        .env("SLURM_SUBMIT_DIR", &dir)
        .env_remove("SWARM_BENCH")
        .output()
        .unwrap();
    assert!(
        !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("build it first"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = Command::new("bash")
        .arg(dir.join("portable.slurm"))
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURM_SUBMIT_DIR", &dir)
        .env("SWARM_BENCH", env!("CARGO_BIN_EXE_swarm-bench"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = bin()
        .current_dir(&dir)
        .args(["experiment", "run", "tiny.toml", "--shard", "4/4"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("shard 4/4: shards are 0-based"));
    std::fs::remove_dir_all(dir).unwrap();
}
