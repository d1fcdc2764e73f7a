//! Plays one episode and keeps what the page shows: every frame's poses, the rewards, the task's
//! metric and, for a few agents, what each sensed and did ([`super::Inspection`]).

use super::MAX_INSPECTED_AGENTS;
use super::{Episode, Inspection, PageError, RunInfo, Sensed, SetInfo, Shape, View};
use crate::sim::env::Env;
use crate::sim::observe::Observer;
use crate::sim::scenario::Scenario;
use crate::sim::scripted::policy_rng;
use crate::sim::task::{Task, TaskMetrics};
use crate::sim::world::{ObjectState, Pose, World};
use crate::train::Perception;
use crate::viz::render::Actor;

/// A run's episode and how the page labels it.
#[derive(Clone, Debug, PartialEq)]
pub struct Recorded {
    /// Label, policy and pooled sets.
    pub info: RunInfo,
    /// The episode.
    pub episode: Episode,
    /// The objects' shapes and types.
    pub shapes: Vec<Shape>,
}

/// The task's metric of a state (see [`super::metric_name`]); `start` are the objects at the
/// episode's start (push measures the displacement from there).
fn metric(task: Task, objects: &[ObjectState], start: &[ObjectState]) -> f32 {
    match task {
        Task::Assemble => TaskMetrics::of(objects).mean_pairwise_distance,
        Task::Segregate => TaskMetrics::of(objects).within_group_spread,
        Task::Push => objects
            .iter()
            .zip(start)
            .map(|(a, b)| ((a.pose.x - b.pose.x).powi(2) + (a.pose.y - b.pose.y).powi(2)).sqrt())
            .sum(),
        Task::MoveToCenter => {
            let d: f32 = objects.iter().map(|o| o.pose.x.hypot(o.pose.y)).sum();
            d / objects.len().max(1) as f32
        }
    }
}

fn poses(world: &World) -> Vec<Pose> {
    world.agents().iter().map(|a| a.pose).chain(world.objects().iter().map(|o| o.pose)).collect()
}

/// What agent `i` sensed: each row's body, distance and bearing, and the shares of its set.
fn view(p: &Perception, i: usize, bearing: [bool; 2]) -> View {
    let mut v = View::default();
    for (s, (out, &sensed_bearing)) in v.sets.iter_mut().zip(&bearing).enumerate() {
        let set = &p.sets.sets()[s];
        let r0 = set.offsets()[i];
        for (k, row) in set.set(i).rows().into_iter().enumerate() {
            let shares = p.shares[s].as_ref().map_or(Vec::new(), |(_, sh)| sh.row(r0 + k).to_vec());
            out.push(Sensed {
                body: p.sources[s][r0 + k],
                distance: row[0],
                // rows read `r, sin a, cos a, ...` where a bearing is sensed
                bearing: sensed_bearing.then(|| row[1].atan2(row[2])),
                shares,
            });
        }
    }
    v
}

