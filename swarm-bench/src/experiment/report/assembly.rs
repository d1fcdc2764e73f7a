//! The assembly table of `summary.md`: runs judged by the final pair distance, learned and
//! assembled by it, with the median take-off.

use super::{fmt_mean, fmt_mean_std, fmt_range, ResultRow, RunStatus};
use crate::experiment::Experiment;

/// The table of the distance tasks: learned and assembled by the final pair distance.
pub(super) fn table(experiment: &Experiment, rows: &[ResultRow]) -> String {
    let mut s =
        "| policy | done | learned | assembled | final pair distance | range | eval return | \
            random distance | random return | take-off (env steps, median) \
            |\n|---|---|---|---|---|---|---|---|---|---|\n"
            .to_string();
    for p in &experiment.params.policies {
        let mine: Vec<&ResultRow> = rows.iter().filter(|r| r.policy == p.name).collect();
        let done: Vec<&&ResultRow> = mine.iter().filter(|r| r.status == RunStatus::Done).collect();
        let dist: Vec<f64> = done.iter().filter_map(|r| r.eval_pair_distance).collect();
        let ret: Vec<f64> = done.iter().filter_map(|r| r.eval_return).collect();
        let rdist: Vec<f64> = done.iter().filter_map(|r| r.random_pair_distance).collect();
        let rret: Vec<f64> = done.iter().filter_map(|r| r.random_return).collect();
        let mut take: Vec<u64> = done.iter().filter_map(|r| r.take_off_env_steps).collect();
        take.sort_unstable();
        s += &format!(
            "| {} | {}/{} | {}/{} | {}/{} | {} | {} | {} | {} | {} | {} |\n",
            p.name,
            done.len(),
            mine.len(),
            done.iter().filter(|r| r.learned == Some(true)).count(),
            done.len(),
            done.iter().filter(|r| r.assembled == Some(true)).count(),
            done.len(),
            fmt_mean_std(&dist),
            fmt_range(&dist),
            fmt_mean_std(&ret),
            fmt_mean(&rdist),
            fmt_mean(&rret),
            if take.is_empty() {
                "-".into()
            } else {
                format!("{} ({} of {})", take[take.len() / 2], take.len(), done.len())
            },
        );
    }
    s
}
