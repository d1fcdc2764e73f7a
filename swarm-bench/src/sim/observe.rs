//! Per-agent observations as sets for dme (Section 4.1 and Fig. 3 of the paper, in the layout of
//! the original kb_learning code). For agent i, in its own frame:
//! - one row per other agent j: `r_ij, sin a_ij, cos a_ij, sin(θj - θi), cos(θj - θi)`, plus
//!   `v_j, w_j` for double integrators, where `a_ij` is the bearing of j seen from i;
//! - one row per object k: the same five values, plus a one-hot type (2 values) when types
//!   matter (segregation);
//! - proprioception in world coordinates: `x, y, sin θi, cos θi` (+ `v, w`).
//!
//! In the `kilobot` sensing mode ([`SensingMode::Kilobot`]) an agent row is `r_ij` alone (+
//! `v_j, w_j`, which a neighbour can send in its message) and the proprioception is the agent's
//! own commanded `v, w`; object rows are unchanged. A sensing range, noise and drops
//! ([`crate::sim::sensing`]) decide which rows a set holds and what they read.
//!
//! [`flat_padded`] gives the original's fixed-size layout for the MLP baseline, and
//! [`global_state`] the whole world in its own frame for a centralised critic.
//!
//! No trigonometry per pair: the offset rotated into the agent's frame and divided by `r` is
//! the bearing's cosine and sine, and angle differences follow from each body's sin and cos.

use crate::sim::sensing::{Sensing, SensingMode};
use crate::sim::world::{AgentState, ObjectState};
use dme::{NetworkInput, SetBatchBuilder};
use ndarray::Array2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// What the observation holds.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ObserveConfig {
    /// Add the other agents' commanded `(v, w)` and one's own (double integrator).
    pub velocities: bool,
    /// Add a one-hot object type of 2 values (segregation).
    pub object_types: bool,
    /// What an agent senses (default: the whole arena, exactly).
    pub sensing: Sensing,
}

impl ObserveConfig {
    fn kilobot(&self) -> bool {
        self.sensing.mode == SensingMode::Kilobot
    }
    /// Width of an agent-set row.
    pub fn agent_dim(&self) -> usize {
        let base = if self.kilobot() { 1 } else { 5 };
        base + if self.velocities { 2 } else { 0 }
    }
    /// Width of an object-set row.
    pub fn object_dim(&self) -> usize {
        if self.object_types {
            7
        } else {
            5
        }
    }
    /// Width of an agent row of the global state: `x, y, sin θ, cos θ` (+ `v, w`).
    pub fn global_agent_dim(&self) -> usize {
        if self.velocities {
            6
        } else {
            4
        }
    }
    /// Width of an object row of the global state: `x, y, sin θ, cos θ` (+ the one-hot type).
    pub fn global_object_dim(&self) -> usize {
        if self.object_types {
            6
        } else {
            4
        }
    }
    /// Width of the proprioception: `x, y, sin θ, cos θ` (+ `v, w`), or `v, w` for a Kilobot.
    pub fn proprio_dim(&self) -> usize {
        if self.kilobot() {
            2
        } else {
            self.global_agent_dim()
        }
    }
}

/// Reusable buffers for the observations of all agents of a world.
#[derive(Clone, Debug)]
pub struct Observer {
    config: ObserveConfig,
    agents: SetBatchBuilder<f32>,
    objects: SetBatchBuilder<f32>,
    proprio: Vec<f32>,
    row: Vec<f32>,
    /// The body behind each row of the last observation's agent and object sets.
    sources: [Vec<u32>; 2],
    /// The stream of sensing noise and drops (untouched when the sensing draws nothing).
    stream: ChaCha8Rng,
}

