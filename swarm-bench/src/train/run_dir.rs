//! A run folder: the one place that names its files, holds its lock, finds its checkpoint and
//! says which of its policies is current.
//!
//! ```text
//! RUN/
//!   config.toml          the checked config, as TOML
//!   log.csv              one row per iteration
//!   checkpoint/          policy.safetensors, value.safetensors, state.bin (checkpoint.old/ and
//!                        checkpoint.tmp/ only while one replaces the other)
//!   policy.safetensors   the final networks, each saying its iteration
//!   value.safetensors
//!   betas.csv            softmax temperatures at the config's beta_snapshots
//!   eval.json            the trained policy against the random one (train, experiments)
//!   metadata.json        the experiment's record of the run (experiments)
//!   curve.svg, episode.gif   what `train` draws at the end
//!   run.lock             held while a process works in the folder
//! ```
//!
//! ```no_run
//! use swarm_bench::train::RunDir;
//! let run = RunDir::new("results/assembly/mean-max/seed-102");
//! let loaded = run.load()?;
//! println!("iteration {:?} of {}", loaded.iteration, loaded.config.iterations());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::{file_err, io_err, TrainConfig, TrainError};
use crate::rl::policy::GaussianPolicy;
use std::path::{Path, PathBuf};

/// A run folder (it need not exist yet).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunDir {
    path: PathBuf,
}

impl RunDir {
    /// The checked config.
    pub const CONFIG: &'static str = "config.toml";
    /// The log, a row per iteration.
    pub const LOG: &'static str = "log.csv";
    /// The policy network (in the folder: the final one; in a checkpoint: that checkpoint's).
    pub const POLICY: &'static str = "policy.safetensors";
    /// The value network (final, or in a checkpoint).
    pub const VALUE: &'static str = "value.safetensors";
    /// The trainer's state inside a checkpoint.
    pub const STATE: &'static str = "state.bin";
    /// The softmax temperatures at the config's `beta_snapshots`.
    pub const BETAS: &'static str = "betas.csv";
    /// The trained policy against the random one.
    pub const EVAL: &'static str = "eval.json";
    /// An experiment's record of the run.
    pub const METADATA: &'static str = "metadata.json";
    /// The learning curve `train` draws.
    pub const CURVE: &'static str = "curve.svg";
    /// The episode `train` renders.
    pub const EPISODE: &'static str = "episode.gif";
    /// The lock file.
    pub const LOCK: &'static str = "run.lock";
    /// The checkpoint folder.
    pub const CHECKPOINT: &'static str = "checkpoint";
    /// The previous checkpoint, while a new one replaces it.
    pub const CHECKPOINT_OLD: &'static str = "checkpoint.old";
    /// A checkpoint being written.
    pub const CHECKPOINT_TMP: &'static str = "checkpoint.tmp";

    /// The files that mean a folder holds a run, in any state a crash can leave it.
    pub const RUN_FILES: [&'static str; 7] = [
        Self::CONFIG,
        Self::LOG,
        Self::CHECKPOINT,
        Self::CHECKPOINT_OLD,
        Self::CHECKPOINT_TMP,
        Self::POLICY,
        Self::VALUE,
    ];

    /// The files only the holder of the lock writes (atomically, through a temporary
    /// `.NAME.XXXXXX` beside them).
    const LOCKED_FILES: [&'static str; 9] = [
        Self::CONFIG,
        Self::LOG,
        Self::POLICY,
        Self::VALUE,
        Self::EVAL,
        Self::METADATA,
        Self::CURVE,
        Self::EPISODE,
        Self::BETAS,
    ];

    /// The run folder at `path`.
    pub fn new(path: impl Into<PathBuf>) -> RunDir {
        RunDir { path: path.into() }
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The path of one of its files (one of the names above).
    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// The first of [`RunDir::RUN_FILES`] the folder holds: a new run must not start there (it
    /// would overwrite the log and drop the checkpoint), only a resume.
    pub fn run_file(&self) -> Option<&'static str> {
        Self::RUN_FILES.into_iter().find(|f| self.file(f).exists())
    }

