//! Per-agent observations as sets for dme (Section 4.1 and Fig. 3 of the paper, in the layout of
//! the original kb_learning code). For agent i, in its own frame:
//! - one row per other agent j: `r_ij, sin a_ij, cos a_ij, sin(θj - θi), cos(θj - θi)`, plus
//!   `v_j, w_j` for double integrators, where `a_ij` is the bearing of j seen from i;
//! - one row per object k: the same five values, plus a one-hot type (2 values) when types
//!   matter (segregation);
//! - proprioception in world coordinates: `x, y, sin θi, cos θi` (+ `v, w`).
//!
//! [`flat_padded`] gives the original's fixed-size layout for the MLP baseline, and
//! [`global_state`] the whole world in its own frame for a centralised critic.
//!
//! No trigonometry per pair: the offset rotated into the agent's frame and divided by `r` is
//! the bearing's cosine and sine, and angle differences follow from each body's sin and cos.

use crate::sim::world::{AgentState, ObjectState};
use dme::{NetworkInput, SetBatchBuilder};
use ndarray::Array2;

/// What the observation holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ObserveConfig {
    /// Add the other agents' commanded `(v, w)` and one's own (double integrator).
    pub velocities: bool,
    /// Add a one-hot object type of 2 values (segregation).
    pub object_types: bool,
}

impl ObserveConfig {
    /// Width of an agent-set row.
    pub fn agent_dim(&self) -> usize {
        if self.velocities {
            7
        } else {
            5
        }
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
        self.proprio_dim()
    }
    /// Width of an object row of the global state: `x, y, sin θ, cos θ` (+ the one-hot type).
    pub fn global_object_dim(&self) -> usize {
        if self.object_types {
            6
        } else {
            4
        }
    }
    /// Width of the proprioception.
    pub fn proprio_dim(&self) -> usize {
        if self.velocities {
            6
        } else {
            4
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
    /// Buffers for observations of this layout.
    pub fn new(config: ObserveConfig) -> Self {
        Observer {
            config,
            agents: SetBatchBuilder::new(config.agent_dim()),
            objects: SetBatchBuilder::new(config.object_dim()),
            proprio: Vec::new(),
            row: Vec::new(),
        }
    }

    /// The layout.
    pub fn config(&self) -> ObserveConfig {
        self.config
    }

    /// Observations of every agent: the network input with sets `[agents, objects]` and the
    /// proprioception as the flat input; sample i is agent i.
    pub fn observe(&mut self, agents: &[AgentState], objects: &[ObjectState]) -> dme::Result<NetworkInput<f32>> {
        self.agents.clear();
        self.objects.clear();
        self.proprio.clear();
        let cfg = self.config;
        let trig: Vec<(f32, f32)> = agents.iter().map(|a| (a.pose.theta.cos(), a.pose.theta.sin())).collect();
        let otrig: Vec<(f32, f32)> = objects.iter().map(|o| (o.pose.theta.cos(), o.pose.theta.sin())).collect();
        for (i, a) in agents.iter().enumerate() {
            let (c, s) = trig[i];
            for (j, b) in agents.iter().enumerate() {
                if j == i {
                    continue;
                }
                let (r, ca, sa) = polar(b.pose.x - a.pose.x, b.pose.y - a.pose.y, c, s);
                let (cj, sj) = trig[j];
                self.row.clear();
                self.row.extend_from_slice(&[r, sa, ca, sj * c - cj * s, cj * c + sj * s]);
                if cfg.velocities {
                    self.row.extend_from_slice(&[b.v, b.w]);
                }
                self.agents.push_row(&self.row)?;
            }
            self.agents.finish_set();
            for (k, o) in objects.iter().enumerate() {
                let (r, ca, sa) = polar(o.pose.x - a.pose.x, o.pose.y - a.pose.y, c, s);
                let (ck, sk) = otrig[k];
                self.row.clear();
                self.row.extend_from_slice(&[r, sa, ca, sk * c - ck * s, ck * c + sk * s]);
                if cfg.object_types {
                    let t = (o.spec.kind % 2) as usize;
                    self.row.extend_from_slice(if t == 0 { &[1.0, 0.0] } else { &[0.0, 1.0] });
                }
                self.objects.push_row(&self.row)?;
            }
            self.objects.finish_set();
            self.proprio.extend_from_slice(&[a.pose.x, a.pose.y, s, c]);
            if cfg.velocities {
                self.proprio.extend_from_slice(&[a.v, a.w]);
            }
        }
        let flat = Array2::from_shape_vec((agents.len(), cfg.proprio_dim()), self.proprio.clone()).expect("whole rows");
        NetworkInput::new(vec![("agents", self.agents.build()?), ("objects", self.objects.build()?)], Some(flat))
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
pub fn global_state(agents: &[AgentState], objects: &[ObjectState], config: ObserveConfig) -> dme::Result<NetworkInput<f32>> {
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
    let rows = |data: Vec<f32>, dim: usize| Array2::from_shape_vec((data.len() / dim, dim), data).expect("whole rows");
    let agents_set = dme::SetBatch::new(rows(a, config.global_agent_dim()), vec![0, agents.len()])?;
    let objects_set = dme::SetBatch::new(rows(o, config.global_object_dim()), vec![0, objects.len()])?;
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
    config.agent_dim() * max_agents.saturating_sub(1) + (config.object_dim() + 1) * max_objects + config.proprio_dim() + 1
}

/// The original's flat per-agent layout for the MLP baseline, from the sets of `input` (as
/// made by [`Observer::observe`]): the other agents' rows padded with zeros to `max_agents - 1`
/// slots, the objects' rows each followed by a valid flag (1) and padded with zero slots to
/// `max_objects`, the proprioception, and the number of objects. Fails when a set is larger
/// than its padding.
pub fn flat_padded(input: &NetworkInput<f32>, config: ObserveConfig, max_agents: usize, max_objects: usize) -> dme::Result<Array2<f32>> {
    let n = input.batch_size();
    let width = flat_padded_dim(config, max_agents, max_objects);
    let (ad, od) = (config.agent_dim(), config.object_dim());
    let mut out = Array2::zeros((n, width));
    let flat = input.flat().ok_or_else(|| dme::Error::Input("observations need the proprioception".into()))?;
    for i in 0..n {
        let others = agent_set(input, i);
        let objs = object_set(input, i);
        if others.nrows() + 1 > max_agents.max(1) || objs.nrows() > max_objects {
            return Err(dme::Error::Input(format!(
                "sample {i} sees {} other agents and {} objects, more than the padding ({} agents, {max_objects} objects)",
                others.nrows(),
                objs.nrows(),
                max_agents
            )));
        }
        let mut row = out.row_mut(i);
        let row = row.as_slice_mut().expect("standard layout");
        for (j, r) in others.rows().into_iter().enumerate() {
            row[j * ad..(j + 1) * ad].copy_from_slice(r.as_slice().expect("standard"));
        }
        let base = ad * max_agents.saturating_sub(1);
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