/// Distance, bearing (cos, sin) seen from a body at `(x, y)` with heading `(c, s)`.
fn polar(dx: f32, dy: f32, c: f32, s: f32) -> (f32, f32, f32) {
    let (fx, fy) = (dx * c + dy * s, -dx * s + dy * c);
    let r = (fx * fx + fy * fy).sqrt();
    if r > 0.0 {
        (r, fx / r, fy / r)
    } else {
        (0.0, 1.0, 0.0)
    }
}

impl Observer {
    /// Buffers for observations of this layout, with sensing stream 0.
    pub fn new(config: ObserveConfig) -> Self {
        Self::seeded(config, 0)
    }

    /// Buffers for observations of this layout, the sensing noise and drops drawn from a stream
    /// seeded by `seed`.
    pub fn seeded(config: ObserveConfig, seed: u64) -> Self {
        Observer {
            config,
            agents: SetBatchBuilder::new(config.agent_dim()),
            objects: SetBatchBuilder::new(config.object_dim()),
            proprio: Vec::new(),
            row: Vec::new(),
            sources: [Vec::new(), Vec::new()],
            stream: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The sensing stream as it stands (for a snapshot).
    pub fn stream(&self) -> &ChaCha8Rng {
        &self.stream
    }

    /// Continues from a saved sensing stream.
    pub fn set_stream(&mut self, stream: ChaCha8Rng) {
        self.stream = stream;
    }

    /// What agent-frame polar coordinates `(r, cos a, sin a)` of a neighbour read as, or `None`
    /// when it is out of range or missed ([`crate::sim::sensing`]); `bearing` says whether the
    /// bearing is read at all (so that its noise is drawn only then).
    fn sense(&mut self, (r, c, s): (f32, f32, f32), bearing: bool) -> Option<(f32, f32, f32)> {
        let cfg = self.config.sensing;
        if cfg.range.is_some_and(|range| r > range) {
            return None;
        }
        if cfg.drop > 0.0 && self.stream.random::<f32>() < cfg.drop {
            return None;
        }
        let r = if cfg.distance_noise > 0.0 {
            (r + cfg.distance_noise * self.stream.sample::<f32, _>(StandardNormal)).max(0.0)
        } else {
            r
        };
        if bearing && cfg.bearing_noise > 0.0 {
            let (se, ce) =
                (cfg.bearing_noise * self.stream.sample::<f32, _>(StandardNormal)).sin_cos();
            return Some((r, c * ce - s * se, s * ce + c * se));
        }
        Some((r, c, s))
    }

    /// The layout.
    pub fn config(&self) -> ObserveConfig {
        self.config
    }

    /// Which body each row of the last [`Observer::observe`]'s sets shows: the agent index of
    /// every row of the agent set and the object index of every row of the object set, in row
    /// order (a sensing range or drops leave bodies out).
    pub fn sources(&self) -> (&[u32], &[u32]) {
        (&self.sources[0], &self.sources[1])
    }

    /// Observations of every agent: the network input with sets `[agents, objects]` and the
    /// proprioception as the flat input; sample i is agent i.
    pub fn observe(
        &mut self,
        agents: &[AgentState],
        objects: &[ObjectState],
    ) -> dme::Result<NetworkInput<f32>> {
        self.agents.clear();
        self.objects.clear();
        self.proprio.clear();
        self.sources.iter_mut().for_each(Vec::clear);
        let cfg = self.config;
        let trig: Vec<(f32, f32)> =
            agents.iter().map(|a| (a.pose.theta.cos(), a.pose.theta.sin())).collect();
        let otrig: Vec<(f32, f32)> =
            objects.iter().map(|o| (o.pose.theta.cos(), o.pose.theta.sin())).collect();
        let kilobot = cfg.kilobot();
        for (i, a) in agents.iter().enumerate() {
            let (c, s) = trig[i];
            for (j, b) in agents.iter().enumerate() {
                if j == i {
                    continue;
                }
                let Some((r, ca, sa)) =
                    self.sense(polar(b.pose.x - a.pose.x, b.pose.y - a.pose.y, c, s), !kilobot)
                else {
                    continue;
                };
                let (cj, sj) = trig[j];
                self.row.clear();
                if kilobot {
                    self.row.push(r);
                } else {
                    self.row.extend_from_slice(&[r, sa, ca, sj * c - cj * s, cj * c + sj * s]);
                }
                if cfg.velocities {
                    self.row.extend_from_slice(&[b.v, b.w]);
                }
                self.agents.push_row(&self.row)?;
                self.sources[0].push(j as u32);
            }
            self.agents.finish_set();
            for (k, o) in objects.iter().enumerate() {
                let Some((r, ca, sa)) =
                    self.sense(polar(o.pose.x - a.pose.x, o.pose.y - a.pose.y, c, s), true)
                else {
                    continue;
                };
                let (ck, sk) = otrig[k];
                self.row.clear();
                self.row.extend_from_slice(&[r, sa, ca, sk * c - ck * s, ck * c + sk * s]);
                if cfg.object_types {
                    let t = (o.spec.kind % 2) as usize;
                    self.row.extend_from_slice(if t == 0 { &[1.0, 0.0] } else { &[0.0, 1.0] });
                }
                self.objects.push_row(&self.row)?;
                self.sources[1].push(k as u32);
            }
            self.objects.finish_set();
            if kilobot {
                self.proprio.extend_from_slice(&[a.v, a.w]);
            } else {
                self.proprio.extend_from_slice(&[a.pose.x, a.pose.y, s, c]);
                if cfg.velocities {
                    self.proprio.extend_from_slice(&[a.v, a.w]);
                }
            }
        }
        let flat = Array2::from_shape_vec((agents.len(), cfg.proprio_dim()), self.proprio.clone())
            .expect("whole rows");
        NetworkInput::new(
            vec![("agents", self.agents.build()?), ("objects", self.objects.build()?)],
            Some(flat),
        )
    }
}

/// The whole state as one sample for a centralised critic: the set of all agents and the set
/// of all objects, each row `x, y, sin θ, cos θ` in the world frame (agents add `v, w` for
/// double integrators, objects the one-hot type when types are observed).
///
/// ```
/// use swarm_bench::sim::observe::{global_state, ObserveConfig};
/// use swarm_bench::sim::world::{AgentState, Pose};
/// let agents = [AgentState { pose: Pose { x: 0.1, y: -0.2, theta: 0.0 }, v: 0.0, w: 0.0 }; 3];
/// let s = global_state(&agents, &[], ObserveConfig::default())?;
/// assert_eq!((s.batch_size(), s.sets()[0].n_rows(), s.sets()[1].n_rows()), (1, 3, 0));
/// assert_eq!(s.sets()[0].set(0).row(0).to_vec(), vec![0.1, -0.2, 0.0, 1.0]);
/// # Ok::<(), dme::Error>(())
/// ```
pub fn global_state(
    agents: &[AgentState],
    objects: &[ObjectState],
    config: ObserveConfig,
) -> dme::Result<NetworkInput<f32>> {
    let mut a = Vec::with_capacity(agents.len() * config.global_agent_dim());
    for st in agents {
        a.extend_from_slice(&[st.pose.x, st.pose.y, st.pose.theta.sin(), st.pose.theta.cos()]);
        if config.velocities {
            a.extend_from_slice(&[st.v, st.w]);
        }
    }
    let mut o = Vec::with_capacity(objects.len() * config.global_object_dim());
    for ob in objects {
        o.extend_from_slice(&[ob.pose.x, ob.pose.y, ob.pose.theta.sin(), ob.pose.theta.cos()]);
        if config.object_types {
            o.extend_from_slice(if ob.spec.kind % 2 == 0 { &[1.0, 0.0] } else { &[0.0, 1.0] });
        }
    }
    let rows = |data: Vec<f32>, dim: usize| {
        Array2::from_shape_vec((data.len() / dim, dim), data).expect("whole rows")
    };
    let agents_set = dme::SetBatch::new(rows(a, config.global_agent_dim()), vec![0, agents.len()])?;
    let objects_set =
        dme::SetBatch::new(rows(o, config.global_object_dim()), vec![0, objects.len()])?;
    NetworkInput::new(vec![("agents", agents_set), ("objects", objects_set)], None)
}

/// The agent set of one observation, for tests and inspection.
pub fn agent_set(input: &NetworkInput<f32>, i: usize) -> ndarray::ArrayView2<'_, f32> {
    input.sets()[0].set(i)
}

/// The object set of one observation.
pub fn object_set(input: &NetworkInput<f32>, i: usize) -> ndarray::ArrayView2<'_, f32> {
    input.sets()[1].set(i)
}

