//! From a trained run to a policy a Kilobot-class robot can run: the policy's mean action as an
//! int8 network ([`dme::quant`]), its activation scales calibrated on observations recorded
//! while the f32 policy acts, written as C99 (`swarm-bench export --format c`).
//!
//! ```no_run
//! use swarm_bench::export::{export_run, ExportParams};
//! let report = export_run(
//!     "results/assembly/mean-max/seed-102".as_ref(),
//!     "policy-c".as_ref(),
//!     &ExportParams::default(),
//! )?;
//! println!("{} bytes of tables", report.table_bytes);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod record;

pub use record::{action_errors, record_observations, ActionErrors};

use crate::rl::policy::GaussianPolicy;
use crate::sim::sensing::SensingMode;
use crate::train::{RunDir, TrainConfig, TrainError};
use dme::quant::{QuantizedNetwork, TargetLimits, ATMEGA328P, HOST};
use dme::NetworkInput;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of an export.
#[derive(Debug, Error)]
pub enum ExportError {
    /// The run could not be loaded or its episodes not played.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// The network cannot be quantised, or does not fit the target.
    #[error(transparent)]
    Network(#[from] dme::Error),
    /// An unknown target or format, or a bad setting.
    #[error("export: {0}")]
    Params(String),
    /// A prefix (`--prefix`) that is not a C identifier: the symbols and file names start
    /// with it as given.
    #[error(
        "export: --prefix {0:?} is not a C identifier (a letter, then letters, digits and '_')"
    )]
    Prefix(String),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

/// Settings of an export.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportParams {
    /// `"atmega328p"` (a Kilobot's microcontroller, default) or `"host"`.
    pub target: String,
    /// The start of the C symbols and the files' names. Default `"policy"`.
    pub prefix: String,
    /// Episodes of the run's scenario whose observations calibrate the scales. Default 4.
    pub calibration_episodes: usize,
    /// Their seed (other than the evaluation's 1000). Default 3000.
    pub calibration_seed: u64,
}

impl Default for ExportParams {
    fn default() -> Self {
        ExportParams {
            target: "atmega328p".into(),
            prefix: "policy".into(),
            calibration_episodes: 4,
            calibration_seed: 3000,
        }
    }
}

impl ExportParams {
    /// Checks the target and the prefix; returns the target's limits.
    pub fn check(&self) -> Result<TargetLimits, ExportError> {
        let p = &self.prefix;
        let identifier = p.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !identifier {
            return Err(ExportError::Prefix(p.clone()));
        }
        target(&self.target)
    }
}

/// The targets by name.
pub fn target(name: &str) -> Result<TargetLimits, ExportError> {
    match name {
        "atmega328p" => Ok(ATMEGA328P),
        "host" => Ok(HOST),
        other => {
            Err(ExportError::Params(format!("unknown target {other:?} (known: atmega328p, host)")))
        }
    }
}

/// What an export wrote (`export.json` beside the C files).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExportReport {
    /// The run exported.
    pub run: PathBuf,
    /// The target whose limits were checked.
    pub target: String,
    /// The header and the source.
    pub files: Vec<PathBuf>,
    /// The observation mode the policy was trained with (`full` or `kilobot`).
    pub sensing_mode: String,
    /// Bytes of the constant tables (flash).
    pub table_bytes: usize,
    /// Bytes of the static buffers (RAM).
    pub buffer_bytes: usize,
    /// Parameters of the exported network (the mean action's).
    pub parameters: usize,
    /// Observations the scales were calibrated on.
    pub calibration_samples: usize,
    /// Per set input (and `flat`), the scale of its int8 values: `x ≈ scale * q`.
    pub input_scales: Vec<(String, f64)>,
    /// The scale of the int8 actions.
    pub output_scale: f64,
    /// Every layer, in the order they run: its name, `[outputs, inputs]` and bytes of tables.
    pub layers: Vec<(String, [usize; 2], usize)>,
}

