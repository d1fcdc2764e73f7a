//! Inputs several tests, examples and fuzz targets share.

use std::path::PathBuf;

/// The `swarm-bench` binary cargo built beside the running test (tests run the CLI as users do).
pub fn swarm_bench_bin() -> PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    let name = format!("swarm-bench{}", std::env::consts::EXE_SUFFIX);
    exe.ancestors()
        .skip(1)
        .take(3)
        .map(|d| d.join(&name))
        .find(|p| p.exists())
        .expect("cargo builds the swarm-bench binary for tests")
}

/// A fresh, empty folder under the system's temporary folder, named by the test process and
/// `name` (test binaries run side by side, each in its own process).
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dme-suite-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("the temporary folder is writable");
    d
}

/// A small swarm training run as TOML: one `[[objects]]` group of squares of 0.1 m and a DME
/// policy whose phi, proprioception and head layers are all `width` wide. The default is the
/// smallest run: 1 env of 2 agents and 1 square, 8 env steps per iteration, 2 iterations with a
/// checkpoint at the end, a mean/softmax policy of width 4. Tests make their variants by
/// setting fields, or with `str::replace` on the text.
#[derive(Clone, Debug)]
pub struct TinyRun {
    /// `seed`. Default 3.
    pub seed: u64,
    /// `iterations`. Default 2.
    pub iterations: usize,
    /// `envs`. Default 1.
    pub envs: usize,
    /// `steps_per_env`. Default 8.
    pub steps_per_env: usize,
    /// `record_agents`. Default 2.
    pub record_agents: usize,
    /// `checkpoint_every`. Default 2.
    pub checkpoint_every: usize,
    /// `env.scenario.task`. Default `"assemble"`.
    pub task: &'static str,
    /// `env.scenario.episode_length`. Default 6.
    pub episode_length: usize,
    /// Agents. Default 2.
    pub agents: usize,
    /// Squares. Default 1.
    pub objects: usize,
    /// `network.agents_pooling`. Default `"mean"`.
    pub agents_pooling: &'static str,
    /// `network.objects_pooling`. Default `"softmax"`.
    pub objects_pooling: &'static str,
    /// Width of every layer. Default 4.
    pub width: usize,
    /// `trpo.value_minibatch`. Default 4.
    pub value_minibatch: usize,
    /// `trpo.value_epochs`. Default 1.
    pub value_epochs: usize,
}

impl Default for TinyRun {
    fn default() -> Self {
        TinyRun {
            seed: 3,
            iterations: 2,
            envs: 1,
            steps_per_env: 8,
            record_agents: 2,
            checkpoint_every: 2,
            task: "assemble",
            episode_length: 6,
            agents: 2,
            objects: 1,
            agents_pooling: "mean",
            objects_pooling: "softmax",
            width: 4,
            value_minibatch: 4,
            value_epochs: 1,
        }
    }
}

impl TinyRun {
    /// 2 envs of 3 agents and 2 squares, 24 env steps, 4 iterations, checkpoints every 2.
    pub fn small_swarm() -> Self {
        TinyRun {
            seed: 7,
            iterations: 4,
            envs: 2,
            steps_per_env: 24,
            episode_length: 20,
            agents: 3,
            objects: 2,
            width: 8,
            value_minibatch: 16,
            value_epochs: 2,
            ..TinyRun::default()
        }
    }

    /// The run config's text.
    pub fn toml(&self) -> String {
        let TinyRun {
            seed, iterations, envs, steps_per_env, record_agents, checkpoint_every, ..
        } = self;
        let (task, length, agents, objects) =
            (self.task, self.episode_length, self.agents, self.objects);
        let (ap, op, w, vm, ve) = (
            self.agents_pooling,
            self.objects_pooling,
            self.width,
            self.value_minibatch,
            self.value_epochs,
        );
        format!(
            "seed = {seed}\niterations = {iterations}\nenvs = {envs}\nsteps_per_env = \
             {steps_per_env}\nrecord_agents = {record_agents}\n\
             checkpoint_every = {checkpoint_every}\n\n[env]\nkind = \
             \"swarm\"\n[env.scenario]\ntask = \"{task}\"\n\
             episode_length = {length}\n[env.scenario.agents]\ncount = \
             {agents}\n[[env.scenario.objects]]\nshape = \"square\"\n\
             size = 0.1\ncount = {objects}\n\n[network]\nagents_pooling = \
             \"{ap}\"\nobjects_pooling = \"{op}\"\nphi = [{w}]\n\
             proprio = [{w}]\nhead = [{w}]\n\n[trpo]\nvalue_minibatch = {vm}\nvalue_epochs = {ve}\n"
        )
    }
}

/// `bytes` (a safetensors file) with `from` replaced by `to` inside its header's metadata (both
/// as they read unescaped: the metadata values are JSON strings) and the length prefix fixed.
pub fn edit_header(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
    let esc = |t: &str| {
        let e = serde_json::to_string(t).expect("serialises");
        e[1..e.len() - 1].to_string()
    };
    let n = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) as usize;
    let header = std::str::from_utf8(&bytes[8..8 + n]).expect("UTF-8 header").replacen(
        &esc(from),
        &esc(to),
        1,
    );
    let mut out = (header.len() as u64).to_le_bytes().to_vec();
    out.extend(header.as_bytes());
    out.extend(&bytes[8 + n..]);
    out
}
