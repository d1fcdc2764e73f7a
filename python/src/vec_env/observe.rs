//! The env's lock and its observations: every world observed in parallel and written into its
//! share of the batch, and the info arrays beside them.

use super::{Core, Slot, VecEnv};
use crate::error::state_error;
use crate::layout::{self, Layout, Padded};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use std::sync::TryLockError;
use swarm_bench::sim::task::TaskMetrics;

impl VecEnv {
    /// is closed.
    pub(super) fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, Option<Core>>> {
        let guard =
            match self.core.try_lock() {
                Ok(g) => g,
                Err(TryLockError::WouldBlock) => return Err(state_error(
                    "another thread is using this env: an env is stepped, reset and rendered by \
                     one thread at a time (make one env per thread)",
                )),
                // a panic inside the lock was turned into an error and the env closed
                Err(TryLockError::Poisoned(p)) => p.into_inner(),
            };
        if guard.is_none() {
            return Err(state_error("this env is closed"));
        }
        Ok(guard)
    }

    pub(super) fn observe_into(
        &self,
        slots: &mut [Slot],
        padded: &mut Padded,
        only: Option<&[bool]>,
    ) -> Result<(), String> {
        let d = self.dims;
        let n = slots.len();
        let mut outs = padded.slots(&d, n);
        slots.par_iter_mut().zip(outs.par_iter_mut()).enumerate().try_for_each(|(i, (s, out))| {
            if only.is_some_and(|m| !m[i]) {
                return Ok(());
            }
            let obs = s.env.observe().map_err(|e| format!("world {i}: {e}"))?;
            layout::write(&obs, &d, take(out)).map_err(|e| format!("world {i}: {e}"))
        })
    }

    /// The current observation of every world, in the env's layout.
    pub(super) fn observation<'py>(
        &self,
        py: Python<'py>,
        core: &mut Core,
    ) -> PyResult<Bound<'py, PyDict>> {
        let n = self.num_envs;
        if self.layout == Layout::Ragged {
            let Core { slots, pool } = core;
            let obs = py
                .detach(|| {
                    run_in(pool, || {
                        slots
                            .par_iter_mut()
                            .map(|s| s.env.observe())
                            .collect::<dme::Result<Vec<_>>>()
                    })
                })
                .map_err(state_error)?;
            return layout::ragged(py, &obs, &self.dims);
        }
        let mut padded = Padded::zeros(self.layout, &self.dims, n);
        let slots = &mut core.slots;
        let pool = &core.pool;
        py.detach(|| run_in(pool, || self.observe_into(slots, &mut padded, None)))
            .map_err(state_error)?;
        padded.into_dict(py, &self.dims, n)
    }

    pub(super) fn infos<'py>(
        &self,
        py: Python<'py>,
        core: &Core,
        metrics: &[TaskMetrics],
    ) -> PyResult<Bound<'py, PyDict>> {
        use numpy::IntoPyArray;
        let d = PyDict::new(py);
        let col = |f: fn(&TaskMetrics) -> f32| metrics.iter().map(f).collect::<Vec<f32>>();
        d.set_item("mean_pairwise_distance", col(|m| m.mean_pairwise_distance).into_pyarray(py))?;
        d.set_item("within_group_spread", col(|m| m.within_group_spread).into_pyarray(py))?;
        d.set_item("between_group_distance", col(|m| m.between_group_distance).into_pyarray(py))?;
        let agents: Vec<i64> =
            core.slots.iter().map(|s| s.env.world().agents().len() as i64).collect();
        d.set_item("agents", agents.into_pyarray(py))?;
        let t: Vec<i64> = core.slots.iter().map(|s| s.env.time() as i64).collect();
        d.set_item("episode_step", t.into_pyarray(py))?;
        Ok(d)
    }
}

pub(super) fn run_in<R: Send>(pool: &Option<rayon::ThreadPool>, f: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

/// Moves a slot out of its place (each is written once).
fn take<'a>(slot: &mut layout::WorldSlot<'a>) -> layout::WorldSlot<'a> {
    std::mem::replace(slot, layout::WorldSlot::Flat { flat: &mut [], agent_mask: &mut [] })
}
