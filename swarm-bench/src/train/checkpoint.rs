//! Checkpoints that resume bit for bit: policy and value as safetensors, and `state.bin` with
//! the trainer's state (iteration, random stream, Adam moments, config) and every env's state,
//! episodes in progress included. A checkpoint replaces the last one atomically.

use super::{file_err, io_err, RunDir, TrainConfig, TrainError, Trainer};
use crate::rl::env::{SampleError, TrainEnv};
use crate::rl::policy::GaussianPolicy;
use crate::rl::rollout::SlotState;
use dme::optim::Adam;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The version of `state.bin`'s layout. Older versions are refused: version 1 (swarm-bench
/// 0.1) has the 0.1 config and env layout, version 2 (0.2) worlds without the settle stage,
/// version 3 no record of the value fit that runs beside the next sampling, version 4 env
/// snapshots without their checksum, version 5 the physics engine's sets themselves (now each
/// env's episode is its random stream and its actions, replayed on resume), version 6 env
/// snapshots without the sensing stream; a run resumed from any of them would not continue as
/// it started.
pub const STATE_FORMAT: u32 = 7;

/// The trainer's state in a checkpoint (beside the two safetensors files). `format` comes
/// first, so any version's file can be told apart before the rest is read.
#[derive(Serialize, Deserialize)]
pub(super) struct TrainerState {
    format: u32,
    config_toml: String,
    iteration: usize,
    env_steps: u64,
    failures: usize,
    wall: f64,
    rng: ChaCha8Rng,
    adam: Adam,
    slots: Vec<(Vec<u8>, SlotState)>,
    fit_report: Option<super::trainer::FitReport>,
}

