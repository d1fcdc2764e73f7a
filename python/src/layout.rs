//! The observation layouts, written straight into the arrays handed to numpy.
//!
//! - **sets**: per world and agent, the other agents' rows `(max_agents - 1, agent_dim)` and the
//!   object rows `(max_objects, object_dim)`, valid rows first in the order the observer emits
//!   them (dme's rows exactly), zeros after, with a boolean mask per row; the proprioception
//!   `(proprio_dim,)`; an agent mask `(max_agents,)` for variable counts.
//! - **flat**: the MLP baseline's padded vector (`flat_padded`, with valid flags where sensing is
//!   partial) per agent, and the agent mask.
//! - **ragged**: dme's own form, no padding: every world's agents one after the other as
//!   samples, each set's rows concatenated with offsets (`rows[offsets[s]..offsets[s + 1]]` is
//!   sample `s`'s set), and `world_offsets` saying which samples are whose.

use crate::error::value_error;
use dme::NetworkInput;
use pyo3::prelude::*;
use swarm_bench::sim::observe::{flat_padded, flat_padded_dim, ObserveConfig};
use swarm_bench::sim::scenario::Scenario;

/// The most floats one observation batch may hold (worlds x padded size): 2^28, 1 GiB of
/// float32. A padded set of 512 agents is 512 x 511 x 5 floats per world, so 200 such worlds fit.
pub const MAX_OBSERVATION_FLOATS: usize = 1 << 28;

/// How observations are laid out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Layout {
    Sets,
    Flat,
    Ragged,
}

impl Layout {
    pub fn parse(name: &str) -> PyResult<Layout> {
        match name {
            "sets" => Ok(Layout::Sets),
            "flat" => Ok(Layout::Flat),
            "ragged" => Ok(Layout::Ragged),
            _ => Err(value_error(
                "layout",
                format!("{name:?}: expected \"sets\", \"flat\" or \"ragged\""),
            )),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Layout::Sets => "sets",
            Layout::Flat => "flat",
            Layout::Ragged => "ragged",
        }
    }
}

/// The sizes of a scenario's observations.
#[derive(Clone, Copy, Debug)]
pub struct Dims {
    pub observe: ObserveConfig,
    pub max_agents: usize,
    pub max_objects: usize,
    pub agent_dim: usize,
    pub object_dim: usize,
    pub proprio_dim: usize,
    pub flat_dim: usize,
}

impl Dims {
    pub fn of(scenario: &Scenario) -> PyResult<Dims> {
        let observe = scenario.observe_config().map_err(|e| value_error("scenario", e))?;
        let (max_agents, max_objects) = scenario.max_counts();
        Ok(Dims {
            observe,
            max_agents,
            max_objects,
            agent_dim: observe.agent_dim(),
            object_dim: observe.object_dim(),
            proprio_dim: observe.proprio_dim(),
            flat_dim: flat_padded_dim(observe, max_agents, max_objects),
        })
    }

    /// Other-agent rows per agent in the sets layout.
    pub fn neighbours(&self) -> usize {
        self.max_agents.saturating_sub(1)
    }

    /// Floats of one world's padded observation (the ragged layout's largest).
    pub fn floats_per_world(&self, layout: Layout) -> usize {
        let a = self.max_agents;
        match layout {
            Layout::Flat => a * self.flat_dim,
            Layout::Sets | Layout::Ragged => {
                a * (self.neighbours() * self.agent_dim
                    + self.max_objects * self.object_dim
                    + self.proprio_dim)
            }
        }
    }

    /// Checks `worlds` against [`MAX_OBSERVATION_FLOATS`].
    pub fn check_size(&self, layout: Layout, worlds: usize) -> PyResult<()> {
        let per = self.floats_per_world(layout);
        match per.checked_mul(worlds) {
            Some(n) if n <= MAX_OBSERVATION_FLOATS => Ok(()),
            _ => Err(value_error(
                "num_envs",
                format!(
                    "{worlds} worlds of {per} observation floats each ({} agents, {} objects, \
                     layout {:?}) exceed the limit of {MAX_OBSERVATION_FLOATS} floats per batch",
                    self.max_agents,
                    self.max_objects,
                    layout.name()
                ),
            )),
        }
    }
}

/// One world's share of a padded observation batch.
pub enum WorldSlot<'a> {
    Sets {
        agents: &'a mut [f32],
        agents_mask: &'a mut [bool],
        objects: &'a mut [f32],
        objects_mask: &'a mut [bool],
        proprio: &'a mut [f32],
        agent_mask: &'a mut [bool],
    },
    Flat {
        flat: &'a mut [f32],
        agent_mask: &'a mut [bool],
    },
}

