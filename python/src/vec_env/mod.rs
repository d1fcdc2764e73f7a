//! The native vector env: `num_envs` worlds of one scenario, stepped in Rust on all cores (or
//! `num_threads`) with the GIL released.
//!
//! Seeding is the trainer's: world `i` of an env seeded by `s` is `Env::new(scenario,
//! derive_seed(s, i))`, so the first episodes of `reset(seed=1000)` are `swarm-bench eval`'s 20
//! evaluation episodes. The constructor's `seed` makes those worlds too, and the first `reset()`
//! without a seed plays them rather than drawing new ones.
//!
//! Autoreset (Gymnasium's modes): `next_step` resets an ended world at the next `step`, whose
//! actions for it are then ignored (reward 0); `same_step` resets it in the step that ended it
//! and returns the final observation beside; `disabled` leaves it ended until `reset` with a mask
//! names it, and stepping it before is an error.

use crate::error::{guard, state_error, value_error};
use crate::layout::{Dims, Layout, Padded};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use std::sync::{Mutex, TryLockError};
use swarm_bench::sim::env::{derive_seed, Env};
use swarm_bench::sim::scenario::{Count, Scenario};
use swarm_bench::sim::task::TaskMetrics;

/// The most worlds one env holds.
pub const MAX_ENVS: usize = 1 << 16;

mod autoreset;
mod inputs;
mod observe;

use autoreset::Autoreset;
pub use inputs::shape_of;
use observe::run_in;

/// One world and where its episode stands.
struct Slot {
    env: Env,
    /// The episode ended and the world has not been reset since.
    ended: bool,
    /// The constructor's episode, not yet played: the first `reset()` without a seed keeps it.
    pending: bool,
}

/// What the worlds are, behind the env's lock.
struct Core {
    slots: Vec<Slot>,
    pool: Option<rayon::ThreadPool>,
}

/// One world's step, before it is laid out.
struct Stepped {
    reward: f32,
    /// Agents of the episode the step was in (who earned the reward).
    agents: usize,
    truncated: bool,
    metrics: TaskMetrics,
}

/// `num_envs` Kilobot worlds of one scenario (the Python package's core; see the module docs).
#[pyclass(module = "swarm_bench._native", frozen)]
pub struct VecEnv {
    core: Mutex<Option<Core>>,
    scenario: Scenario,
    dims: Dims,
    layout: Layout,
    autoreset: Autoreset,
    render_mode: Option<String>,
    num_envs: usize,
    from_config: Option<String>,
}

