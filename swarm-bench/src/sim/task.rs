//! Task rewards (Section 5.2 of the paper) and task metrics. Rewards are *relative*: they
//! compare the objects before and after one env step, and every agent gets the same value.
//!
//! ```
//! use swarm_bench::sim::task::Task;
//! use swarm_bench::sim::world::{ObjectShape, ObjectSpec, ObjectState, Pose};
//! let sq = ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 };
//! let at = |x: f32| ObjectState { pose: Pose { x, y: 0.0, theta: 0.0 }, spec: sq };
//! let (before, after) = ([at(0.0), at(0.3)], [at(0.0), at(0.2)]);
//! assert!((Task::Assemble.reward(&before, &after) - 0.1).abs() < 1e-6);
//! assert!((Task::Push.reward(&before, &after) - 0.1).abs() < 1e-6);
//! ```

use crate::sim::world::ObjectState;
use serde::{Deserialize, Serialize};

/// The tasks of the paper and the original code.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Move the objects: the sum of their displacements.
    Push,
    /// Bring the objects together: the decrease of all pairwise distances.
    Assemble,
    /// Group the objects by type and keep the groups apart (paper, Section 5.2).
    Segregate,
    /// The original code's "move_objects_to_center": the decrease of the distances to the
    /// centre plus 0.0005 * sum cos(4 theta).
    MoveToCenter,
}

fn dist(a: &ObjectState, b: &ObjectState) -> f32 {
    ((a.pose.x - b.pose.x).powi(2) + (a.pose.y - b.pose.y).powi(2)).sqrt()
}

/// The types present, sorted.
fn groups(objects: &[ObjectState]) -> Vec<u8> {
    let mut g: Vec<u8> = objects.iter().map(|o| o.spec.kind).collect();
    g.sort_unstable();
    g.dedup();
    g
}

fn group_mean(objects: &[ObjectState], kind: u8) -> (f32, f32) {
    let (mut x, mut y, mut n) = (0.0, 0.0, 0.0);
    for o in objects.iter().filter(|o| o.spec.kind == kind) {
        x += o.pose.x;
        y += o.pose.y;
        n += 1.0;
    }
    (x / n, y / n)
}

impl Task {
    /// The reward of one env step from the objects `before` and `after` it (same order).
    pub fn reward(self, before: &[ObjectState], after: &[ObjectState]) -> f32 {
        debug_assert_eq!(before.len(), after.len());
        match self {
            Task::Push => before.iter().zip(after).map(|(a, b)| dist(a, b)).sum(),
            Task::Assemble => pair_decrease(before, after, |_, _| true),
            Task::Segregate => segregation_reward(before, after, GroupWeight::Size),
            Task::MoveToCenter => before
                .iter()
                .zip(after)
                .map(|(a, b)| {
                    let r = |o: &ObjectState| (o.pose.x * o.pose.x + o.pose.y * o.pose.y).sqrt();
                    r(a) - r(b) + 0.0005 * (4.0 * a.pose.theta).cos()
                })
                .sum(),
        }
    }
}

/// What divides a group's sum of pair-distance decreases in the segregation reward.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GroupWeight {
    /// The group's size `|g|`, as the paper writes it (Section 5.2).
    Size,
    /// The group's number of pairs `|g| (|g| - 1) / 2`: the mean over its pairs, as the
    /// original code computed it.
    Pairs,
}