/// A padded observation batch of `worlds` worlds, zeroed.
pub enum Padded {
    Sets {
        agents: Vec<f32>,
        agents_mask: Vec<bool>,
        objects: Vec<f32>,
        objects_mask: Vec<bool>,
        proprio: Vec<f32>,
        agent_mask: Vec<bool>,
    },
    Flat {
        flat: Vec<f32>,
        agent_mask: Vec<bool>,
    },
}

impl Padded {
    pub fn zeros(layout: Layout, d: &Dims, worlds: usize) -> Padded {
        let (a, n, o) = (d.max_agents, d.neighbours(), d.max_objects);
        match layout {
            Layout::Flat => Padded::Flat {
                flat: vec![0.0; worlds * a * d.flat_dim],
                agent_mask: vec![false; worlds * a],
            },
            Layout::Sets | Layout::Ragged => Padded::Sets {
                agents: vec![0.0; worlds * a * n * d.agent_dim],
                agents_mask: vec![false; worlds * a * n],
                objects: vec![0.0; worlds * a * o * d.object_dim],
                objects_mask: vec![false; worlds * a * o],
                proprio: vec![0.0; worlds * a * d.proprio_dim],
                agent_mask: vec![false; worlds * a],
            },
        }
    }

    /// Every world's slot, in world order.
    pub fn slots(&mut self, d: &Dims, worlds: usize) -> Vec<WorldSlot<'_>> {
        let per = |len: usize| len / worlds.max(1);
        match self {
            Padded::Flat { flat, agent_mask } => {
                let (f, m) = (per(flat.len()), per(agent_mask.len()));
                flat.chunks_mut(f.max(1))
                    .zip(agent_mask.chunks_mut(m.max(1)))
                    .map(|(flat, agent_mask)| WorldSlot::Flat { flat, agent_mask })
                    .collect()
            }
            Padded::Sets { agents, agents_mask, objects, objects_mask, proprio, agent_mask } => {
                let _ = d;
                let sizes = [
                    per(agents.len()),
                    per(agents_mask.len()),
                    per(objects.len()),
                    per(objects_mask.len()),
                    per(proprio.len()),
                    per(agent_mask.len()),
                ];
                let mut a = chunks(agents, sizes[0], worlds);
                let mut am = chunks(agents_mask, sizes[1], worlds);
                let mut o = chunks(objects, sizes[2], worlds);
                let mut om = chunks(objects_mask, sizes[3], worlds);
                let mut p = chunks(proprio, sizes[4], worlds);
                let mut m = chunks(agent_mask, sizes[5], worlds);
                (0..worlds)
                    .map(|_| WorldSlot::Sets {
                        agents: a.next().expect("one per world"),
                        agents_mask: am.next().expect("one per world"),
                        objects: o.next().expect("one per world"),
                        objects_mask: om.next().expect("one per world"),
                        proprio: p.next().expect("one per world"),
                        agent_mask: m.next().expect("one per world"),
                    })
                    .collect()
            }
        }
    }

    /// The arrays as a dict, shaped `(worlds, max_agents, ...)`.
    pub fn into_dict<'py>(
        self,
        py: Python<'py>,
        d: &Dims,
        worlds: usize,
    ) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        use numpy::IntoPyArray;
        let dict = pyo3::types::PyDict::new(py);
        let (a, n, o) = (d.max_agents, d.neighbours(), d.max_objects);
        let arr = |v: Vec<f32>, shape: &[usize]| -> PyResult<Py<PyAny>> {
            let x = ndarray::ArrayD::from_shape_vec(shape.to_vec(), v).expect("sized by zeros");
            Ok(x.into_pyarray(py).into_any().unbind())
        };
        let mask = |v: Vec<bool>, shape: &[usize]| -> PyResult<Py<PyAny>> {
            let x = ndarray::ArrayD::from_shape_vec(shape.to_vec(), v).expect("sized by zeros");
            Ok(x.into_pyarray(py).into_any().unbind())
        };
        match self {
            Padded::Flat { flat, agent_mask } => {
                dict.set_item("flat", arr(flat, &[worlds, a, d.flat_dim])?)?;
                dict.set_item("agent_mask", mask(agent_mask, &[worlds, a])?)?;
            }
            Padded::Sets { agents, agents_mask, objects, objects_mask, proprio, agent_mask } => {
                dict.set_item("agents", arr(agents, &[worlds, a, n, d.agent_dim])?)?;
                dict.set_item("agents_mask", mask(agents_mask, &[worlds, a, n])?)?;
                dict.set_item("objects", arr(objects, &[worlds, a, o, d.object_dim])?)?;
                dict.set_item("objects_mask", mask(objects_mask, &[worlds, a, o])?)?;
                dict.set_item("proprio", arr(proprio, &[worlds, a, d.proprio_dim])?)?;
                dict.set_item("agent_mask", mask(agent_mask, &[worlds, a])?)?;
            }
        }
        Ok(dict)
    }
}

