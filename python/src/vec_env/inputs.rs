//! The arguments `step` and `reset` take from Python, checked: the actions array and the reset
//! mask, with errors that name them.

use super::{Core, VecEnv};
use crate::error::{type_error, value_error};
use numpy::{PyArrayDescrMethods, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::prelude::*;

impl VecEnv {
    /// The actions array as one `[v, w]` per padded agent, checked.
    pub(super) fn read_actions(
        &self,
        actions: &Bound<'_, PyAny>,
        core: &Core,
    ) -> PyResult<Vec<[f32; 2]>> {
        let arg = "actions";
        let a = self.dims.max_agents;
        let want = format!("a float32 array of shape ({}, {a}, 2)", self.num_envs);
        let arr = actions
            .cast::<PyUntypedArray>()
            .map_err(|_| type_error(arg, format!("expected {want}, got {}", type_name(actions))))?;
        let dtype = arr.dtype();
        if !dtype.is_equiv_to(&numpy::dtype::<f32>(actions.py())) {
            return Err(type_error(arg, format!("expected {want}, got dtype {dtype}")));
        }
        if arr.shape() != [self.num_envs, a, 2] {
            return Err(value_error(
                arg,
                format!("expected {want}, got shape {}", shape_of(arr.shape())),
            ));
        }
        let typed = actions.cast::<numpy::PyArray3<f32>>().map_err(|e| type_error(arg, e))?;
        let view = typed.try_readonly().map_err(|e| type_error(arg, e))?;
        let view = view.as_array();
        let mut out = Vec::with_capacity(self.num_envs * a);
        for (e, s) in core.slots.iter().enumerate() {
            let n = s.env.world().agents().len();
            for j in 0..a {
                let (v, w) = (view[[e, j, 0]], view[[e, j, 1]]);
                // padded agents' actions are ignored, whatever they hold
                if j < n && !(v.is_finite() && w.is_finite()) {
                    return Err(value_error(
                        arg,
                        format!("actions[{e}, {j}] = ({v}, {w}) is not finite"),
                    ));
                }
                out.push(if j < n { [v, w] } else { [0.0; 2] });
            }
        }
        Ok(out)
    }

    pub(super) fn read_mask(&self, mask: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<bool>> {
        let Some(mask) = mask else { return Ok(vec![true; self.num_envs]) };
        let arg = "reset_mask";
        let want = format!("a bool array of shape ({},)", self.num_envs);
        let arr = mask
            .cast::<PyUntypedArray>()
            .map_err(|_| type_error(arg, format!("expected {want}, got {}", type_name(mask))))?;
        if !arr.dtype().is_equiv_to(&numpy::dtype::<bool>(mask.py())) {
            return Err(type_error(arg, format!("expected {want}, got dtype {}", arr.dtype())));
        }
        if arr.shape() != [self.num_envs] {
            return Err(value_error(
                arg,
                format!("expected {want}, got shape {}", shape_of(arr.shape())),
            ));
        }
        let typed = mask.cast::<numpy::PyArray1<bool>>().map_err(|e| type_error(arg, e))?;
        let v = typed.try_readonly().map_err(|e| type_error(arg, e))?;
        Ok(v.as_array().to_vec())
    }
}

/// A shape as Python prints it: `(2, 4)`, `(2,)`.
pub fn shape_of(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => format!("({})", shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

pub(super) fn type_name(x: &Bound<'_, PyAny>) -> String {
    x.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "an object".into())
}
