//! Snapshots of every softmax temperature (the paper's Fig. 11): after the iterations a
//! config's `beta_snapshots` names, and before the first, each beta of the policy and the value
//! network goes into the run's `betas.csv`, one row per (iteration, network, set, feature).
//!
//! The softmax M-embedding pools `sum_k softmax_k(beta * phi_k) phi_k` per feature (Eq. 5 of the
//! paper): a larger beta is more max-like, a smaller one more mean-like, so the change of each
//! beta from its initial value says which way training moved that feature.
//!
//! ```
//! use swarm_bench::train::BetaRow;
//! let rows = vec![
//!     BetaRow {
//!         iteration: 0,
//!         network: "value".into(),
//!         set: "objects".into(),
//!         feature: 0,
//!         beta: 4.0,
//!     },
//!     BetaRow {
//!         iteration: 50,
//!         network: "value".into(),
//!         set: "objects".into(),
//!         feature: 0,
//!         beta: 3.5,
//!     },
//! ];
//! let d = swarm_bench::train::beta_changes(&rows, 50);
//! assert_eq!(d, vec![(("value".to_string(), "objects".to_string()), vec![-0.5])]);
//! ```

use super::{file_err, io_err, RunDir, TrainError};
use dme::{Pooling, SetNetwork};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One temperature at one snapshot (a row of `betas.csv`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BetaRow {
    /// Iterations done when it was taken (0: the initial temperatures).
    pub iteration: usize,
    /// `"policy"` or `"value"`.
    pub network: String,
    /// The set's embedding: `"agents"` or `"objects"`.
    pub set: String,
    /// The feature (the column of phi).
    pub feature: usize,
    /// Its temperature.
    pub beta: f64,
}

/// Every softmax temperature of `net`, as rows of `network` at `iteration`.
fn rows_of(network: &str, net: &SetNetwork<f32>, iteration: usize) -> Vec<BetaRow> {
    let mut rows = Vec::new();
    for s in net.spec().sets.iter().filter(|s| s.pooling.contains(&Pooling::Softmax)) {
        let Ok(v) = net.param(&format!("{}.beta", s.name)) else { continue };
        rows.extend(v.iter().enumerate().map(|(feature, &b)| BetaRow {
            iteration,
            network: network.into(),
            set: s.name.clone(),
            feature,
            beta: b as f64,
        }));
    }
    rows
}

/// Adds the snapshot of `policy` and `value` at `iteration` to `DIR/betas.csv` (rewritten
/// atomically; not written for networks without a softmax embedding). Rows of this or a later
/// iteration are dropped first: a run resumed from an
/// earlier checkpoint takes those snapshots again, and they come out the same.
pub(super) fn record(
    dir: &RunDir,
    iteration: usize,
    policy: &SetNetwork<f32>,
    value: &SetNetwork<f32>,
) -> Result<(), TrainError> {
    let path = dir.file(RunDir::BETAS);
    let mut rows = if iteration > 0 && path.exists() { read_betas(&path)? } else { vec![] };
    rows.retain(|r| r.iteration < iteration);
    rows.extend(rows_of("policy", policy, iteration));
    rows.extend(rows_of("value", value, iteration));
    if rows.is_empty() {
        // no softmax embedding: nothing to keep
        return Ok(());
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in &rows {
        w.serialize(r).map_err(|e| file_err(&path, e))?;
    }
    let bytes = w.into_inner().map_err(|e| file_err(&path, e))?;
    crate::store::write_atomic(&path, &bytes).map_err(|e| io_err(&path, e))
}

/// Reads a `betas.csv`.
pub fn read_betas(path: &Path) -> Result<Vec<BetaRow>, TrainError> {
    let mut r = csv::Reader::from_path(path).map_err(|e| file_err(path, e))?;
    let rows =
        r.deserialize().collect::<Result<Vec<BetaRow>, _>>().map_err(|e| file_err(path, e))?;
    if let Some(bad) = rows.iter().find(|r| !r.beta.is_finite()) {
        return Err(file_err(
            path,
            format!(
                "iteration {} {} {} feature {}: beta is not finite",
                bad.iteration, bad.network, bad.set, bad.feature
            ),
        ));
    }
    Ok(rows)
}

/// Per (network, set), in file order: every feature's beta at `iteration` minus its initial
/// value (iteration 0). Features missing at either snapshot are left out.
pub fn beta_changes(rows: &[BetaRow], iteration: usize) -> Vec<((String, String), Vec<f64>)> {
    let initial: std::collections::HashMap<(&str, &str, usize), f64> = rows
        .iter()
        .filter(|r| r.iteration == 0)
        .map(|r| ((r.network.as_str(), r.set.as_str(), r.feature), r.beta))
        .collect();
    let mut out: Vec<((String, String), Vec<f64>)> = Vec::new();
    for r in rows.iter().filter(|r| r.iteration == iteration) {
        let Some(start) = initial.get(&(r.network.as_str(), r.set.as_str(), r.feature)) else {
            continue;
        };
        let key = (r.network.clone(), r.set.clone());
        let d = r.beta - start;
        match out.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(d),
            None => out.push((key, vec![d])),
        }
    }
    out
}
