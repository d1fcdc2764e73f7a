//! The push table of `summary.md`: pushing is judged by its return, so the return is the
//! result (with the final pair distance for how far apart the squares ended).

use super::{fmt_mean, fmt_mean_std, fmt_range, ResultRow, RunStatus};
use crate::experiment::Experiment;

/// The push table: pushing has no assembly, take-off or distance criterion, so the return is
/// the result.
pub(super) fn table(experiment: &Experiment, rows: &[ResultRow]) -> String {
    let mut s = "| policy | done | learned | eval return | range | random return | final pair \
        distance |\n|---|---|---|---|---|---|---|\n"
        .to_string();
    for p in &experiment.params.policies {
        let done: Vec<&ResultRow> =
            rows.iter().filter(|r| r.policy == p.name && r.status == RunStatus::Done).collect();
        let all = rows.iter().filter(|r| r.policy == p.name).count();
        let ret: Vec<f64> = done.iter().filter_map(|r| r.eval_return).collect();
        let rret: Vec<f64> = done.iter().filter_map(|r| r.random_return).collect();
        let dist: Vec<f64> = done.iter().filter_map(|r| r.eval_pair_distance).collect();
        s += &format!(
            "| {} | {}/{all} | {}/{} | {} | {} | {} | {} |\n",
            p.name,
            done.len(),
            done.iter().filter(|r| r.learned == Some(true)).count(),
            done.len(),
            fmt_mean_std(&ret),
            fmt_range(&ret),
            fmt_mean(&rret),
            fmt_mean_std(&dist),
        );
    }
    s
}
