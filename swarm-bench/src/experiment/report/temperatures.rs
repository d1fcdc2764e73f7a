//! How the softmax temperatures moved (the paper's Fig. 11): for every policy whose finished
//! runs kept `betas.csv` ([`crate::train::RunDir::BETAS`], from the config's `beta_snapshots`),
//! every beta's change from its initial value at each snapshot, per network (policy, value) and
//! set (agents, objects), pooled over seeds; and the paper's two claims as numbers, per seed:
//! the value network's mean |delta beta| over the policy network's, and the share of negative
//! changes (towards the mean) in the value network's object set.

use super::{ResultRow, RunCurve, RunStatus};
use crate::experiment::file::Experiment;
use crate::experiment::ExperimentError;
use crate::rl::stats::mean_std;
use crate::train::{beta_changes, read_betas, BetaRow, RunDir};
use std::path::PathBuf;

/// The networks and sets in the order of the tables and panels.
const PANELS: [(&str, &str); 4] =
    [("policy", "agents"), ("policy", "objects"), ("value", "agents"), ("value", "objects")];

/// "1 seed", "5 seeds".
fn seeds(n: usize) -> String {
    format!("{n} seed{}", if n == 1 { "" } else { "s" })
}

/// Mean of |x|.
fn mean_abs(v: &[f64]) -> f64 {
    v.iter().map(|x| x.abs()).sum::<f64>() / v.len() as f64
}

/// The changes of one (network, set) at `iteration`.
fn changes(rows: &[BetaRow], iteration: usize, network: &str, set: &str) -> Vec<f64> {
    beta_changes(rows, iteration)
        .into_iter()
        .find(|((n, s), _)| n == network && s == set)
        .map(|(_, v)| v)
        .unwrap_or_default()
}

/// The section of `summary.md` and (with `viz`) the histogram files, one per policy.
pub(super) fn section(
    experiment: &Experiment,
    gathered: &[(ResultRow, RunCurve)],
) -> Result<(String, Vec<PathBuf>), ExperimentError> {
    let mut s = String::new();
    #[cfg_attr(not(feature = "viz"), allow(unused_mut))] // the histograms are pushed with `viz`
    let mut written = Vec::new();
    for p in &experiment.params.policies {
        let mut runs: Vec<(u64, Vec<BetaRow>)> = Vec::new();
        for spec in experiment.runs.iter().filter(|r| r.policy == p.name) {
            let done = gathered.iter().any(|(r, _)| {
                r.policy == p.name && r.seed == spec.seed && r.status == RunStatus::Done
            });
            let path = spec.dir.file(RunDir::BETAS);
            if done && path.exists() {
                runs.push((spec.seed, read_betas(&path)?));
            }
        }
        let Some((_, first)) = runs.first() else { continue };
        let mut snapshots: Vec<usize> =
            first.iter().map(|r| r.iteration).filter(|&i| i > 0).collect();
        snapshots.sort_unstable();
        snapshots.dedup();
        let Some(&last) = snapshots.last() else { continue };
        s += &format!(
            "\n## {}: softmax temperatures ({})\n\nEvery beta's change from its initial value \
                after {} iterations, pooled over seeds: mean |delta beta| (share of negative \
                changes, towards the mean).\n\n| network | set |",
            p.name,
            seeds(runs.len()),
            snapshots.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
        );
        for it in &snapshots {
            s += &format!(" {it} |");
        }
        s += &format!("\n|---|---|{}\n", "---|".repeat(snapshots.len()));
        let mut panels = Vec::new();
        for (network, set) in PANELS {
            let mut line = format!("| {network} | {set} |");
            let mut series = Vec::new();
            for &it in &snapshots {
                let all: Vec<f64> =
                    runs.iter().flat_map(|(_, rows)| changes(rows, it, network, set)).collect();
                if all.is_empty() {
                    line += " - |";
                    continue;
                }
                let negative = all.iter().filter(|d| **d < 0.0).count() as f64 / all.len() as f64;
                line += &format!(" {:.4} ({:.0} %) |", mean_abs(&all), 100.0 * negative);
                series.push((format!("after {it} iterations"), all));
            }
            if !series.is_empty() {
                s += &line;
                s += "\n";
                panels.push((format!("{network} network, {set}"), series));
            }
        }
        s += &format!(
            "\nThe paper's claims after {last} iterations, per seed: the value network's mean \
                |delta beta| over the policy network's (both sets), and the share of the value \
                network's object-set changes that are negative:\n\n| seed | value / policy | value \
                objects negative |\n|---|---|---|\n"
        );
        let (mut ratios, mut shares) = (Vec::new(), Vec::new());
        for (seed, rows) in &runs {
            let of = |network: &str| {
                let v: Vec<f64> = ["agents", "objects"]
                    .iter()
                    .flat_map(|set| changes(rows, last, network, set))
                    .collect();
                (!v.is_empty()).then(|| mean_abs(&v))
            };
            let ratio = match (of("value"), of("policy")) {
                (Some(v), Some(p)) if p > 0.0 => Some(v / p),
                _ => None,
            };
            let objects = changes(rows, last, "value", "objects");
            let share = (!objects.is_empty()).then(|| {
                objects.iter().filter(|d| **d < 0.0).count() as f64 / objects.len() as f64
            });
            ratios.extend(ratio);
            shares.extend(share);
            s += &format!(
                "| {seed} | {} | {} |\n",
                ratio.map_or("-".into(), |r| format!("{r:.1}")),
                share.map_or("-".into(), |v| format!("{:.0} %", 100.0 * v))
            );
        }
        if let (Some((r, rsd)), Some((v, vsd))) = (mean_std(&ratios), mean_std(&shares)) {
            s += &format!(
                "| mean ± std | {r:.1} ± {rsd:.1} | {:.0} ± {:.0} % |\n",
                100.0 * v,
                100.0 * vsd
            );
        }
        #[cfg(feature = "viz")]
        {
            let path =
                experiment.out.join(format!("temperatures-{}.svg", p.name.replace('/', "-")));
            let title = format!(
                "{} {}: change of every beta from its initial value, {}",
                experiment.params.name,
                p.name,
                seeds(runs.len())
            );
            crate::viz::chart::plot_histogram_panels(&panels, 24, "delta beta", &title, &path)
                .map_err(|e| ExperimentError::content(&path, e))?;
            written.push(path);
        }
        #[cfg(not(feature = "viz"))]
        drop(panels);
    }
    Ok((s, written))
}