    /// Takes the folder's lock (creating the folder if need be); [`TrainError::Locked`] while
    /// another process holds it. What killed writes of an earlier holder left is removed.
    pub fn lock(&self) -> Result<RunLock, TrainError> {
        let dir = &self.path;
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        let path = self.file(Self::LOCK);
        let f = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| io_err(&path, e))?;
        match f.try_lock() {
            Ok(()) => {
                self.remove_stale_temporaries().map_err(|e| io_err(dir, e))?;
                Ok(RunLock(f))
            }
            Err(std::fs::TryLockError::WouldBlock) => {
                Err(TrainError::Locked { path: dir.display().to_string() })
            }
            Err(std::fs::TryLockError::Error(e)) => Err(io_err(&path, e)),
        }
    }

    /// Whether another process holds the lock now.
    pub fn is_locked(&self) -> bool {
        let Ok(f) = std::fs::File::open(self.file(Self::LOCK)) else { return false };
        matches!(f.try_lock(), Err(std::fs::TryLockError::WouldBlock))
    }

    /// Removes what killed atomic writes of the locked files left: `.NAME.` and six letters or
    /// digits, the `atomic-write-file` crate's temporary names. Only the lock's holder calls it,
    /// so no write in progress is touched; other files are left alone.
    fn remove_stale_temporaries(&self) -> std::io::Result<()> {
        for entry in std::fs::read_dir(&self.path)? {
            let entry = entry?;
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            let temporary = Self::LOCKED_FILES.iter().any(|f| {
                name.strip_prefix('.')
                    .and_then(|n| n.strip_prefix(f))
                    .and_then(|n| n.strip_prefix('.'))
                    .is_some_and(|suffix| {
                        suffix.len() == 6 && suffix.bytes().all(|b| b.is_ascii_alphanumeric())
                    })
            });
            if temporary && entry.file_type()?.is_file() {
                std::fs::remove_file(entry.path())?;
            }
        }
        Ok(())
    }

    /// The folder a checkpoint is written into before it replaces the current one.
    pub(super) fn checkpoint_tmp(&self) -> PathBuf {
        self.file(Self::CHECKPOINT_TMP)
    }

    /// The current checkpoint's folder and the previous one's (which exists only while the
    /// current one is replaced).
    pub(super) fn checkpoint_slots(&self) -> [PathBuf; 2] {
        [self.file(Self::CHECKPOINT), self.file(Self::CHECKPOINT_OLD)]
    }

    /// The checkpoint folder: `checkpoint/`, or `checkpoint.old/` after a crash while replacing
    /// it.
    pub fn checkpoint(&self) -> Result<PathBuf, TrainError> {
        self.checkpoint_slots().into_iter().find(|p| p.join(Self::STATE).exists()).ok_or_else(
            || file_err(&self.path, "no checkpoint here (expected checkpoint/state.bin)"),
        )
    }

    /// The iteration the checkpoint was written after (read without building the run).
    pub fn checkpoint_iteration(&self) -> Result<usize, TrainError> {
        super::checkpoint::iteration_of(&self.checkpoint()?)
    }

    /// The config in `config.toml`, checked.
    pub fn read_config(&self) -> Result<TrainConfig, TrainError> {
        let path = self.file(Self::CONFIG);
        let text = std::fs::read_to_string(&path).map_err(|e| io_err(&path, e))?;
        TrainConfig::from_toml(&text, &[])
    }

    /// What the folder holds of its policy: the final file (and the iteration it records) and
    /// the checkpoint's iteration.
    pub fn policies(&self) -> Result<RunPolicies, TrainError> {
        let final_path = self.file(Self::POLICY);
        let final_file = match std::fs::read(&final_path) {
            Ok(b) => {
                let it = final_iteration(&final_path, &b)?;
                Some((b, it))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(io_err(&final_path, e)),
        };
        let checkpoint = match self.checkpoint() {
            Ok(dir) => Some((super::checkpoint::iteration_of(&dir)?, dir)),
            Err(_) => None,
        };
        Ok(RunPolicies { final_path, final_file, checkpoint })
    }

    /// The config and the current policy: `policy.safetensors` when it is of the checkpoint's
    /// iteration (or there is no checkpoint, as in kept results), else the checkpoint's. The
    /// final files carry the iteration they were written at ([`FINAL_ITERATION_KEY`]), so a
    /// final policy left behind by a crash is never taken for the newer one; one newer than the
    /// checkpoint is an error (the folder was edited by hand). A batch-divisor run's policy
    /// acts as the original's did ([`super::defect`]).
    pub fn load(&self) -> Result<LoadedRun, TrainError> {
        let config = self.read_config()?;
        let RunPolicies { final_path, final_file, checkpoint } = self.policies()?;
        let checkpoint_policy = |ci: usize, dir: &Path| {
            let p = dir.join(Self::POLICY);
            std::fs::read(&p).map(|b| (p.clone(), b, Some(ci))).map_err(|e| io_err(&p, e))
        };
        let (path, bytes, iteration, stale_final) = match (final_file, checkpoint) {
            (Some((b, fi)), None) => (final_path, b, fi, None),
            (Some((b, Some(fi))), Some((ci, _))) if fi == ci => (final_path, b, Some(fi), None),
            (Some((_, Some(fi))), Some((ci, _))) if fi > ci => {
                return Err(file_err(
                    &final_path,
                    format!(
                        "it is of iteration {fi}, the checkpoint of {ci}: the final files are \
                        newer than the last checkpoint, which training never writes"
                    ),
                ))
            }
            (Some((_, fi)), Some((ci, dir))) => {
                let was = fi.map_or("of an unknown iteration".to_string(), |f| {
                    format!(
                        "of \
                    iteration {f}"
                    )
                });
                let note = format!(
                    "{} is {was}, the checkpoint of iteration {ci} (a crash before the final files \
                        were written): using the checkpoint's policy",
                    final_path.display()
                );
                let (p, b, it) = checkpoint_policy(ci, &dir)?;
                (p, b, it, Some(note))
            }
            (None, Some((ci, dir))) => {
                let (p, b, it) = checkpoint_policy(ci, &dir)?;
                (p, b, it, None)
            }
            (None, None) => {
                return Err(file_err(
                    &self.path,
                    "no policy here (expected \
                policy.safetensors or checkpoint/)",
                ))
            }
        };
        let mut policy = GaussianPolicy::from_safetensors(&bytes)?;
        if policy.net().spec() != config.policy_spec() {
            return Err(file_err(&path, "the policy does not match the run's config"));
        }
        // the file holds the weights; the run's config says how its object mean acts
        config.defect_scales().act_policy(&mut policy)?;
        Ok(LoadedRun { config, policy, iteration, stale_final })
    }
}

