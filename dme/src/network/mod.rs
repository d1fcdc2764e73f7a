//! The network and its parts, in the order of a forward pass: `plan.rs` lays the spec out as
//! layers over one flat parameter buffer; `input.rs` holds the inputs; `schedule.rs` and
//! `tiles.rs` cut a batch into tiles and run them; `chain.rs` runs a chain of dense layers;
//! `tape.rs` records what VJP and JVP need; `io.rs` saves and loads; `inspect.rs` shows phi's
//! outputs and the pooling shares.

mod chain;
mod input;
mod inspect;
mod io;
mod plan;
mod schedule;
mod tape;
mod tiles;

use crate::spec::SetNetworkSpec;
pub use input::{Gradients, InputArrays, NetworkInput};
pub use tape::{Tape, Workspace};

use crate::error::{check_finite, Error, Result};
use crate::params::ParamLayout;
use crate::scalar::Scalar;
use ndarray::ArrayViewD;
use plan::{build_plan, init_params, Plan};
use rand::Rng;
use std::sync::atomic::{AtomicU64, Ordering};
use tape::Recycler;

/// The most samples per tile.
pub const TILE_SETS: usize = 64;
/// The set elements (rows of all set inputs) a tile aims at; a tile has at least one sample.
pub const TILE_ROWS: usize = 4096;

/// A set network with its parameters in one flat buffer (see [`crate::params`] for the order).
///
/// SetNetwork (Fig. 4 of the paper): any number of named set inputs, each through its own
/// M-embedding; an optional flat input through its own MLP; the concatenation of all of them
/// through a head MLP.
///
/// ```
/// use dme::{NetworkInput, SetBatch, SetNetwork, SetNetworkSpec};
/// use ndarray::array;
/// use rand::SeedableRng;
/// let spec: SetNetworkSpec = toml::from_str(
///     r#"
///     [[sets]]
///     name = "agents"
///     input_dim = 2
///     phi = [16]
///     pooling = ["mean", "max"]
///     [flat]
///     input_dim = 3
///     widths = [8]
///     [head]
///     widths = [16]
///     output_dim = 1
/// "#,
/// )
/// .unwrap();
/// let net = SetNetwork::<f64>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(7))?;
/// // two samples: the first sees 2 agents, the second none
/// let agents = SetBatch::new(array![[0.1, 0.2], [0.3, -0.4]], vec![0, 2, 2])?;
/// let input = NetworkInput::new(
///     vec![("agents", agents)],
///     Some(array![[1.0, 0.0, 2.0], [0.5, 0.5, 0.5]]),
/// )?;
/// let tape = net.forward_tape(&input)?;
/// let grads = net.vjp(&tape, ndarray::Array2::ones((2, 1)).view(), false)?;
/// assert_eq!(tape.output().dim(), (2, 1));
/// assert_eq!(grads.params.len(), net.num_params());
/// # Ok::<(), dme::Error>(())
/// ```
///
/// The computation runs over *tiles* of consecutive samples carried through the whole network,
/// so every intermediate array stays in cache: [`TILE_SETS`] samples, or fewer when the sets are
/// large, so that a tile holds about [`TILE_ROWS`] set elements (a batch of 32 point clouds of
/// 1,024 points makes 8 tiles of 4 clouds). The tiling depends on the input alone. Tiles run in
/// parallel (rayon);
/// parameter gradients are summed per fixed group of tiles and the groups are added in order,
/// so every result is bitwise the same whatever the thread count.
#[derive(Clone, Debug)]
pub struct SetNetwork<F> {
    spec: SetNetworkSpec,
    plan: Plan,
    layout: ParamLayout,
    params: Vec<F>,
    /// Per set input, the factor of its mean pooling ([`SetNetwork::set_mean_scale`]).
    mean_scales: Vec<f64>,
    stamp: u64,
    recycle: Recycler<F>,
}

static STAMPS: AtomicU64 = AtomicU64::new(1);
fn fresh_stamp() -> u64 {
    STAMPS.fetch_add(1, Ordering::Relaxed)
}

impl<F: Scalar> SetNetwork<F> {
    /// Validates the spec, lays out the parameters and initialises them from `rng`.
    pub fn new<R: Rng + ?Sized>(spec: SetNetworkSpec, rng: &mut R) -> Result<Self> {
        spec.validate_for::<F>()?;
        let (plan, layout) = build_plan(&spec);
        let params: Vec<F> = init_params(&spec, &plan, &layout, rng);
        if let Some(i) = params.iter().position(|v| !v.is_finite()) {
            let entry = param_name(&layout, i);
            return Err(Error::Spec(format!(
                "the initial value of {entry} is {} in {}: its initialiser draws values beyond the \
                    type's range",
                params[i].as_f64(),
                F::NAME
            )));
        }
        let mean_scales = vec![1.0; plan.branches.len()];
        Ok(SetNetwork {
            spec,
            plan,
            layout,
            params,
            mean_scales,
            stamp: fresh_stamp(),
            recycle: Recycler::default(),
        })
    }