/// The int8 network of `policy`'s mean action, calibrated on `calibration`.
pub fn quantize_policy(
    policy: &GaussianPolicy<f32>,
    calibration: &[NetworkInput<f32>],
) -> Result<QuantizedNetwork, ExportError> {
    if policy.obs_norm().is_some() {
        // the int8 network would have to take the normalisation into its first layers
        return Err(ExportError::Params(
            "a policy trained with network.obs_norm = true cannot be exported yet: the integer \
             network has no observation normalisation"
                .into(),
        ));
    }
    let mean = policy.net().with_outputs(0..policy.act_dim())?;
    Ok(QuantizedNetwork::quantize(&mean, calibration)?)
}

/// A run's config and policy quantised for export, with the observations it was calibrated on.
pub fn quantize_run(
    run: &Path,
    params: &ExportParams,
) -> Result<(TrainConfig, GaussianPolicy<f32>, QuantizedNetwork, usize), ExportError> {
    if params.calibration_episodes == 0 {
        return Err(ExportError::Params("calibration_episodes must be >= 1".into()));
    }
    let loaded = RunDir::new(run).load()?;
    let calibration = record_observations(
        &loaded.config,
        &loaded.policy,
        params.calibration_episodes,
        params.calibration_seed,
    )?;
    let samples = calibration.iter().map(|c| c.batch_size()).sum();
    let q = quantize_policy(&loaded.policy, &calibration)?;
    Ok((loaded.config, loaded.policy, q, samples))
}

/// Exports a run's policy as C99 into `out` (`PREFIX.h`, `PREFIX.c`, `export.json`), each
/// file written atomically.
pub fn export_run(
    run: &Path,
    out: &Path,
    params: &ExportParams,
) -> Result<ExportReport, ExportError> {
    params.check()?;
    let (config, _, q, calibration_samples) = quantize_run(run, params)?;
    write_c(run, out, params, &config, &q, calibration_samples)
}

/// Writes an already quantised run's policy as C99 into `out` (what [`export_run`] does after
/// quantising), so that a caller who also checks the integer policy calibrates once.
pub fn write_c(
    run: &Path,
    out: &Path,
    params: &ExportParams,
    config: &TrainConfig,
    q: &QuantizedNetwork,
    calibration_samples: usize,
) -> Result<ExportReport, ExportError> {
    let limits = params.check()?;
    let c = q.to_c(&params.prefix, &limits)?;
    std::fs::create_dir_all(out)
        .map_err(|source| ExportError::Io { path: out.to_path_buf(), source })?;
    let header = out.join(format!("{}.h", params.prefix));
    let source = out.join(format!("{}.c", params.prefix));
    let mut input_scales: Vec<(String, f64)> =
        q.sets().iter().map(|s| (s.name.clone(), s.in_scale)).collect();
    if let Some(f) = q.flat() {
        input_scales.push(("flat".into(), f.in_scale));
    }
    let mode = config.scenario().map_or(SensingMode::Full, |s| s.sensing.mode);
    let report = ExportReport {
        run: run.to_path_buf(),
        target: params.target.clone(),
        files: vec![header.clone(), source.clone()],
        sensing_mode: format!("{mode:?}").to_lowercase(),
        table_bytes: c.table_bytes,
        buffer_bytes: c.buffer_bytes,
        parameters: q.layers().map(|l| l.weights.len() + l.bias.len()).sum(),
        calibration_samples,
        input_scales,
        output_scale: q.output_scale(),
        layers: q
            .layers()
            .zip(&c.layer_table_bytes)
            .map(|(l, (_, bytes))| (l.name.clone(), [l.dout, l.din], *bytes))
            .collect(),
    };
    let json = serde_json::to_string_pretty(&report).expect("a report serialises");
    for (path, text) in
        [(&header, &c.header), (&source, &c.source), (&out.join("export.json"), &json)]
    {
        crate::store::write_atomic(path, text.as_bytes())
            .map_err(|source| ExportError::Io { path: path.clone(), source })?;
    }
    Ok(report)
}