/// The segregation reward (paper, Section 5.2): `r = 1.5 (1/n) sum_g r_g + r_mu` with
/// `r_g = (1/w_g) sum_{i<j in g} (d_ij,t - d_ij,t+1)` (`w_g` from `weight`) and
/// `r_mu = (1/n) sum_{g<h} (d(mu_g, mu_h)_t+1 - d(mu_g, mu_h)_t)` over the `n` types present.
pub fn segregation_reward(
    before: &[ObjectState],
    after: &[ObjectState],
    weight: GroupWeight,
) -> f32 {
    let gs = groups(before);
    if gs.is_empty() {
        return 0.0;
    }
    let n = gs.len() as f32;
    let mut r_groups = 0.0;
    for &g in &gs {
        let size = before.iter().filter(|o| o.spec.kind == g).count() as f32;
        let w = match weight {
            GroupWeight::Size => size,
            GroupWeight::Pairs => size * (size - 1.0) / 2.0,
        };
        // a group of one has no pairs and adds nothing
        if w > 0.0 {
            r_groups +=
                pair_decrease(before, after, |a, b| a.spec.kind == g && b.spec.kind == g) / w;
        }
    }
    let mut r_mu = 0.0;
    for (i, &g) in gs.iter().enumerate() {
        for &h in &gs[i + 1..] {
            let d = |objs: &[ObjectState]| {
                let (a, b) = (group_mean(objs, g), group_mean(objs, h));
                ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
            };
            r_mu += d(after) - d(before);
        }
    }
    1.5 * r_groups / n + r_mu / n
}

/// `sum over pairs i < j that pass `keep` of d_ij(before) - d_ij(after)`.
fn pair_decrease(
    before: &[ObjectState],
    after: &[ObjectState],
    keep: impl Fn(&ObjectState, &ObjectState) -> bool,
) -> f32 {
    let mut s = 0.0;
    for i in 0..before.len() {
        for j in i + 1..before.len() {
            if keep(&before[i], &before[j]) {
                s += dist(&before[i], &before[j]) - dist(&after[i], &after[j]);
            }
        }
    }
    s
}

/// Figures that judge a state beyond the return.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize)]
pub struct TaskMetrics {
    /// Mean distance over all object pairs (0 with fewer than two objects).
    pub mean_pairwise_distance: f32,
    /// Mean distance of each object to its group's mean position.
    pub within_group_spread: f32,
    /// Mean distance between the group means (0 with one group).
    pub between_group_distance: f32,
    /// The within-group spread of each type's objects on its own (types 0 and 1; 0 for a type
    /// with no objects): which group a policy sorts first.
    pub type_spread: [f32; 2],
}

impl TaskMetrics {
    /// The metrics of a state.
    pub fn of(objects: &[ObjectState]) -> Self {
        let mut pairs = 0.0;
        let mut sum = 0.0;
        for i in 0..objects.len() {
            for j in i + 1..objects.len() {
                sum += dist(&objects[i], &objects[j]);
                pairs += 1.0;
            }
        }
        let gs = groups(objects);
        let means: Vec<(f32, f32)> = gs.iter().map(|&g| group_mean(objects, g)).collect();
        // each object's distance to its type's mean, summed over all objects and per type
        let (mut total, mut by_type, mut of_type) = (0.0f32, [0.0f32; 2], [0usize; 2]);
        for o in objects {
            let m = means[gs.binary_search(&o.spec.kind).expect("present")];
            let d = ((o.pose.x - m.0).powi(2) + (o.pose.y - m.1).powi(2)).sqrt();
            total += d;
            if let Some(t) = by_type.get_mut(o.spec.kind as usize) {
                *t += d;
                of_type[o.spec.kind as usize] += 1;
            }
        }
        let spread = if objects.is_empty() { 0.0 } else { total / objects.len() as f32 };
        let (mut between, mut gp) = (0.0, 0.0);
        for i in 0..means.len() {
            for j in i + 1..means.len() {
                between +=
                    ((means[i].0 - means[j].0).powi(2) + (means[i].1 - means[j].1).powi(2)).sqrt();
                gp += 1.0;
            }
        }
        let type_spread =
            [0, 1].map(|t| if of_type[t] > 0 { by_type[t] / of_type[t] as f32 } else { 0.0 });
        TaskMetrics {
            type_spread,
            mean_pairwise_distance: if pairs > 0.0 { sum / pairs } else { 0.0 },
            within_group_spread: spread,
            between_group_distance: if gp > 0.0 { between / gp } else { 0.0 },
        }
    }
}