impl Trainer {
    /// Writes a checkpoint into `dir/checkpoint/` (policy.safetensors, value.safetensors,
    /// state.bin) atomically: the files go into a fresh folder that then replaces the old one,
    /// so a crash leaves the previous checkpoint whole (as `checkpoint/` or `checkpoint.old/`).
    /// The running value fit is waited for first.
    pub fn save_checkpoint(&mut self, dir: &RunDir) -> Result<(), TrainError> {
        self.finish_value_fit()?;
        let tmp = dir.checkpoint_tmp();
        let [cur, old] = dir.checkpoint_slots();
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| io_err(&tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| io_err(&tmp, e))?;
        let slots = self
            .slots
            .iter()
            .map(|s| Ok((s.env.snapshot()?, s.state.clone())))
            .collect::<Result<Vec<_>, SampleError>>()?;
        let state = TrainerState {
            format: STATE_FORMAT,
            config_toml: self.config.to_toml(),
            iteration: self.iteration,
            env_steps: self.env_steps,
            failures: self.failures,
            wall: self.wall,
            rng: self.rng.clone(),
            adam: self.adam.clone(),
            slots,
            fit_report: self.fit_report.clone(),
        };
        let files: [(&str, Vec<u8>); 3] = [
            (RunDir::POLICY, self.policy.to_safetensors()?),
            (RunDir::VALUE, self.value.to_safetensors()?),
            (RunDir::STATE, postcard::to_stdvec(&state).map_err(|e| file_err(&tmp, e))?),
        ];
        for (name, bytes) in files {
            let p = tmp.join(name);
            let mut f = std::fs::File::create(&p).map_err(|e| io_err(&p, e))?;
            std::io::Write::write_all(&mut f, &bytes).map_err(|e| io_err(&p, e))?;
            f.sync_all().map_err(|e| io_err(&p, e))?;
        }
        dme::atomic::sync_dir(&tmp.join(RunDir::STATE)).map_err(|e| io_err(&tmp, e))?;
        crate::crash::crash_point("checkpoint:written");
        if cur.exists() {
            if old.exists() {
                std::fs::remove_dir_all(&old).map_err(|e| io_err(&old, e))?;
            }
            std::fs::rename(&cur, &old).map_err(|e| io_err(&cur, e))?;
            crate::crash::crash_point("checkpoint:between-renames");
        }
        std::fs::rename(&tmp, &cur).map_err(|e| io_err(&tmp, e))?;
        dme::atomic::sync_dir(&cur).map_err(|e| io_err(&cur, e))?;
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| io_err(&old, e))?;
        }
        Ok(())
    }

    /// Continues a run from its checkpoint (`checkpoint/`, or `checkpoint.old/` after a crash in
    /// the swap); a run that stopped before its first checkpoint starts again from its
    /// `config.toml`. Every part of the state is checked against the config first. `overrides`
    /// may change only `iterations`, `checkpoint_every` and `max_failures` (anything else would
    /// change the run).
    pub fn resume(run: &RunDir, overrides: &[String]) -> Result<Self, TrainError> {
        Self::resume_impl(run, overrides, None)
    }

    /// [`Trainer::resume`] for a run on envs of your own ([`Trainer::with_envs`]); their states
    /// are restored from the checkpoint.
    pub fn resume_with_envs(
        run: &RunDir,
        overrides: &[String],
        envs: Vec<Box<dyn TrainEnv>>,
    ) -> Result<Self, TrainError> {
        Self::resume_impl(run, overrides, Some(envs))
    }

    fn resume_impl(
        run: &RunDir,
        overrides: &[String],
        envs: Option<Vec<Box<dyn TrainEnv>>>,
    ) -> Result<Self, TrainError> {
        for o in overrides {
            let key = o.split('=').next().unwrap_or("").trim();
            if !["iterations", "checkpoint_every", "max_failures"].contains(&key) {
                return Err(TrainError::Config(format!(
                    "override {key}: only iterations, checkpoint_every and max_failures can change \
                        when resuming"
                )));
            }
        }
        let dir = match run.checkpoint() {
            Ok(d) => d,
            // a run that stopped before its first checkpoint starts again from its config (the
            // same seed: the same run)
            Err(e) => {
                let cfg = run.file(RunDir::CONFIG);
                let Ok(text) = std::fs::read_to_string(&cfg) else { return Err(e) };
                let config = TrainConfig::from_toml(&text, overrides)?;
                return match envs {
                    Some(envs) => Trainer::with_envs(config, envs),
                    None => Trainer::new(config),
                };
            }
        };
        let state = read_state(&dir)?;
        let config = TrainConfig::from_toml(&state.config_toml, overrides)?;
        let mut t = match envs {
            Some(envs) => Trainer::with_envs(config, envs)?,
            None => Trainer::new(config)?,
        };
        let read = |name: &str| {
            let p = dir.join(name);
            std::fs::read(&p).map_err(|e| io_err(&p, e))
        };
        let policy = GaussianPolicy::from_safetensors(&read(RunDir::POLICY)?)?;
        t.policy.set_params(&policy.params())?;
        // the observation statistics so far (a run with `network.obs_norm`); a checkpoint
        // without them, of a run that has them, would not continue as it started
        if t.policy.obs_norm().is_some() != policy.obs_norm().is_some() {
            return Err(file_err(
                &dir.join(RunDir::POLICY),
                "the checkpoint's policy and the config disagree on network.obs_norm",
            ));
        }
        t.policy.set_obs_norm(policy.obs_norm().cloned())?;
        t.value.load_params_safetensors(&read(RunDir::VALUE)?)?;
        let state_path = dir.join(RunDir::STATE);
        if state.slots.len() != t.slots.len() {
            return Err(file_err(
                &state_path,
                format!("{} env states for {} envs", state.slots.len(), t.slots.len()),
            ));
        }
        let damaged = |m: String| file_err(&state_path, format!("{m}: the checkpoint is damaged"));
        let (record, max_len) =
            (t.config.record_agents(), crate::sim::scenario::MAX_EPISODE_LENGTH);
        for (i, (slot, (bytes, st))) in t.slots.iter_mut().zip(state.slots).enumerate() {
            slot.env.restore(&bytes)?;
            // what the sampler indexes with must fit the env it was restored into
            let n = slot.env.n_agents();
            if st.recorded.len() > record.min(n)
                || st.recorded.windows(2).any(|w| w[0] >= w[1])
                || st.recorded.iter().any(|&a| a >= n)
            {
                let shown: Vec<usize> = st.recorded.iter().copied().take(8).collect();
                let more = if st.recorded.len() > 8 {
                    format!(" and {} more", st.recorded.len() - 8)
                } else {
                    String::new()
                };
                return Err(damaged(format!(
                    "env {i} records agents {shown:?}{more} of {n} (at most {record}, increasing)"
                )));
            }
            if !st.episode_return.is_finite() || st.episode_length > max_len {
                return Err(damaged(format!(
                    "env {i} is {} steps into an episode with return {}",
                    st.episode_length, st.episode_return
                )));
            }
            slot.state = st;
        }
        state
            .adam
            .validate_for(t.value.num_params())
            .map_err(|e| damaged(format!("the value fit's Adam state: {e}")))?;
        if state.wall.is_nan()
            || state.wall < 0.0
            || state.env_steps
                != (state.iteration as u64)
                    .saturating_mul((t.config.envs() * t.config.steps_per_env()) as u64)
        {
            return Err(damaged(format!(
                "iteration {}, {} env steps, {} s",
                state.iteration, state.env_steps, state.wall
            )));
        }
        if let Some(r) = &state.fit_report {
            if r.loss.is_some_and(|l| !l.is_finite()) || !r.seconds.is_finite() {
                return Err(damaged("the last value fit's report is not finite".into()));
            }
        }
        t.adam = state.adam;
        t.rng = state.rng;
        t.iteration = state.iteration;
        t.env_steps = state.env_steps;
        t.failures = state.failures;
        t.wall = state.wall;
        t.fit_report = state.fit_report;
        Ok(t)
    }
}

/// The iteration the checkpoint in folder `dir` was written after.
pub(super) fn iteration_of(dir: &Path) -> Result<usize, TrainError> {
    Ok(read_state(dir)?.iteration)
}

/// `state.bin` of a checkpoint folder, its format checked first.
fn read_state(dir: &Path) -> Result<TrainerState, TrainError> {
    let p = dir.join(RunDir::STATE);
    let bytes = std::fs::read(&p).map_err(|e| io_err(&p, e))?;
    let unreadable =
        |e: postcard::Error| file_err(&p, format!("cannot read the trainer state: {e}"));
    let format: u32 = postcard::take_from_bytes(&bytes).map(|(f, _)| f).map_err(unreadable)?;
    if format != STATE_FORMAT {
        let what = if format < STATE_FORMAT { "an older" } else { "a newer" };
        return Err(file_err(
            &p,
            format!(
                "the checkpoint was written by {what} swarm-bench (state format {format}; this \
                one reads {STATE_FORMAT}): resume it with that version"
            ),
        ));
    }
    postcard::from_bytes(&bytes).map_err(unreadable)
}
