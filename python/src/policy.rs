//! A trained run's policy acting from Python: its mean action, computed by dme in Rust, on the
//! sets observation a [`crate::vec_env::VecEnv`] of the run's scenario returned. It carries what
//! the run needs to act as `swarm-bench eval` acts: the observation layout its network takes
//! (sets, the MLP's flat padded vector or raw object rows, rebuilt from the sets), the
//! original's defect's acting scale and the observation normalisation, if any (both applied by
//! `RunDir::load` and `GaussianPolicy::normalize`). Each world's agents are one batch, as in
//! `eval`, so the actions are `eval`'s bit for bit.

use crate::error::{guard, type_error, value_error};
use crate::layout::Dims;
use crate::vec_env::shape_of;
use dme::{NetworkInput, SetBatchBuilder};
use numpy::{PyArrayDescrMethods, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use swarm_bench::rl::env::SwarmObservation;
use swarm_bench::rl::policy::GaussianPolicy;
use swarm_bench::train::{RunDir, TrainConfig};

/// A run folder's current policy (what `swarm-bench eval --run` evaluates).
#[pyclass(module = "swarm_bench._native", frozen)]
pub struct Policy {
    policy: GaussianPolicy<f32>,
    config: TrainConfig,
    layout: SwarmObservation,
    dims: Dims,
    max: (usize, usize),
    iteration: Option<usize>,
}

/// The sets observation's arrays, read-only views checked against the dims.
struct SetsView<'a> {
    agents: ndarray::ArrayView4<'a, f32>,
    agents_mask: ndarray::ArrayView3<'a, bool>,
    objects: ndarray::ArrayView4<'a, f32>,
    objects_mask: ndarray::ArrayView3<'a, bool>,
    proprio: ndarray::ArrayView3<'a, f32>,
    agent_mask: ndarray::ArrayView2<'a, bool>,
}

fn item<'py>(obs: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    obs.get_item(key)?.ok_or_else(|| {
        value_error("observation", format!("no {key:?} array: expected the sets layout"))
    })
}

/// One array of a sets observation, its dtype and shape checked (`worlds` is the first
/// array's number of worlds, `None` for that first one).
fn array<'py, T: numpy::Element, D: ndarray::Dimension>(
    obs: &Bound<'py, PyDict>,
    key: &str,
    worlds: Option<usize>,
    rest: &[usize],
) -> PyResult<numpy::PyReadonlyArray<'py, T, D>> {
    let x = item(obs, key)?;
    let arg = format!("observation[{key:?}]");
    let a = x.cast::<PyUntypedArray>().map_err(|_| type_error(&arg, "expected a numpy array"))?;
    let want = numpy::dtype::<T>(x.py());
    if !a.dtype().is_equiv_to(&want) {
        return Err(type_error(&arg, format!("dtype {}, expected {want}", a.dtype())));
    }
    let shape = a.shape();
    let w = worlds.unwrap_or(shape.first().copied().unwrap_or(0));
    if shape.len() != rest.len() + 1 || shape[0] != w || shape[1..] != *rest {
        let mut expected = vec![w];
        expected.extend_from_slice(rest);
        return Err(value_error(
            &arg,
            format!("shape {}, expected {}", shape_of(shape), shape_of(&expected)),
        ));
    }
    let typed = x.cast_into::<numpy::PyArray<T, D>>().map_err(|e| type_error(&arg, e))?;
    typed.try_readonly().map_err(|e| type_error(&arg, e))
}