/// Width of [`flat_padded`]'s rows for a layout padded to `max_agents` agents and
/// `max_objects` objects (the original's: 74 for 10 agents, 4 objects, velocity agents).
pub fn flat_padded_dim(config: ObserveConfig, max_agents: usize, max_objects: usize) -> usize {
    agent_slot(config) * max_agents.saturating_sub(1)
        + (config.object_dim() + 1) * max_objects
        + config.proprio_dim()
        + 1
}

/// Width of an agent slot of [`flat_padded`]: the row, and a valid flag when sensing is partial.
fn agent_slot(config: ObserveConfig) -> usize {
    config.agent_dim() + usize::from(config.sensing.is_partial())
}

/// The original's flat per-agent layout for the MLP baseline, from the sets of `input` (as
/// made by [`Observer::observe`]): the other agents' rows padded with zeros to `max_agents - 1`
/// slots (each row followed by a valid flag (1) when the sensing is partial: a range or drops,
/// [`Sensing::is_partial`]), the objects' rows each followed by a valid flag (1) and padded with
/// zero slots to `max_objects`, the proprioception, and the number of objects. Fails when a set is
/// larger than its padding.
pub fn flat_padded(
    input: &NetworkInput<f32>,
    config: ObserveConfig,
    max_agents: usize,
    max_objects: usize,
) -> dme::Result<Array2<f32>> {
    let n = input.batch_size();
    let width = flat_padded_dim(config, max_agents, max_objects);
    let (ad, od) = (config.agent_dim(), config.object_dim());
    let (slot, flagged) = (agent_slot(config), config.sensing.is_partial());
    let mut out = Array2::zeros((n, width));
    let flat = input
        .flat()
        .ok_or_else(|| dme::Error::Input("observations need the proprioception".into()))?;
    for i in 0..n {
        let others = agent_set(input, i);
        let objs = object_set(input, i);
        if others.nrows() + 1 > max_agents.max(1) || objs.nrows() > max_objects {
            return Err(dme::Error::Input(format!(
                "sample {i} sees {} other agents and {} objects, more than the padding ({} agents, \
                    {max_objects} objects)",
                others.nrows(),
                objs.nrows(),
                max_agents
            )));
        }
        let mut row = out.row_mut(i);
        let row = row.as_slice_mut().expect("standard layout");
        for (j, r) in others.rows().into_iter().enumerate() {
            row[j * slot..j * slot + ad].copy_from_slice(r.as_slice().expect("standard"));
            if flagged {
                row[j * slot + ad] = 1.0;
            }
        }
        let base = slot * max_agents.saturating_sub(1);
        for (k, r) in objs.rows().into_iter().enumerate() {
            let at = base + k * (od + 1);
            row[at..at + od].copy_from_slice(r.as_slice().expect("standard"));
            row[at + od] = 1.0;
        }
        let base = base + (od + 1) * max_objects;
        let pd = config.proprio_dim();
        row[base..base + pd].copy_from_slice(flat.row(i).as_slice().expect("standard"));
        row[base + pd] = objs.nrows() as f32;
    }
    Ok(out)
}