impl AsRef<Path> for RunDir {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

/// The lock of a run folder ([`RunDir::lock`]: `run.lock`, an advisory file lock the OS drops
/// when the process ends, however it ends): while one process holds it, a second one is refused
/// instead of writing the same files.
pub struct RunLock(#[allow(dead_code, reason = "held for its lock")] std::fs::File);

/// A run folder's config and current policy, from [`RunDir::load`].
pub struct LoadedRun {
    /// The run's config.
    pub config: TrainConfig,
    /// The policy.
    pub policy: GaussianPolicy<f32>,
    /// The iteration it was written at, when known.
    pub iteration: Option<usize>,
    /// Set when `policy.safetensors` is older than the checkpoint (a crash after the last
    /// checkpoint, before the final files were renamed into place) and the checkpoint's policy
    /// was taken instead: what to tell the user.
    pub stale_final: Option<String>,
}

/// What a run folder holds of its policy ([`RunDir::policies`]), read once for
/// [`RunDir::load`] and the experiment runner.
pub struct RunPolicies {
    /// `policy.safetensors` of the folder.
    pub final_path: PathBuf,
    /// Its bytes and the iteration it records, when it exists.
    pub final_file: Option<(Vec<u8>, Option<usize>)>,
    /// The checkpoint's iteration and folder, when there is one.
    pub checkpoint: Option<(usize, PathBuf)>,
}

/// The metadata key of a run's final `policy.safetensors` and `value.safetensors` that holds
/// the iteration they were written at.
pub const FINAL_ITERATION_KEY: &str = "swarm_bench.iteration";

/// The iteration a final file says it was written at (`None` for files of swarm-bench 0.2).
pub fn final_iteration(path: &Path, bytes: &[u8]) -> Result<Option<usize>, TrainError> {
    let meta = dme::params::read_metadata(bytes).map_err(|e| file_err(path, e))?;
    meta.get(FINAL_ITERATION_KEY)
        .map(|v| {
            v.parse::<usize>().map_err(|_| {
                file_err(path, format!("{FINAL_ITERATION_KEY} = {v:?} is not an iteration"))
            })
        })
        .transpose()
}