impl Policy {
    /// World `e`'s network input, rebuilt from the padded sets.
    fn input(&self, v: &SetsView<'_>, e: usize) -> Result<NetworkInput<f32>, String> {
        let n = v.agent_mask.row(e).iter().take_while(|&&m| m).count();
        if v.agent_mask.row(e).iter().skip(n).any(|&m| m) {
            return Err(format!("agent_mask[{e}]: valid agents must come first"));
        }
        let d = &self.dims;
        let mut agents = SetBatchBuilder::new(d.agent_dim);
        let mut objects = SetBatchBuilder::new(d.object_dim);
        let mut proprio = Vec::with_capacity(n * d.proprio_dim);
        for i in 0..n {
            for (r, &m) in v.agents_mask.slice(ndarray::s![e, i, ..]).iter().enumerate() {
                if m {
                    let row = v.agents.slice(ndarray::s![e, i, r, ..]);
                    agents.push_row(&row.to_vec()).map_err(|x| x.to_string())?;
                }
            }
            agents.finish_set();
            for (r, &m) in v.objects_mask.slice(ndarray::s![e, i, ..]).iter().enumerate() {
                if m {
                    let row = v.objects.slice(ndarray::s![e, i, r, ..]);
                    objects.push_row(&row.to_vec()).map_err(|x| x.to_string())?;
                }
            }
            objects.finish_set();
            proprio.extend(v.proprio.slice(ndarray::s![e, i, ..]).iter().copied());
        }
        let flat = ndarray::Array2::from_shape_vec((n, d.proprio_dim), proprio)
            .map_err(|x| x.to_string())?;
        let sets = NetworkInput::new(
            vec![
                ("agents", agents.build().map_err(|x| x.to_string())?),
                ("objects", objects.build().map_err(|x| x.to_string())?),
            ],
            Some(flat),
        )
        .map_err(|x| x.to_string())?;
        self.layout.arrange(sets, d.observe, self.max).map_err(|x| x.to_string())
    }

    /// Every agent's mean action of world `e`.
    fn mean(&self, v: &SetsView<'_>, e: usize) -> Result<Vec<[f32; 2]>, String> {
        let obs = self.input(v, e)?;
        if obs.batch_size() == 0 {
            return Ok(vec![]);
        }
        self.forward_mean(&obs)
    }

    /// The mean action of every sample of a network input.
    fn forward_mean(&self, obs: &NetworkInput<f32>) -> Result<Vec<[f32; 2]>, String> {
        let p = &self.policy;
        let obs = p.normalize(obs).map_err(|x| x.to_string())?;
        let mut ws = dme::Workspace::new();
        let out = p.net().forward_with(&obs, &mut ws).map_err(|x| x.to_string())?;
        let d = p.dist_from_output(out);
        Ok(d.mean.rows().into_iter().map(|r| [r[0] as f32, r[1] as f32]).collect())
    }
}

impl Policy {
    /// [`Policy::act`] on the flat layout: each world's valid agents' padded vectors are the
    /// MLP's input as they stand.
    fn act_flat(&self, py: Python<'_>, obs: &Bound<'_, PyDict>) -> PyResult<ndarray::Array3<f32>> {
        let d = self.dims;
        if self.layout != SwarmObservation::FlatPadded {
            return Err(value_error(
                "observation",
                format!("a flat observation, but this policy takes {:?}", self.network_input()),
            ));
        }
        let flat = array::<f32, ndarray::Ix3>(obs, "flat", None, &[d.max_agents, d.flat_dim])?;
        let worlds = flat.as_array().shape()[0];
        let mask = array::<bool, ndarray::Ix2>(obs, "agent_mask", Some(worlds), &[d.max_agents])?;
        let (flat, mask) = (flat.as_array(), mask.as_array());
        if let Some(bad) = flat.iter().find(|v| !v.is_finite()) {
            return Err(value_error("observation[\"flat\"]", format!("holds {bad}")));
        }
        let mut out = ndarray::Array3::<f32>::zeros((worlds, d.max_agents, 2));
        py.detach(|| {
            guard(|| {
                for e in 0..worlds {
                    let n = mask.row(e).iter().take_while(|&&m| m).count();
                    if n == 0 {
                        continue;
                    }
                    let x = flat.slice(ndarray::s![e, ..n, ..]).to_owned();
                    let input = NetworkInput::new(vec![], Some(x))
                        .map_err(|x| value_error("observation", x))?;
                    let acts =
                        self.forward_mean(&input).map_err(|x| value_error("observation", x))?;
                    for (j, a) in acts.iter().enumerate() {
                        out[[e, j, 0]] = a[0];
                        out[[e, j, 1]] = a[1];
                    }
                }
                Ok(())
            })
        })?;
        Ok(out)
    }
}