/// Plays `steps` env steps (at most one episode) of `scenario` from `seed` with `actor` (the
/// random policy drawing from the seed, as `render` does) and records them. Inspection data is
/// kept when the scenario has at most [`MAX_INSPECTED_AGENTS`] agents. `label` names the run.
pub fn record(
    scenario: &Scenario,
    mut actor: Actor,
    seed: u64,
    steps: usize,
    label: &str,
) -> Result<Recorded, PageError> {
    if steps == 0 {
        return Err(PageError::NoSteps);
    }
    if steps > scenario.episode_length {
        return Err(PageError::Range(format!(
            "{steps} steps: a page shows one episode, at most its {} steps",
            scenario.episode_length
        )));
    }
    let mut env = Env::new(scenario, seed)?;
    let n = env.world().agents().len();
    let inspect = n <= MAX_INSPECTED_AGENTS;
    let cfg = scenario.observe_config()?;
    let bearing = [cfg.agent_dim() >= 5, true];
    let mut observer = Observer::new(cfg);
    let mut rng = policy_rng(seed);
    let start = env.world().objects().to_vec();
    let mut e = Episode {
        agents: n,
        objects: start.len(),
        frames: vec![poses(env.world())],
        rewards: Vec::with_capacity(steps),
        metric: vec![metric(scenario.task, &start, &start)],
        inspection: None,
    };
    let (mut actions_seen, mut views) = (Vec::new(), Vec::new());
    let mut sets: Option<Vec<SetInfo>> = None;
    let mut actions = Vec::new();
    for _ in 0..steps {
        let world = env.world();
        let perception = match &mut actor {
            Actor::Trained(a) if inspect => {
                let (act, p) = a.perceive(world).map_err(|e| PageError::Policy(e.to_string()))?;
                actions = act;
                Some(p)
            }
            Actor::Trained(a) => {
                actions = a.act(world).map_err(|e| PageError::Policy(e.to_string()))?;
                None
            }
            Actor::Scripted(s) => {
                s.actions(n, &mut rng, &mut actions);
                inspect
                    .then(|| {
                        let sets = observer.observe(world.agents(), world.objects())?;
                        let (a, o) = observer.sources();
                        Ok::<_, dme::Error>(Perception {
                            sets,
                            sources: [a.to_vec(), o.to_vec()],
                            shares: [None, None],
                        })
                    })
                    .transpose()
                    .map_err(|e| PageError::Policy(e.to_string()))?
            }
        };
        if let Some(p) = &perception {
            let names = ["agents", "objects"];
            sets.get_or_insert_with(|| {
                (0..2)
                    .map(|s| SetInfo {
                        name: names[s].into(),
                        poolings: p.shares[s].as_ref().map_or(Vec::new(), |(ps, _)| {
                            ps.iter().map(|x| x.to_string()).collect()
                        }),
                    })
                    .collect()
            });
            views.extend((0..n).map(|i| view(p, i, bearing)));
            actions_seen.extend_from_slice(&actions);
        }
        let out = env.advance(&actions)?;
        e.rewards.push(out.reward);
        e.frames.push(poses(env.world()));
        e.metric.push(metric(scenario.task, env.world().objects(), &start));
    }
    let sets = sets.unwrap_or_default();
    if inspect {
        let shares = [0, 1].map(|s| sets.get(s).map_or(0, |x: &SetInfo| x.poolings.len()));
        e.inspection = Some(Inspection { actions: actions_seen, views, shares });
    }
    let shapes = start.iter().map(|o| Shape { kind: o.spec.kind, outline: o.spec.shape.outline() });
    let info = RunInfo { label: label.into(), sets, data: String::new() };
    Ok(Recorded { info, episode: e, shapes: shapes.collect() })
}

/// `Ok` when `a` and `b` are the same scenario, else the first key where they differ
/// ([`PageError::Scenarios`]).
pub fn same_scenario(a: &Scenario, b: &Scenario) -> Result<(), PageError> {
    let to_value = |s: &Scenario| {
        toml::Value::try_from(s).map_err(|e| PageError::Range(format!("scenario: {e}")))
    };
    match first_difference(&to_value(a)?, &to_value(b)?, "") {
        None => Ok(()),
        Some(key) => Err(PageError::Scenarios(key)),
    }
}

fn first_difference(a: &toml::Value, b: &toml::Value, at: &str) -> Option<String> {
    use toml::Value;
    let join = |k: &str| if at.is_empty() { k.to_string() } else { format!("{at}.{k}") };
    match (a, b) {
        (Value::Table(x), Value::Table(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| match (x.get(k), y.get(k)) {
                (Some(u), Some(v)) => first_difference(u, v, &join(k)),
                _ => Some(join(k)),
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (u, v))| first_difference(u, v, &format!("{at}[{i}]"))),
        _ => (a != b).then(|| at.to_string()),
    }
}