fn chunks<T>(v: &mut [T], size: usize, worlds: usize) -> impl Iterator<Item = &mut [T]> {
    // a zero-width array (no objects) still gives every world its empty slot
    let size = size.max(1);
    let empty = v.is_empty();
    let mut it = v.chunks_mut(size);
    (0..worlds).map(move |_| if empty { Default::default() } else { it.next().expect("sized") })
}

/// Writes one world's observation (the sets `Observer::observe` gives) into its slot.
pub fn write(obs: &NetworkInput<f32>, d: &Dims, slot: WorldSlot<'_>) -> dme::Result<()> {
    let n_agents = obs.batch_size();
    match slot {
        WorldSlot::Flat { flat, agent_mask } => {
            let x = flat_padded(obs, d.observe, d.max_agents, d.max_objects)?;
            flat[..x.len()].copy_from_slice(x.as_slice().expect("standard layout"));
            agent_mask[..n_agents].fill(true);
        }
        WorldSlot::Sets { agents, agents_mask, objects, objects_mask, proprio, agent_mask } => {
            let sets = obs.sets();
            write_set(&sets[0], d.neighbours(), d.agent_dim, agents, agents_mask)?;
            write_set(&sets[1], d.max_objects, d.object_dim, objects, objects_mask)?;
            let flat = obs.flat().ok_or_else(|| dme::Error::Input("no proprioception".into()))?;
            proprio[..flat.len()].copy_from_slice(flat.as_slice().expect("standard layout"));
            agent_mask[..n_agents].fill(true);
        }
    }
    Ok(())
}

/// Sample `i`'s rows of `set` into rows `i * slots ..` of `out`, marking them in `mask`.
fn write_set(
    set: &dme::SetBatch<f32>,
    slots: usize,
    dim: usize,
    out: &mut [f32],
    mask: &mut [bool],
) -> dme::Result<()> {
    let rows = set.as_slice();
    for i in 0..set.n_sets() {
        let (start, len) = (set.offsets()[i], set.set_len(i));
        if len > slots {
            return Err(dme::Error::Input(format!(
                "agent {i} sees {len} rows, more than the {slots} the padding holds"
            )));
        }
        let at = i * slots;
        out[at * dim..(at + len) * dim].copy_from_slice(&rows[start * dim..(start + len) * dim]);
        mask[at..at + len].fill(true);
    }
    Ok(())
}

/// The ragged layout of several worlds' observations.
pub fn ragged<'py>(
    py: Python<'py>,
    obs: &[NetworkInput<f32>],
    d: &Dims,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use numpy::IntoPyArray;
    let dict = pyo3::types::PyDict::new(py);
    let mut world_offsets = vec![0i64];
    let mut proprio = Vec::new();
    for o in obs {
        world_offsets.push(world_offsets.last().expect("one") + o.batch_size() as i64);
        if let Some(f) = o.flat() {
            proprio.extend_from_slice(f.as_slice().expect("standard layout"));
        }
    }
    for (k, (name, dim)) in
        [("agents", d.agent_dim), ("objects", d.object_dim)].into_iter().enumerate()
    {
        let mut rows = Vec::new();
        let mut offsets = vec![0i64];
        for o in obs {
            let set = &o.sets()[k];
            rows.extend_from_slice(set.as_slice());
            let base = *offsets.last().expect("one");
            offsets.extend(set.offsets()[1..].iter().map(|&x| base + x as i64));
        }
        let n = rows.len() / dim.max(1);
        let rows = ndarray::Array2::from_shape_vec((n, dim), rows).expect("whole rows");
        dict.set_item(name, rows.into_pyarray(py))?;
        dict.set_item(format!("{name}_offsets"), offsets.into_pyarray(py))?;
    }
    let samples = (world_offsets.last().copied().unwrap_or(0)) as usize;
    let proprio = ndarray::Array2::from_shape_vec((samples, d.proprio_dim), proprio)
        .map_err(|e| value_error("layout", e))?;
    dict.set_item("proprio", proprio.into_pyarray(py))?;
    dict.set_item("world_offsets", world_offsets.into_pyarray(py))?;
    Ok(dict)
}
