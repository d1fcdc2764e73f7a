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
    let st = bin().args(["rollout", "--policy", "constant", "--action", "1,0", "--steps", "20", "--out"]).arg(&out).status().unwrap();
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
    let o = bin().args(["rollout", "--scenario", "/nonexistent.toml", "--out", "/tmp/x.csv"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read /nonexistent.toml"));
    let o = bin().args(["rollout", "--action", "3,0", "--out", "/tmp/x.csv"]).output().unwrap();
    assert!(!o.status.success());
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
    let mut dec = gif::DecodeOptions::new().read_info(std::fs::File::open(&gif_path).unwrap()).unwrap();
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