    /// Builds a network with the given flat parameters (length and finiteness checked).
    pub fn from_params(spec: SetNetworkSpec, params: Vec<F>) -> Result<Self> {
        spec.validate_for::<F>()?;
        let (plan, layout) = build_plan(&spec);
        layout.check_len(params.len())?;
        check_finite("parameters", &params)?;
        let mean_scales = vec![1.0; plan.branches.len()];
        Ok(SetNetwork {
            spec,
            plan,
            layout,
            params,
            mean_scales,
            stamp: fresh_stamp(),
            recycle: Recycler::default(),
        })
    }

    /// The name of the parameter tensor holding flat parameter `i`.
    pub(super) fn param_name(&self, i: usize) -> &str {
        param_name(&self.layout, i)
    }

    /// The spec it was built from.
    pub fn spec(&self) -> &SetNetworkSpec {
        &self.spec
    }
    /// Names, shapes and offsets of the parameters.
    pub fn layout(&self) -> &ParamLayout {
        &self.layout
    }
    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }
    /// Width of the output.
    pub fn output_dim(&self) -> usize {
        self.plan.out
    }
    /// The flat parameter buffer.
    pub fn params(&self) -> &[F] {
        &self.params
    }
    /// Replaces the parameters (length and finiteness checked). Invalidates existing tapes.
    pub fn set_params(&mut self, params: &[F]) -> Result<()> {
        self.layout.check_len(params.len())?;
        check_finite("parameters", params)?;
        self.params.copy_from_slice(params);
        self.stamp = fresh_stamp();
        Ok(())
    }
    /// Mutable access to the flat parameters (for optimisers). Invalidates existing tapes.
    pub fn params_mut(&mut self) -> &mut [F] {
        self.stamp = fresh_stamp();
        &mut self.params
    }
    /// Multiplies the mean pooling of set input `set` by `scale` (1 when built): the mean of
    /// `n` rows becomes `scale / n` times their sum, in the forward pass and in every
    /// derivative. Other poolings are untouched. It is a property of this network value, not
    /// of its spec: it is not saved with the parameters, and it invalidates existing tapes.
    ///
    /// It exists to reproduce code that divided a set's sum by the valid rows of the whole
    /// batch instead of the set's own (the original M-embedding code did): with `B` samples of
    /// `n` valid rows each, that is `scale = 1 / B`. Errors: an unknown set name, or a scale
    /// that is not finite and > 0.
    ///
    /// ```
    /// use dme::{EmbeddingSpec, NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec};
    /// use ndarray::array;
    /// # use rand::SeedableRng;
    /// let objects = EmbeddingSpec::new("objects", 2, vec![], vec![Pooling::Mean]);
    /// let spec = SetNetworkSpec { sets: vec![objects], flat: None, head: None };
    /// let mut net = SetNetwork::<f64>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0))?;
    /// let rows = SetBatch::new(array![[1.0, 2.0], [3.0, 6.0]], vec![0, 2])?;
    /// let x = NetworkInput::new(vec![("objects", rows)], None)?;
    /// assert_eq!(net.forward(&x)?, array![[2.0, 4.0]]);
    /// net.set_mean_scale("objects", 0.25)?; // the sum over a batch of 4 such sets' rows
    /// assert_eq!(net.forward(&x)?, array![[0.5, 1.0]]);
    /// assert!(net.set_mean_scale("agents", 0.25).is_err());
    /// # Ok::<(), dme::Error>(())
    /// ```
    pub fn set_mean_scale(&mut self, set: &str, scale: f64) -> Result<()> {
        let Some(i) = self.spec.sets.iter().position(|s| s.name == set) else {
            let names: Vec<&str> = self.spec.sets.iter().map(|s| s.name.as_str()).collect();
            return Err(Error::Input(format!(
                "set_mean_scale: the network has no set input {set:?} (its sets: {})",
                names.join(", ")
            )));
        };
        if !(scale.is_finite() && scale > 0.0) {
            return Err(Error::Input(format!(
                "set_mean_scale({set:?}, {scale}): the scale must be finite and > 0"
            )));
        }
        self.mean_scales[i] = scale;
        self.stamp = fresh_stamp();
        Ok(())
    }
    /// The factor of set input `i`'s mean pooling ([`SetNetwork::set_mean_scale`]).
    pub fn mean_scale(&self, i: usize) -> Option<f64> {
        self.mean_scales.get(i).copied()
    }
    /// A named parameter tensor.
    pub fn param(&self, name: &str) -> Result<ArrayViewD<'_, F>> {
        self.layout.view(&self.params, name)
    }

    /// The same network computing only the outputs `cols` (its output layer cut to those rows):
    /// a policy's mean without its log-std, say. Errors: no head, or columns beyond the output.
    ///
    /// ```
    /// use dme::{HeadSpec, SetNetwork, SetNetworkSpec};
    /// use rand::SeedableRng;
    /// let net = SetNetwork::<f64>::new(
    ///     SetNetworkSpec::mlp(3, vec![8], dme::Activation::Tanh, 4),
    ///     &mut rand::rngs::StdRng::seed_from_u64(0),
    /// )?;
    /// let mean = net.with_outputs(0..2)?;
    /// let x = ndarray::array![[0.1, 0.2, 0.3]];
    /// let input = dme::NetworkInput::new(vec![], Some(x))?;
    /// assert_eq!(mean.forward(&input)?, net.forward(&input)?.slice(ndarray::s![.., 0..2]));
    /// assert!(net.with_outputs(3..5).is_err());
    /// # Ok::<(), dme::Error>(())
    /// ```
    pub fn with_outputs(&self, cols: std::ops::Range<usize>) -> Result<Self> {
        let Some(head) = &self.spec.head else {
            return Err(Error::Input(
                "with_outputs: the network has no head whose outputs could be cut".into(),
            ));
        };
        if cols.is_empty() || cols.end > head.output_dim {
            return Err(Error::Input(format!(
                "with_outputs({cols:?}): the network has outputs 0..{}",
                head.output_dim
            )));
        }
        let last = self.plan.head.last().expect("a head has an output layer");
        let mut spec = self.spec.clone();
        spec.head.as_mut().expect("checked").output_dim = cols.len();
        let mut params = Vec::with_capacity(self.params.len());
        params.extend_from_slice(&self.params[..last.weight]);
        params.extend_from_slice(
            &self.params[last.weight + cols.start * last.din..last.weight + cols.end * last.din],
        );
        params.extend_from_slice(&self.params[last.bias + cols.start..last.bias + cols.end]);
        params.extend_from_slice(&self.params[last.bias + last.dout..]);
        let mut net = SetNetwork::from_params(spec, params)?;
        net.mean_scales = self.mean_scales.clone();
        Ok(net)
    }

    pub(super) fn check_input(&self, input: &NetworkInput<F>) -> Result<()> {
        if input.sets.len() != self.plan.branches.len() {
            return Err(Error::Input(format!(
                "the network has {} set inputs ({}), the input has {}",
                self.plan.branches.len(),
                self.spec.sets.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(", "),
                input.sets.len()
            )));
        }
        for (i, ((b, s), spec)) in
            self.plan.branches.iter().zip(&input.sets).zip(&self.spec.sets).enumerate()
        {
            if input.names[i] != spec.name {
                return Err(Error::Input(format!(
                    "set input {i} is named {:?}, the network's set input {i} is {:?} (inputs come \
                        in the spec's order: {})",
                    input.names[i],
                    spec.name,
                    self.spec.sets.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(", ")
                )));
            }
            if s.dim() != b.din {
                return Err(Error::Input(format!(
                    "set input {:?} has rows of width {}, the spec says {}",
                    spec.name,
                    s.dim(),
                    b.din
                )));
            }
        }
        match (&self.plan.flat, &input.flat) {
            (Some(f), Some(x)) if x.ncols() != f.din => Err(Error::Input(format!(
                "the flat input has {} columns, the spec says {}",
                x.ncols(),
                f.din
            ))),
            (Some(_), None) => {
                Err(Error::Input("the network has a flat input but none was given".into()))
            }
            (None, Some(_)) => {
                Err(Error::Input("a flat input was given but the network has none".into()))
            }
            _ => Ok(()),
        }
    }

    /// Samples per tile for `input`: [`TILE_SETS`], fewer for large sets (see the module docs).
    pub(super) fn tile_sets(input: &NetworkInput<F>) -> usize {
        let rows: usize = input.sets.iter().map(|s| s.n_rows()).sum();
        let per_sample = rows.div_ceil(input.batch.max(1)).max(1);
        (TILE_ROWS / per_sample).clamp(1, TILE_SETS)
    }
}

fn param_name(layout: &ParamLayout, i: usize) -> &str {
    layout.entries().iter().find(|e| e.range().contains(&i)).map_or("?", |e| e.name.as_str())
}