#[pymethods]
impl Policy {
    /// The current policy of the run folder `path` (as `swarm-bench eval --run` loads it).
    #[staticmethod]
    fn from_run(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Policy> {
        let run =
            py.detach(|| guard(|| RunDir::new(&path).load().map_err(|e| value_error("path", e))))?;
        let scenario = run.config.scenario().ok_or_else(|| {
            value_error(
                "path",
                format!("{}: not a Kilobot run (no [env.scenario])", path.display()),
            )
        })?;
        if run.config.act_dim() != 2 {
            return Err(value_error("path", "the policy does not act with (v, w)"));
        }
        let dims = Dims::of(scenario)?;
        Ok(Policy {
            layout: run.config.observation(),
            max: scenario.max_counts(),
            dims,
            iteration: run.iteration,
            policy: run.policy,
            config: run.config,
        })
    }

    /// The mean action of every agent of every world, `(worlds, max_agents, 2)` float32 (zeros
    /// for padded agents), from a sets observation of the run's scenario, or for an MLP run
    /// (`network_input == "flat"`) also from a flat one (what SB3's adapter hands out).
    fn act<'py>(
        &self,
        py: Python<'py>,
        observation: &Bound<'py, PyDict>,
    ) -> PyResult<Bound<'py, numpy::PyArray3<f32>>> {
        use numpy::IntoPyArray;
        if observation.contains("flat")? {
            return self.act_flat(py, observation).map(|a| a.into_pyarray(py));
        }
        let d = self.dims;
        let (a, nb, o) = (d.max_agents, d.neighbours(), d.max_objects);
        let obs = observation;
        let agents = array::<f32, ndarray::Ix4>(obs, "agents", None, &[a, nb, d.agent_dim])?;
        let worlds = agents.as_array().shape()[0];
        let w = Some(worlds);
        let agents_mask = array::<bool, ndarray::Ix3>(obs, "agents_mask", w, &[a, nb])?;
        let objects = array::<f32, ndarray::Ix4>(obs, "objects", w, &[a, o, d.object_dim])?;
        let objects_mask = array::<bool, ndarray::Ix3>(obs, "objects_mask", w, &[a, o])?;
        let proprio = array::<f32, ndarray::Ix3>(obs, "proprio", w, &[a, d.proprio_dim])?;
        let agent_mask = array::<bool, ndarray::Ix2>(obs, "agent_mask", w, &[a])?;
        let view = SetsView {
            agents: agents.as_array(),
            agents_mask: agents_mask.as_array(),
            objects: objects.as_array(),
            objects_mask: objects_mask.as_array(),
            proprio: proprio.as_array(),
            agent_mask: agent_mask.as_array(),
        };
        for (name, arr) in [("agents", view.agents.iter()), ("objects", view.objects.iter())] {
            if let Some(bad) = arr.clone().find(|v| !v.is_finite()) {
                return Err(value_error(&format!("observation[{name:?}]"), format!("holds {bad}")));
            }
        }
        let acts = guard(|| {
            (0..worlds)
                .into_par_iter()
                .map(|e| self.mean(&view, e))
                .collect::<Result<Vec<_>, String>>()
                .map_err(|e| value_error("observation", e))
        })?;
        let mut out = vec![0.0f32; worlds * a * 2];
        for (e, acts) in acts.iter().enumerate() {
            for (j, act) in acts.iter().enumerate().take(a) {
                out[(e * a + j) * 2..(e * a + j) * 2 + 2].copy_from_slice(act);
            }
        }
        Ok(ndarray::Array3::from_shape_vec((worlds, a, 2), out).expect("sized").into_pyarray(py))
    }

    /// The run's training config as TOML (its scenario is the env to act in).
    #[getter]
    fn config_toml(&self) -> String {
        self.config.to_toml()
    }
    /// The iteration the policy was written at, when the folder records it.
    #[getter]
    fn iteration(&self) -> Option<usize> {
        self.iteration
    }
    /// The input layout of the policy's network: `sets`, `flat` (the MLP) or `raw-object-rows`.
    #[getter]
    fn network_input(&self) -> &'static str {
        match self.layout {
            SwarmObservation::Sets => "sets",
            SwarmObservation::FlatPadded => "flat",
            SwarmObservation::RawObjectRows => "raw-object-rows",
        }
    }
    /// Whether the policy normalises its observations by saved running statistics.
    #[getter]
    fn obs_norm(&self) -> bool {
        self.policy.obs_norm().is_some()
    }
    fn __repr__(&self) -> String {
        format!("Policy(network_input={:?}, iteration={:?})", self.network_input(), self.iteration)
    }
}