#[pymethods]
impl VecEnv {
    /// `scenario`: a task name, a run folder, a scenario or training config file, or TOML text.
    #[new]
    #[pyo3(signature = (scenario, *, num_envs = 1, seed = 0, layout = "sets", sensing = None,
        num_threads = None, render_mode = None, autoreset_mode = "next_step"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        scenario: &str,
        num_envs: usize,
        seed: u64,
        layout: &str,
        sensing: Option<&Bound<'_, PyDict>>,
        num_threads: Option<usize>,
        render_mode: Option<String>,
        autoreset_mode: &str,
    ) -> PyResult<VecEnv> {
        let resolved = crate::source::resolve(scenario, "scenario")?;
        let scenario = match sensing {
            Some(s) => crate::source::with_sensing(&resolved.scenario, s)?,
            None => resolved.scenario,
        };
        let layout = Layout::parse(layout)?;
        let autoreset = Autoreset::parse(autoreset_mode)?;
        if !(1..=MAX_ENVS).contains(&num_envs) {
            return Err(value_error("num_envs", format!("{num_envs}: must be in 1..={MAX_ENVS}")));
        }
        if let Some(m) = &render_mode {
            if m != "rgb_array" {
                return Err(value_error(
                    "render_mode",
                    format!("{m:?}: expected None or \"rgb_array\""),
                ));
            }
        }
        let pool = match num_threads {
            None => None,
            Some(0) => return Err(value_error("num_threads", "0: must be at least 1")),
            Some(t) if t > 1024 => {
                return Err(value_error("num_threads", format!("{t}: at most 1024")))
            }
            Some(t) => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .map_err(|e| state_error(format!("cannot start {t} threads: {e}")))?,
            ),
        };
        let dims = Dims::of(&scenario)?;
        dims.check_size(layout, num_envs)?;
        let slots = py.detach(|| {
            guard(|| {
                let make = || {
                    (0..num_envs)
                        .into_par_iter()
                        .map(|i| Env::new(&scenario, derive_seed(seed, i as u64)))
                        .map(|e| e.map(|env| Slot { env, ended: false, pending: true }))
                        .collect::<Result<Vec<_>, _>>()
                };
                run_in(&pool, make).map_err(|e| value_error("scenario", e))
            })
        })?;
        Ok(VecEnv {
            core: Mutex::new(Some(Core { slots, pool })),
            from_config: resolved.config.map(|c| c.to_toml()),
            scenario,
            dims,
            layout,
            autoreset,
            render_mode,
            num_envs,
        })
    }

    /// Starts new episodes in the worlds `reset_mask` names (all by default), seeding world `i`
    /// by `derive_seed(seed, i)` when a seed is given. Returns `(observation, info)` of every
    /// world.
    #[pyo3(signature = (*, seed = None, reset_mask = None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
        reset_mask: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        let mask = self.read_mask(reset_mask)?;
        let mut lock = self.lock()?;
        let core = lock.as_mut().expect("checked by lock");
        let scenario = &self.scenario;
        let r = guard(|| {
            let Core { slots, pool } = &mut *core;
            py.detach(|| {
                run_in(pool, || {
                    slots.par_iter_mut().enumerate().try_for_each(|(i, s)| {
                        if !mask[i] {
                            return Ok(());
                        }
                        match seed {
                            Some(seed) => s.env = Env::new(scenario, derive_seed(seed, i as u64))?,
                            None if s.pending => {}
                            None => s.env.reset()?,
                        }
                        s.ended = false;
                        s.pending = false;
                        Ok::<(), swarm_bench::sim::env::EnvError>(())
                    })
                })
            })
            .map_err(state_error)?;
            let obs = self.observation(py, core)?;
            let metrics: Vec<TaskMetrics> =
                core.slots.iter().map(|s| TaskMetrics::of(s.env.world().objects())).collect();
            Ok((obs, self.infos(py, core, &metrics)?))
        });
        if r.is_err() {
            // a failed reset leaves worlds half reset: nothing may step them again
            *lock = None;
        }
        r
    }

    /// Steps every world with `actions` (float32, `(num_envs, max_agents, 2)`; padded agents'
    /// rows are ignored). Returns `(observation, rewards (num_envs, max_agents), terminated,
    /// truncated, info)`; with `same_step` autoreset, `info["final_observation"]` holds the ended
    /// worlds' last observations and `info["_final_observation"]` says which.
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
        use numpy::IntoPyArray;
        let mut lock = self.lock()?;
        let core = lock.as_mut().expect("checked by lock");
        let actions = self.read_actions(actions, core)?;
        if self.autoreset == Autoreset::Disabled {
            if let Some(i) = core.slots.iter().position(|s| s.ended) {
                return Err(state_error(format!(
                    "world {i} ended its episode and autoreset is disabled: reset it first \
                     (reset(reset_mask=...))"
                )));
            }
        }
        let a = self.dims.max_agents;
        let length = self.scenario.episode_length;
        let ending: Vec<bool> =
            core.slots.iter().map(|s| !s.ended && s.env.time() + 1 >= length).collect();
        let same_step = self.autoreset == Autoreset::SameStep && ending.iter().any(|&e| e);
        let n = self.num_envs;
        let r = guard(|| {
            let mut finals = same_step.then(|| Padded::zeros(self.layout.padded(), &self.dims, n));
            let Core { slots, pool } = &mut *core;
            let autoreset = self.autoreset;
            let stepped = py
                .detach(|| {
                    run_in(pool, || {
                        slots
                            .par_iter_mut()
                            .zip(actions.par_chunks(a))
                            .enumerate()
                            .map(|(i, (s, act))| {
                                s.pending = false;
                                if s.ended {
                                    // next_step: this step is the reset
                                    s.env.reset().map_err(|e| format!("world {i}: {e}"))?;
                                    s.ended = false;
                                    let metrics = TaskMetrics::of(s.env.world().objects());
                                    let agents = s.env.world().agents().len();
                                    return Ok(Stepped {
                                        reward: 0.0,
                                        agents,
                                        truncated: false,
                                        metrics,
                                    });
                                }
                                let k = s.env.world().agents().len();
                                let out = s
                                    .env
                                    .advance(&act[..k])
                                    .map_err(|e| format!("world {i}: {e}"))?;
                                if out.truncated && autoreset != Autoreset::SameStep {
                                    s.ended = true;
                                }
                                Ok(Stepped {
                                    reward: out.reward,
                                    agents: k,
                                    truncated: out.truncated,
                                    metrics: out.metrics,
                                })
                            })
                            .collect::<Result<Vec<_>, String>>()
                    })
                })
                .map_err(state_error)?;
            if let Some(f) = finals.as_mut() {
                let slots = &mut core.slots;
                let pool = &core.pool;
                py.detach(|| {
                    run_in(pool, || {
                        self.observe_into(slots, f, Some(&ending))?;
                        slots.par_iter_mut().zip(&ending).try_for_each(|(s, &e)| {
                            if e {
                                s.env.reset().map_err(|e| e.to_string())?;
                            }
                            Ok::<(), String>(())
                        })
                    })
                })
                .map_err(state_error)?;
            }
            let obs = self.observation(py, core)?;
            let mut rewards = vec![0.0f32; n * a];
            for (i, st) in stepped.iter().enumerate() {
                rewards[i * a..i * a + st.agents].fill(st.reward);
            }
            let rewards = ndarray::Array2::from_shape_vec((n, a), rewards).expect("sized");
            let truncated: Vec<bool> = stepped.iter().map(|s| s.truncated).collect();
            let metrics: Vec<TaskMetrics> = stepped.iter().map(|s| s.metrics).collect();
            let info = self.infos(py, core, &metrics)?;
            if let Some(f) = finals {
                info.set_item("final_observation", f.into_dict(py, &self.dims, n)?)?;
                info.set_item("_final_observation", truncated.clone().into_pyarray(py))?;
            }
            let items: Vec<Py<PyAny>> = vec![
                obs.into_any().unbind(),
                rewards.into_pyarray(py).into_any().unbind(),
                vec![false; n].into_pyarray(py).into_any().unbind(),
                truncated.into_pyarray(py).into_any().unbind(),
                info.into_any().unbind(),
            ];
            pyo3::types::PyTuple::new(py, items)
        });
        if r.is_err() {
            *lock = None;
        }
        r
    }

    /// World `index` drawn as an RGB array `(size, size, 3)`, uint8 (the GIFs' renderer).
    #[pyo3(signature = (index = 0, size = 400))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        size: usize,
    ) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        use numpy::IntoPyArray;
        if index >= self.num_envs {
            return Err(value_error(
                "index",
                format!("{index}: the env has {} worlds", self.num_envs),
            ));
        }
        if !(16..=4096).contains(&size) {
            return Err(value_error("size", format!("{size}: must be in 16..=4096 pixels")));
        }
        let lock = self.lock()?;
        let core = lock.as_ref().expect("checked by lock");
        let px = swarm_bench::viz::render::draw(core.slots[index].env.world(), size);
        let palette = swarm_bench::viz::render::PALETTE;
        let rgb: Vec<u8> = px.iter().flat_map(|&c| palette[c as usize % palette.len()]).collect();
        let rgb = ndarray::Array3::from_shape_vec((size, size, 3), rgb).expect("sized");
        Ok(rgb.into_pyarray(py))
    }

    /// World `index`'s global state as one vector (what a central critic sees): each of the
    /// `max_agents` agent slots `x, y, sin θ, cos θ` (+ `v, w`) and a valid flag, then each of the
    /// `max_objects` object slots `x, y, sin θ, cos θ` (+ the one-hot type) and a valid flag.
    #[pyo3(signature = (index = 0))]
    fn global_state<'py>(
        &self,
        py: Python<'py>,
        index: usize,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f32>>> {
        use numpy::IntoPyArray;
        if index >= self.num_envs {
            return Err(value_error(
                "index",
                format!("{index}: the env has {} worlds", self.num_envs),
            ));
        }
        let lock = self.lock()?;
        let core = lock.as_ref().expect("checked by lock");
        let w = core.slots[index].env.world();
        let o = self.dims.observe;
        let g = swarm_bench::sim::observe::global_state(w.agents(), w.objects(), o)
            .map_err(state_error)?;
        let mut out = vec![0.0f32; self.global_state_dim()];
        let mut at = 0;
        for (k, (slots, dim)) in [
            (self.dims.max_agents, o.global_agent_dim()),
            (self.dims.max_objects, o.global_object_dim()),
        ]
        .into_iter()
        .enumerate()
        {
            let set = &g.sets()[k];
            for (r, row) in set.as_slice().chunks_exact(dim.max(1)).enumerate().take(slots) {
                let base = at + r * (dim + 1);
                out[base..base + dim].copy_from_slice(row);
                out[base + dim] = 1.0;
            }
            at += slots * (dim + 1);
        }
        Ok(out.into_pyarray(py))
    }

    /// Releases the worlds; every later call raises `SwarmBenchError`.
    fn close(&self) -> PyResult<()> {
        match self.core.try_lock() {
            Ok(mut g) => {
                *g = None;
                Ok(())
            }
            Err(TryLockError::Poisoned(p)) => {
                *p.into_inner() = None;
                Ok(())
            }
            Err(TryLockError::WouldBlock) => {
                Err(state_error("another thread is using this env: close it after that call"))
            }
        }
    }

    /// Whether `close` was called.
    #[getter]
    fn closed(&self) -> bool {
        self.core.lock().map(|g| g.is_none()).unwrap_or(true)
    }
    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }
    #[getter]
    fn max_agents(&self) -> usize {
        self.dims.max_agents
    }
    #[getter]
    fn min_agents(&self) -> usize {
        match self.scenario.agents.count {
            Count::Fixed(n) => n,
            Count::Range([low, _]) => low,
        }
    }
    #[getter]
    fn max_objects(&self) -> usize {
        self.dims.max_objects
    }
    #[getter]
    fn agent_dim(&self) -> usize {
        self.dims.agent_dim
    }
    #[getter]
    fn object_dim(&self) -> usize {
        self.dims.object_dim
    }
    #[getter]
    fn proprio_dim(&self) -> usize {
        self.dims.proprio_dim
    }
    #[getter]
    fn flat_dim(&self) -> usize {
        self.dims.flat_dim
    }
    #[getter]
    fn global_state_dim(&self) -> usize {
        let o = self.dims.observe;
        self.dims.max_agents * (o.global_agent_dim() + 1)
            + self.dims.max_objects * (o.global_object_dim() + 1)
    }
    #[getter]
    fn episode_length(&self) -> usize {
        self.scenario.episode_length
    }
    #[getter]
    fn layout(&self) -> &'static str {
        self.layout.name()
    }
    #[getter]
    fn autoreset_mode(&self) -> &'static str {
        self.autoreset.name()
    }
    #[getter]
    fn render_mode(&self) -> Option<String> {
        self.render_mode.clone()
    }
    /// The task's name in the scenario file (`push`, `assemble`, ...).
    #[getter]
    fn task(&self) -> String {
        toml::Value::try_from(self.scenario.task)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default()
    }
    /// The scenario as TOML (every key, defaults written out).
    #[getter]
    fn scenario_toml(&self) -> PyResult<String> {
        toml::to_string(&self.scenario).map_err(state_error)
    }
    /// The training config the scenario came from (a run folder or a config), as TOML.
    #[getter]
    fn config_toml(&self) -> Option<String> {
        self.from_config.clone()
    }
    /// Agents in each world's current episode.
    #[getter]
    fn agent_counts(&self) -> PyResult<Vec<usize>> {
        let lock = self.lock()?;
        let core = lock.as_ref().expect("checked by lock");
        Ok(core.slots.iter().map(|s| s.env.world().agents().len()).collect())
    }
    fn __repr__(&self) -> String {
        format!(
            "VecEnv(task={:?}, num_envs={}, max_agents={}, max_objects={}, layout={:?}, \
             autoreset_mode={:?})",
            self.task(),
            self.num_envs,
            self.dims.max_agents,
            self.dims.max_objects,
            self.layout.name(),
            self.autoreset.name()
        )
    }
}

impl Layout {
    /// The padded layout final observations take (ragged envs give theirs as sets).
    fn padded(self) -> Layout {
        match self {
            Layout::Ragged => Layout::Sets,
            l => l,
        }
    }
}
