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
