//! The segregation summary (the paper's Figs. 9 and 10): per policy the return against the
//! random policy's, the final within-group spread (how tightly each type is gathered) and the
//! distance between the two types' means (how far apart the groups are), each against the
//! random policy on the same episodes; then per seed how much more one type is gathered than
//! the other (the paper saw the agents prefer one type).
//!
//! The preference of a run: in every eval episode the two types' final spreads are sorted into
//! the tighter and the looser one; the ratio is the looser type's mean spread over the tighter
//! type's, over episodes (1: both gathered alike). The random policy's ratio on the same
//! episodes is the baseline: random placements differ by chance too.

use super::{fmt_mean, fmt_mean_std, ResultRow, RunStatus};
use crate::experiment::file::Experiment;

/// The looser type's mean final spread over the tighter type's, over episodes (`None` without
/// spreads or with a tighter mean of 0), and the share of episodes where type 0 is the tighter.
pub(super) fn preference(spreads: &[[f64; 2]]) -> Option<(f64, f64)> {
    if spreads.is_empty() {
        return None;
    }
    let n = spreads.len() as f64;
    let tight = spreads.iter().map(|s| s[0].min(s[1])).sum::<f64>() / n;
    let loose = spreads.iter().map(|s| s[0].max(s[1])).sum::<f64>() / n;
    let first = spreads.iter().filter(|s| s[0] < s[1]).count() as f64 / n;
    (tight > 0.0).then_some((loose / tight, first))
}

/// The segregation table of `summary.md`.
pub(super) fn table(experiment: &Experiment, rows: &[ResultRow]) -> String {
    let mut s =
        "| policy | done | learned | eval return | random return | within-group spread | random \
            spread | between the groups | random between | looser / tighter type (random) \
            |\n|---|---|---|---|---|---|---|---|---|---|\n"
            .to_string();
    for p in &experiment.params.policies {
        let mine: Vec<&ResultRow> = rows.iter().filter(|r| r.policy == p.name).collect();
        let done: Vec<&&ResultRow> = mine.iter().filter(|r| r.status == RunStatus::Done).collect();
        let col = |f: fn(&ResultRow) -> Option<f64>| {
            done.iter().filter_map(|r| f(r)).collect::<Vec<f64>>()
        };
        s += &format!(
            "| {} | {}/{} | {}/{} | {} | {} | {} | {} | {} | {} | {} ({}) |\n",
            p.name,
            done.len(),
            mine.len(),
            done.iter().filter(|r| r.learned == Some(true)).count(),
            done.len(),
            fmt_mean_std(&col(|r| r.eval_return)),
            fmt_mean(&col(|r| r.random_return)),
            fmt_mean_std(&col(|r| r.eval_spread)),
            fmt_mean(&col(|r| r.random_spread)),
            fmt_mean_std(&col(|r| r.eval_between)),
            fmt_mean(&col(|r| r.random_between)),
            fmt_mean_std(&col(|r| r.preference)),
            fmt_mean(&col(|r| r.random_preference)),
        );
    }
    s
}

/// Per seed: the preference ratio of the trained policy and the random policy's, and the share
/// of episodes in which type 0 was the tighter.
pub(super) fn preference_table(experiment: &Experiment, rows: &[ResultRow]) -> String {
    let mut s = "\nPer seed, the looser type's final spread over the tighter type's (the random \
        policy's on the same episodes; the share of episodes in which type 0 is the tighter):\n\n| \
        policy | seed | learned | trained | random | type 0 tighter |\n|---|---|---|---|---|---|\n"
        .to_string();
    for p in &experiment.params.policies {
        for r in rows.iter().filter(|r| r.policy == p.name && r.status == RunStatus::Done) {
            let f = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2}"));
            s += &format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                p.name,
                r.seed,
                if r.learned == Some(true) { "yes" } else { "no" },
                f(r.preference),
                f(r.random_preference),
                r.type0_tighter.map_or("-".into(), |v| format!("{:.0} %", 100.0 * v)),
            );
        }
    }
    s
}
