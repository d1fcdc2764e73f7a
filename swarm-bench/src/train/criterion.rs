//! What counts as learned, task by task, and how it is said: the one place that judges a trained
//! policy against the random one on the same episodes, for evaluation, the experiment runner,
//! the reports and the transfer grid.
//!
//! - assembly (and any task whose objects should end together): the final mean pair distance
//!   at most [`LEARNED_RATIO`] times the random policy's; it *assembles* at most
//!   [`ASSEMBLED_DISTANCE`];
//! - push: the mean return above the random policy's by more than
//!   [`LEARNED_STANDARD_ERRORS`] standard errors of the difference;
//! - segregation: that, and a final within-group spread below the random policy's.
//!
//! ```
//! use swarm_bench::sim::task::Task;
//! use swarm_bench::train::Criterion;
//! assert_eq!(Criterion::of(Some(Task::Push)), Criterion::Return);
//! assert_eq!(Criterion::of(None), Criterion::PairDistance);
//! assert!(Criterion::of(Some(Task::Segregate)).by_return());
//! ```

use super::EvalReport;
use crate::sim::task::Task;

/// A run *learns* when its final mean pair distance is at most this fraction of the random
/// policy's on the same episodes.
pub const LEARNED_RATIO: f64 = 0.7;

/// A push run *learns* when its mean eval return exceeds the random policy's on the same
/// episodes by more than this many standard errors of the difference of the two means
/// (`sqrt(se_trained² + se_random²)`, each from the episodes' sample standard deviation). A
/// segregation run learns by the same test and a final within-group spread below the random
/// policy's.
pub const LEARNED_STANDARD_ERRORS: f64 = 3.0;

/// A run *assembles* when its final mean pair distance is at most this (m): about what four
/// 0.1 m squares touching in a cluster give (a 2 x 2 block: 0.11).
pub const ASSEMBLED_DISTANCE: f64 = 0.16;

/// How a task's runs are judged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Criterion {
    /// The final pair distance against the random policy's (assembly, and files of swarm-bench
    /// 0.2, which do not say their task).
    PairDistance,
    /// The return against the random policy's (push).
    Return,
    /// The return, and the within-group spread, against the random policy's (segregation).
    ReturnAndSpread,
}

/// What [`Criterion::judge`] found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// Trained over random final mean pair distance (tasks with objects).
    pub distance_ratio: Option<f64>,
    /// Whether the run learned (`None` where the criterion has nothing to judge by).
    pub learned: Option<bool>,
    /// Whether it assembled (the pair-distance criterion only).
    pub assembled: Option<bool>,
}

impl Criterion {
    /// The criterion of a task (`None`: a run without one, or a file that does not say).
    pub fn of(task: Option<Task>) -> Criterion {
        match task {
            Some(Task::Push) => Criterion::Return,
            Some(Task::Segregate) => Criterion::ReturnAndSpread,
            _ => Criterion::PairDistance,
        }
    }

    /// The criterion shared by the tasks of many runs: the pair distance when they differ.
    pub fn of_all(tasks: impl IntoIterator<Item = Option<Task>>) -> Criterion {
        let mut all = tasks.into_iter().map(Criterion::of);
        let first = all.next().unwrap_or(Criterion::PairDistance);
        if all.all(|c| c == first) {
            first
        } else {
            Criterion::PairDistance
        }
    }

    /// Whether runs are judged by their return (and so have no take-off, assembly or distance
    /// figure).
    pub fn by_return(self) -> bool {
        self != Criterion::PairDistance
    }

    /// Its name in messages.
    pub fn name(self) -> &'static str {
        match self {
            Criterion::PairDistance => "pair-distance",
            Criterion::Return => "return",
            Criterion::ReturnAndSpread => "return-and-spread",
        }
    }

    /// The trained policy's evaluation against the random policy's on the same episodes.
    pub fn judge(self, trained: &EvalReport, random: &EvalReport) -> Verdict {
        let distance_ratio =
            match (trained.mean_final_pair_distance, random.mean_final_pair_distance) {
                (Some(t), Some(r)) if r > 0.0 => Some(t / r),
                _ => None,
            };
        let by_return = trained.mean_return - random.mean_return
            > LEARNED_STANDARD_ERRORS * return_standard_error(trained, random);
        match self {
            Criterion::PairDistance => Verdict {
                distance_ratio,
                learned: distance_ratio.map(|q| q <= LEARNED_RATIO),
                assembled: trained.mean_final_pair_distance.map(|d| d <= ASSEMBLED_DISTANCE),
            },
            Criterion::Return => {
                Verdict { distance_ratio, learned: Some(by_return), assembled: None }
            }
            Criterion::ReturnAndSpread => {
                let tighter = match (
                    trained.mean_final_within_group_spread,
                    random.mean_final_within_group_spread,
                ) {
                    (Some(t), Some(r)) => t < r,
                    _ => false,
                };
                Verdict { distance_ratio, learned: Some(tighter && by_return), assembled: None }
            }
        }
    }

    /// The sentence a report opens with.
    pub fn words(self) -> String {
        match self {
            Criterion::ReturnAndSpread => format!(
                "A segregation run *learns* when its mean return exceeds the random policy's by \
                 more than \
                 {LEARNED_STANDARD_ERRORS} standard errors of the difference and its final \
                 within-group spread is \
                 below the random policy's"
            ),
            Criterion::Return => format!(
                "A push run *learns* when its mean return exceeds the random policy's by more than \
                 {LEARNED_STANDARD_ERRORS} standard errors of the difference"
            ),
            Criterion::PairDistance => format!(
                "A run *learns* when its final mean pair distance is at most {LEARNED_RATIO} x the \
                 random \
                 policy's; it *assembles* at most {ASSEMBLED_DISTANCE} m"
            ),
        }
    }
}

/// The env steps at which a run's training episodes first ended at most [`LEARNED_RATIO`] times
/// the random policy's final pair distance (`rows`: the env steps and that distance of each
/// iteration): its take-off, whatever its task's criterion. `None` when it never did.
pub fn take_off(
    random_distance: Option<f64>,
    rows: impl IntoIterator<Item = (u64, Option<f64>)>,
) -> Option<u64> {
    let r = random_distance?;
    rows.into_iter()
        .find(|(_, d)| d.is_some_and(|d| d <= LEARNED_RATIO * r))
        .map(|(steps, _)| steps)
}

/// The standard error of the difference of the two mean returns.
pub fn return_standard_error(trained: &EvalReport, random: &EvalReport) -> f64 {
    let se2 = |r: &EvalReport| {
        let n = r.returns.len() as f64;
        let m = r.returns.iter().sum::<f64>() / n;
        r.returns.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / ((n - 1.0).max(1.0) * n)
    };
    (se2(trained) + se2(random)).sqrt()
}
